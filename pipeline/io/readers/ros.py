"""ROS recordings through rosbags: ROS 1 bags, ROS 2 bags and ROS 2 MCAP files.

``rosbags.highlevel.AnyReader`` opens ROS 1 bags, ROS 2 bag directories (sqlite3 or
mcap storage) and bare ROS 2 storage files (``.mcap``, ``.db3``), and builds its
typestore from the definitions the recording carries; our own typestores are the
fallback for recordings that carry none.
"""

from __future__ import annotations

import contextlib
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Final

from rosbags.highlevel import AnyReader

from pipeline.errors import InputError
from pipeline.io.messages import (
    ACTION_SEGMENT,
    STRING,
    ns_from_time,
    observation_from_json,
    ros1_typestore,
    ros2_typestore,
)
from pipeline.io.readers.base import ReadOptions, Recording, guarded, library_errors, oversized
from pipeline.io.records import Record, Rejected, Segment
from pipeline.model.actions import Observation

__all__ = ["ACCEPTED_TYPES", "RosReader", "check_msgtype", "segment_of"]

ACCEPTED_TYPES: Final = (ACTION_SEGMENT, STRING)


def check_msgtype(path: Path, topic: str, msgtype: str) -> None:
    """Check that the annotation topic carries a message type extract reads.

    Raises:
        InputError: It carries another type.
    """
    if msgtype not in ACCEPTED_TYPES:
        msg = f"topic {topic!r} carries {msgtype}, expected {' or '.join(ACCEPTED_TYPES)}"
        raise InputError(path, msg)


class RosReader:
    """Reads ActionSegment or std_msgs/String (JSON form) messages of one topic."""

    name = "ros"

    def read(self, recording: Recording, options: ReadOptions) -> Iterator[Record]:
        """Yield the segments on ``options.topic``, in log-time order."""
        with contextlib.ExitStack() as stack:
            yield from self._read(recording, _as_rosbags_names(recording.path, stack), options)

    def _read(self, recording: Recording, opened: Path, options: ReadOptions) -> Iterator[Record]:
        """Read ``opened`` (the recording or a link to it); records name the recording."""
        path = recording.path
        is_ros1 = opened.suffix == ".bag"
        fallback = ros1_typestore() if is_ros1 else ros2_typestore()
        with library_errors(path):
            reader = AnyReader([opened], default_typestore=fallback)
            reader.open()
        try:
            connections = [c for c in reader.connections if c.topic == options.topic]
            if not connections:
                topics = ", ".join(sorted({c.topic for c in reader.connections})) or "none"
                msg = f"no topic {options.topic!r} (topics: {topics}); choose one with --topic"
                raise InputError(path, msg)
            for conn in connections:
                check_msgtype(path, options.topic, conn.msgtype)
            messages = reader.messages(connections=connections)
            read = 0
            for item in guarded(messages, path):
                read += 1
                conn, log_time, raw = item
                record = f"{conn.topic}@{log_time}"
                if too_large := oversized(path, record, raw):
                    yield too_large
                    continue
                try:
                    message = reader.deserialize(raw, conn.msgtype)
                except Exception as err:  # noqa: BLE001 - any decoding failure is a bad record
                    yield Rejected(path, record, f"cannot decode {conn.msgtype}: {err}")
                    continue
                yield segment_of(message, conn.msgtype, recording, record)
            # A damaged chunk without a checksum can end a chunk early without an error
            # from rosbags; the counts in the recording's index reveal the loss.
            expected = sum(c.msgcount for c in connections)
            if read < expected:
                msg = f"damaged recording: read {read} of {expected} messages on {options.topic!r}"
                raise InputError(path, msg)
        finally:
            with library_errors(path):
                reader.close()


def _as_rosbags_names(path: Path, stack: contextlib.ExitStack) -> Path:
    """``path``, or a link to it whose suffix is in lower case (``.BAG`` -> ``.bag``).

    rosbags picks its reader by the suffix, in lower case only; the content already
    told this reader what the file is, so a link with that suffix, in a folder of its
    own that ``stack`` removes, opens it without copying it.
    """
    if path.is_dir() or path.suffix == path.suffix.lower():
        return path
    folder = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="ttm-pipe-")))
    link = folder / f"{path.stem}{path.suffix.lower()}"
    link.symlink_to(path.resolve())
    return link


def segment_of(msg: Any, msgtype: str, recording: Recording, record: str) -> Record:  # noqa: ANN401 - rosbags builds message classes at run time
    """Return the segment a decoded ActionSegment or String (JSON form) message holds."""
    if msgtype == STRING:
        try:
            obs = observation_from_json(msg.data)
        except ValueError as err:
            return Rejected(recording.path, record, str(err))
    else:
        obs = Observation(
            demo_id=msg.demo_id,
            hand=msg.hand,
            verb=msg.verb,
            object=msg.object,
            start_ns=ns_from_time(msg.start.sec, msg.start.nanosec),
            end_ns=ns_from_time(msg.end.sec, msg.end.nanosec),
        )
    return Segment.read(obs, recording.path, record, recording.name)
