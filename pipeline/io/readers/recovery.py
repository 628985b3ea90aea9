"""What the readers of truncated recordings share: decoding, and cut chunks.

A recorder that crashes leaves a file without its index (an MCAP summary and footer, a
ROS 1 bag's index section), usually cut inside a record. The normal readers find their
messages through that index; :mod:`~pipeline.io.readers.mcap_recovery` and
:mod:`~pipeline.io.readers.ros1_recovery` instead read such a file record by record, in
file order, and keep every record that is complete. This module decodes the messages
they find exactly as the normal readers do: CDR and ROS 1 messages with a rosbags
typestore built from the definitions the recording carries (as ``AnyReader`` builds it),
JSON messages with the ActionSegment schema. It also decompresses the readable start of
a chunk the cut went through.
"""

from __future__ import annotations

import bz2
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO, Final, Literal

import lz4.frame  # type: ignore[import-untyped]  # lz4 ships no annotations
import zstandard
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

from pipeline.errors import InputError
from pipeline.io.messages import observation_from_json, ros1_typestore, ros2_typestore
from pipeline.io.readers.base import Recording, library_errors, oversized
from pipeline.io.readers.ros import check_msgtype, segment_of
from pipeline.io.records import Record, Rejected, Segment

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = ["Decoder", "DefinitionFormat", "decompress_prefix", "read_within"]

DefinitionFormat = Literal["msg", "idl", ""]
"""How a recording defines a message type: ``.msg`` text, IDL, or not at all."""

_IDL_SEPARATOR: Final = "=" * 80 + "\n"


def read_within(stream: BinaryIO, length: int, pos: int, end: int) -> tuple[bytes, int]:
    """Read a record's ``length`` bytes at ``pos`` of ``stream``, nothing past ``end``.

    Returns the bytes read, fewer than ``length`` where the file is cut inside the
    record, and the position after them: a damaged length never makes a huge read.
    """
    data = stream.read(min(length, end - pos))
    return data, pos + len(data)


@cache
def _typestore(msgtype: str, fmt: DefinitionFormat, text: str, *, ros1: bool) -> Typestore:
    """The typestore of one message definition (cached: a cut file is read many times)."""
    if not fmt:
        return ros1_typestore() if ros1 else ros2_typestore()
    if fmt == "msg":
        types = get_types_from_msg(text, msgtype)
    elif text.startswith(f"{_IDL_SEPARATOR}IDL: "):
        # Several IDL files in one definition, as ROS 2 recorders concatenate them.
        types = {}
        for part in text.split(_IDL_SEPARATOR)[1:]:
            types.update(get_types_from_idl(part.split("\n", 1)[1]))
    else:
        types = get_types_from_idl(text)
    store = get_typestore(Stores.EMPTY)
    store.register(types)
    return store


@dataclass(frozen=True, slots=True)
class _Channel:
    topic: str
    msgtype: str  # the ROS message type; "" for a JSON channel
    store: Typestore | None  # None for a JSON channel


@dataclass(slots=True)
class Decoder:
    """Decodes the annotation messages of one recording, read in file order.

    Channels (MCAP) or connections (ROS 1) are announced with :meth:`add_ros` or
    :meth:`add_json` as the file defines them; :meth:`decode` turns a message of a
    channel on the topic into a record and counts it in :attr:`recovered`.

    Attributes:
        recording: The recording read; segments name it as the normal readers do.
        topic: The annotation topic.
        ros1: Messages are ROS 1 serialised (else CDR).
        recovered: Messages on the topic decoded so far.
    """

    recording: Recording
    topic: str
    ros1: bool = False
    recovered: int = 0
    _channels: dict[int, _Channel] = field(default_factory=dict)

    @property
    def has_topic(self) -> bool:
        """Whether a channel on the topic was seen."""
        return any(c.topic == self.topic for c in self._channels.values())

    @property
    def topics(self) -> list[str]:
        """The topics seen, sorted."""
        return sorted({c.topic for c in self._channels.values()})

    def add_ros(
        self,
        channel_id: int,
        topic: str,
        msgtype: str,
        definition: tuple[DefinitionFormat, str],
        digest: str = "",
    ) -> None:
        """Announce a ROS channel (CDR or ROS 1) with its message type and definition.

        Raises:
            InputError: The channel is on the topic but carries another message type, or
                its definition is unusable.
        """
        if topic != self.topic or channel_id in self._channels:
            self._channels.setdefault(channel_id, _Channel(topic, msgtype, None))
            return
        path = self.recording.path
        check_msgtype(path, topic, msgtype)
        fmt, text = definition
        with library_errors(path, "unusable message definition"):
            store = _typestore(msgtype, fmt, text, ros1=self.ros1)
            # AnyReader compares a ROS 1 connection's md5sum with its definition's.
            have = store.generate_msgdef(msgtype)[1] if self.ros1 and fmt and digest else None
        if have is not None and have != digest:
            msg = f"message type {msgtype} hash mismatch: {have} != {digest}"
            raise InputError(path, msg)
        self._channels[channel_id] = _Channel(topic, msgtype, store)

    def add_json(self, channel_id: int, topic: str, message_encoding: str) -> None:
        """Announce an MCAP channel that is not CDR.

        Raises:
            InputError: The channel is on the topic but its encoding is not JSON.
        """
        if topic == self.topic and message_encoding != "json":
            msg = (
                f"topic {topic!r} has message encoding {message_encoding!r}, "
                "expected 'cdr' or 'json'"
            )
            raise InputError(self.recording.path, msg)
        self._channels.setdefault(channel_id, _Channel(topic, "", None))

    def decode(self, channel_id: int, log_time: int, data: bytes) -> Record | None:
        """Return the record of one message; ``None`` for other topics or unknown channels.

        Records are named ``topic@log_time``, as the normal readers name them.
        """
        channel = self._channels.get(channel_id)
        if channel is None or channel.topic != self.topic:
            return None
        self.recovered += 1
        path = self.recording.path
        record = f"{channel.topic}@{log_time}"
        if too_large := oversized(path, record, data):
            return too_large
        if channel.store is None:
            try:
                obs = observation_from_json(data)
            except ValueError as err:
                return Rejected(path, record, str(err))
            return Segment.read(obs, path, record, self.recording.name)
        store = channel.store
        try:
            if self.ros1:
                message = store.deserialize_ros1(data, channel.msgtype)
            else:
                message = store.deserialize_cdr(data, channel.msgtype)
        except Exception as err:  # noqa: BLE001 - any decoding failure is a bad record
            return Rejected(path, record, f"cannot decode {channel.msgtype}: {err}")
        return segment_of(message, channel.msgtype, self.recording, record)


def decompress_prefix(data: bytes, compression: str, path: Path) -> bytes:
    """Decompress as much of the start of a cut compressed chunk as its format allows.

    Uncompressed chunks give their bytes as they are; bz2, lz4 and zstd streams give the
    output of every block that is complete (a block is the unit they compress in, so the
    messages in the last, cut block are lost with it).

    Raises:
        InputError: The compression is unknown, or the data is damaged.
    """
    if compression in {"", "none"}:
        return data
    with library_errors(path, "unreadable chunk"):
        if compression == "zstd":
            return bytes(zstandard.ZstdDecompressor().decompressobj().decompress(data))
        if compression == "lz4":
            return bytes(lz4.frame.LZ4FrameDecompressor().decompress(data))
        if compression == "bz2":
            return bz2.BZ2Decompressor().decompress(data)
    raise InputError(path, f"chunk compression {compression!r} is not supported")
