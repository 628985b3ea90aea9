"""Writing demonstrations as recordings, with each format's own writer library.

``sample_logs/``, ``ttm-pipe synth`` and the tests all write recordings through these
functions, so that what extract reads was made by the real writers: rosbags for ROS 1
and ROS 2 bags, ``mcap-ros2-support`` for ROS 2 MCAP files, ``mcap`` for JSON MCAP
files. Annotation messages are logged at the end of their segment, as a live annotator
would publish them.

The writers take observations as recorded and check nothing, so that tests can write
invalid records too.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Iterable, Sequence
from fractions import Fraction
from pathlib import Path
from typing import Final, Literal

from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_ros2.writer import Writer as McapRos2Writer
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer

from pipeline._version import __version__
from pipeline.io.contracts import schemas_dir
from pipeline.io.messages import (
    ACTION_SEGMENT,
    DEFAULT_TOPIC,
    NS_PER_S,
    STRING,
    format_seconds,
    observation_to_json,
    ros1_typestore,
    ros2_typestore,
    time_from_ns,
)
from pipeline.io.readers.bimacs import BIMACS_VERBS, UNKNOWN_VERB
from pipeline.io.readers.csv_labels import CSV_COLUMNS
from pipeline.model.actions import Observation
from pipeline.model.timebase import frame_to_ns

__all__ = [
    "Compression",
    "Encoding",
    "write_bimacs",
    "write_csv",
    "write_mcap_json",
    "write_mcap_ros2",
    "write_ros1_bag",
    "write_ros2_bag",
]

Encoding = Literal["segment", "string"]
"""How a ROS recording carries a segment: an ActionSegment, or its JSON in a String."""

Compression = Literal["zstd", "lz4", "none"]
"""How an MCAP file's chunks are compressed."""

_LIBRARY: Final = f"ttm-pipe {__version__}"
_COMPRESSION: Final[dict[Compression, CompressionType]] = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}
_CHUNK_SIZE: Final = 1024 * 1024  # the mcap writers' default


def _by_log_time(observations: Iterable[Observation]) -> list[Observation]:
    return sorted(observations, key=lambda o: (o.end_ns, o.start_ns, o.demo_id, o.hand))


def _log_time(obs: Observation) -> int:
    # Bags and MCAP store unsigned log times; clamp for (test) segments before 1970.
    return max(obs.end_ns, 0)


def _ros_message(obs: Observation, encoding: Encoding, *, ros1: bool) -> tuple[str, object]:
    store = ros1_typestore() if ros1 else ros2_typestore()
    if encoding == "string":
        return STRING, store.types[STRING](data=observation_to_json(obs))
    time = store.types["builtin_interfaces/msg/Time"]
    return ACTION_SEGMENT, store.types[ACTION_SEGMENT](
        demo_id=obs.demo_id,
        hand=obs.hand,
        verb=obs.verb,
        object=obs.object,
        start=time(*time_from_ns(obs.start_ns)),
        end=time(*time_from_ns(obs.end_ns)),
    )


def write_ros2_bag(
    path: Path,
    observations: Iterable[Observation],
    *,
    storage: Literal["sqlite3", "mcap"] = "sqlite3",
    encoding: Encoding = "segment",
    topic: str = DEFAULT_TOPIC,
) -> None:
    """Write a ROS 2 bag directory with rosbags (``path`` must not exist)."""
    store = ros2_typestore()
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Ros2Writer(path, version=Ros2Writer.VERSION_LATEST, storage_plugin=plugin) as writer:
        msgtype = STRING if encoding == "string" else ACTION_SEGMENT
        conn = writer.add_connection(topic, msgtype, typestore=store)
        for obs in _by_log_time(observations):
            _, msg = _ros_message(obs, encoding, ros1=False)
            writer.write(conn, _log_time(obs), store.serialize_cdr(msg, msgtype))


def write_ros1_bag(
    path: Path,
    observations: Iterable[Observation],
    *,
    encoding: Encoding = "segment",
    topic: str = DEFAULT_TOPIC,
) -> None:
    """Write a ROS 1 bag with rosbags, using the ROS 1 twin of ActionSegment."""
    store = ros1_typestore()
    with Ros1Writer(path) as writer:
        msgtype = STRING if encoding == "string" else ACTION_SEGMENT
        conn = writer.add_connection(topic, msgtype, typestore=store)
        for obs in _by_log_time(observations):
            _, msg = _ros_message(obs, encoding, ros1=True)
            writer.write(conn, _log_time(obs), store.serialize_ros1(msg, msgtype))


def write_mcap_ros2(  # noqa: PLR0913 - keyword-only settings of the writer
    path: Path,
    observations: Iterable[Observation],
    *,
    encoding: Encoding = "segment",
    topic: str = DEFAULT_TOPIC,
    chunk_size: int = _CHUNK_SIZE,
    compression: Compression = "zstd",
) -> None:
    """Write a ROS 2 (CDR) MCAP file with ``mcap-ros2-support``.

    ``chunk_size`` (bytes) and ``compression`` are the writer's chunking: a chunk is
    written once it holds that many bytes, and at the end.
    """
    store = ros2_typestore()
    msgtype = STRING if encoding == "string" else ACTION_SEGMENT
    msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
    with path.open("wb") as stream:
        writer = McapRos2Writer(
            stream, chunk_size=chunk_size, compression=_COMPRESSION[compression]
        )
        schema = writer.register_msgdef(msgtype, msgdef)
        for obs in _by_log_time(observations):
            if encoding == "string":
                message: dict[str, object] = {"data": observation_to_json(obs)}
            else:
                start, end = time_from_ns(obs.start_ns), time_from_ns(obs.end_ns)
                message = {
                    "demo_id": obs.demo_id,
                    "hand": obs.hand,
                    "verb": obs.verb,
                    "object": obs.object,
                    "start": {"sec": start[0], "nanosec": start[1]},
                    "end": {"sec": end[0], "nanosec": end[1]},
                }
            log_time = _log_time(obs)
            writer.write_message(topic, schema, message, log_time=log_time, publish_time=log_time)
        writer.finish()  # type: ignore[no-untyped-call]  # mcap ships no annotations here


def write_mcap_json(
    path: Path,
    observations: Iterable[Observation],
    *,
    topic: str = DEFAULT_TOPIC,
    chunk_size: int | None = _CHUNK_SIZE,
    compression: Compression = "zstd",
) -> None:
    """Write an MCAP file with a JSON-encoded channel (schema encoding ``jsonschema``).

    ``chunk_size`` (bytes) and ``compression`` are the writer's chunking, as in
    :func:`write_mcap_ros2`; a ``chunk_size`` of ``None`` writes no chunks (each
    message a record of its own, as a live recorder may write them).
    """
    schema_text = (schemas_dir() / "action_segment.schema.json").read_bytes()
    # The embedded schema is compacted so that the file does not depend on indentation.
    schema_data = json.dumps(json.loads(schema_text), separators=(",", ":")).encode()
    with path.open("wb") as stream:
        writer = McapWriter(
            stream,
            chunk_size=chunk_size or _CHUNK_SIZE,
            compression=_COMPRESSION[compression],
            use_chunking=chunk_size is not None,
        )
        writer.start(profile="", library=_LIBRARY)
        schema_id = writer.register_schema("ttm_msgs/ActionSegment", "jsonschema", schema_data)
        channel_id = writer.register_channel(topic, "json", schema_id)
        for sequence, obs in enumerate(_by_log_time(observations)):
            log_time = _log_time(obs)
            writer.add_message(
                channel_id,
                log_time=log_time,
                data=observation_to_json(obs).encode(),
                publish_time=log_time,
                sequence=sequence,
            )
        writer.finish()  # type: ignore[no-untyped-call]  # mcap ships no annotations here


def write_csv(path: Path, observations: Iterable[Observation]) -> None:
    """Write a CSV label file, times as exact decimal seconds."""
    with path.open("w", encoding="utf-8", newline="") as stream:
        writer = csv.writer(stream, lineterminator="\n")
        # csv quotes a field only for the characters of lineterminator: a lone \r in a
        # field would end the record when read back, so such rows are quoted in full.
        quoted = csv.writer(stream, lineterminator="\n", quoting=csv.QUOTE_ALL)
        writer.writerow(CSV_COLUMNS)
        for obs in observations:
            row = [
                obs.demo_id,
                obs.hand,
                obs.verb,
                obs.object,
                format_seconds(obs.start_ns),
                format_seconds(obs.end_ns),
            ]
            (quoted if any("\r" in field for field in row) else writer).writerow(row)


def _frame(ns: int, fps: int, obs: Observation) -> int:
    frame = round(Fraction(ns * fps, NS_PER_S))
    if frame_to_ns(frame, fps) != ns:
        msg = f"segment {obs.action!r} of {obs.demo_id!r} does not lie on {fps} fps frames"
        raise ValueError(msg)
    return frame


def _bimacs_labels(
    observations: Sequence[Observation], fps: int, names: Sequence[str] | None
) -> list[int | None]:
    """Return [f0, a0, f1, ..., fN] for one hand; gaps between segments become idle."""
    table = list(names) if names is not None else list(BIMACS_VERBS)
    labels: list[int | None] = []
    for obs in sorted(observations, key=lambda o: o.start_ns):
        name = obs.action if names is not None else obs.verb
        if obs.verb != UNKNOWN_VERB and name not in table:
            msg = f"verb {obs.verb!r} is not a KIT Bimanual Actions verb"
            raise ValueError(msg)
        first, last = _frame(obs.start_ns, fps, obs), _frame(obs.end_ns, fps, obs)
        if not labels:
            labels.append(first)
        elif labels[-1] != first:
            labels += [table.index("idle"), first]
        action = None if obs.verb == UNKNOWN_VERB else table.index(name)
        labels += [action, last]
    return labels


def write_bimacs(
    path: Path,
    observations: Iterable[Observation],
    *,
    fps: int = 30,
    drop_objects: bool = False,
) -> None:
    """Write one demonstration as a KIT Bimanual Actions ground-truth JSON file.

    Every time must lie on a frame; gaps between a hand's segments are written as
    ``idle``. When every action is one of the dataset's verbs without an object, the
    file is exactly of the dataset's format. Otherwise it carries its own ``labels``
    table (``idle`` first, then the action ids sorted), which the reader understands, or
    with ``drop_objects`` the objects are left out and the verbs must be the dataset's.

    Raises:
        ValueError: An observation cannot be expressed in the format.
    """
    observations = list(observations)
    own = {o.action for o in observations if o.verb != UNKNOWN_VERB}
    plain = drop_objects or all(
        o.verb in BIMACS_VERBS and not o.object for o in observations if o.verb != UNKNOWN_VERB
    )
    names = None if plain else ["idle", *sorted(own - {"idle"})]
    doc: dict[str, object] = {
        f"{hand}_hand": _bimacs_labels([o for o in observations if o.hand == hand], fps, names)
        for hand in ("right", "left")
    }
    if names is not None:
        doc["labels"] = names
    path.write_text(json.dumps(doc) + "\n", encoding="utf-8")
