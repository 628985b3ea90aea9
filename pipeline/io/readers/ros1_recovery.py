"""Truncated ROS 1 bags, read in file order (what ``rosbag reindex`` recovers).

rosbags reads a ROS 1 bag through its index: the connection and chunk-info records at
the end, which the bag header points to. A recorder that crashed leaves none (the
header's ``index_pos`` is still 0), and a bag cut short points past its end; rosbags then
reads nothing. Such a bag is read here from the start, record by record: connection
records give each connection's type and definition, message records in the (complete
or cut) chunks give the messages, decoded with a typestore built from those definitions
as ``AnyReader`` builds it. rosbags' own record-header parser reads each header.
"""

from __future__ import annotations

import struct
from collections.abc import Generator, Iterator
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path
from typing import BinaryIO, Final

from rosbags.rosbag1.reader import Header, RecordType, decompressors, normalize
from rosbags.typesys.msg import normalize_msgtype

from pipeline.errors import InputError
from pipeline.io.readers.base import ReadOptions, Recording, library_errors
from pipeline.io.readers.recovery import Decoder, decompress_prefix, read_within
from pipeline.io.records import Record, Truncated

__all__ = ["ROS1_MAGIC", "Ros1RecoveryReader", "ros1_is_complete"]

ROS1_MAGIC: Final = b"#ROSBAG V2.0\n"
_UINT32: Final = struct.Struct("<I")


@dataclass(frozen=True, slots=True)
class _Frame:
    header: Header
    data: bytes
    complete: bool  # False for the last record of a cut stream: data is its start only

    @property
    def op(self) -> int:
        return self.header.get_uint8("op")


def _frames(stream: BinaryIO, start: int, end: int, path: Path) -> Iterator[_Frame]:
    """Yield the records from offset ``start`` to ``end``; the last one's data may be cut.

    A record whose header is not all there is not yielded. Lengths are trusted only up
    to ``end``, so a damaged length cannot make a huge read.
    """
    pos = start
    while end - pos >= _UINT32.size:
        (header_length,) = _UINT32.unpack(stream.read(_UINT32.size))
        pos += _UINT32.size
        if end - pos < header_length:
            return
        raw = stream.read(header_length)
        pos += header_length
        with library_errors(path):
            header = Header.read(BytesIO(_UINT32.pack(header_length) + raw))
            header.get_uint8("op")  # every record names its kind
        if end - pos < _UINT32.size:
            yield _Frame(header, b"", complete=False)
            return
        (data_length,) = _UINT32.unpack(stream.read(_UINT32.size))
        pos += _UINT32.size
        data, pos = read_within(stream, data_length, pos, end)
        yield _Frame(header, data, complete=len(data) == data_length)
        if len(data) < data_length:
            return


def _index_of(stream: BinaryIO, size: int, path: Path) -> tuple[int, int] | None:
    """Return the bag header's ``index_pos`` and its count of index records.

    ``None`` when the file is cut before the bag header ends.
    """
    for frame in _frames(stream, len(ROS1_MAGIC), size, path):
        if not frame.complete:
            return None
        with library_errors(path):
            if frame.op != RecordType.BAGHEADER:
                msg = "the first record is not the bag header"
                raise InputError(path, msg)
            header = frame.header
            count = header.get_uint32("conn_count") + header.get_uint32("chunk_count")
            return header.get_uint64("index_pos"), count
    return None


def ros1_is_complete(path: Path) -> bool:
    """Whether a ROS 1 bag holds its whole index, as a bag whose recorder closed it does."""
    size = path.stat().st_size
    with path.open("rb") as stream:
        if stream.read(len(ROS1_MAGIC)) != ROS1_MAGIC:
            return False
        try:
            index = _index_of(stream, size, path)
            if index is None:
                return False
            index_pos, records = index
            if not 0 < index_pos <= size:
                return False
            stream.seek(index_pos)
            frames = list(_frames(stream, index_pos, size, path))
        except InputError:
            return True  # damaged, not cut: the normal reader reports it
    return len(frames) >= records and all(f.complete for f in frames)


class Ros1RecoveryReader:
    """Reads the complete messages of a truncated ROS 1 bag, then the loss."""

    name = "ros1-recovery"

    def read(self, recording: Recording, options: ReadOptions) -> Iterator[Record]:
        """Yield the segments on ``options.topic`` in file order, then a :class:`Truncated`.

        Raises:
            InputError: A record that is there does not parse, or the topic carries
                something else; or all chunks are there and none has the topic.
        """
        path = recording.path
        size = path.stat().st_size
        decoder = Decoder(recording, options.topic, ros1=True)
        data_complete = yield from _read(path, size, decoder)
        if data_complete and not decoder.has_topic:
            topics = ", ".join(decoder.topics) or "none"
            msg = f"no topic {options.topic!r} (topics: {topics}); choose one with --topic"
            raise InputError(path, msg)
        yield Truncated.at(path, size, decoder.recovered, data_complete=data_complete)


def _read(path: Path, size: int, decoder: Decoder) -> Generator[Record, None, bool]:
    """Yield the records of the bag's complete messages.

    Returns:
        Whether all its chunks were there (only the index after them was cut).
    """
    with path.open("rb") as stream:
        if stream.read(len(ROS1_MAGIC)) != ROS1_MAGIC:
            return False  # cut inside the magic
        index = _index_of(stream, size, path)
        if index is None:
            return False
        index_pos, _ = index
        # The data ends where the index starts; a bag never closed has index_pos 0.
        end = index_pos if 0 < index_pos <= size else size
        for frame in _frames(stream, stream.tell(), end, path):
            if frame.op == RecordType.CHUNK:
                inner = _chunk_data(frame, path)
                for record in _frames(BytesIO(inner), 0, len(inner), path):
                    if not record.complete:
                        if frame.complete:  # a whole chunk holds whole records
                            raise InputError(path, "damaged chunk: its last record is cut")
                        break
                    yield from _handle(record, decoder, path)
            elif frame.complete:
                yield from _handle(frame, decoder, path)
            if not frame.complete:
                return False
        return end == index_pos


def _chunk_data(frame: _Frame, path: Path) -> bytes:
    """The uncompressed records of a chunk: all of them, or the readable start of a cut one."""
    with library_errors(path):
        compression = frame.header.get_string("compression")
    if not frame.complete:
        return decompress_prefix(frame.data, compression, path)
    if compression not in decompressors:
        raise InputError(path, f"chunk compression {compression!r} is not supported")
    with library_errors(path, "unreadable chunk"):
        return decompressors[compression](frame.data)


def _handle(frame: _Frame, decoder: Decoder, path: Path) -> Iterator[Record]:
    if frame.op == RecordType.CONNECTION:
        with library_errors(path):
            conn = frame.header.get_uint32("conn")
            topic = frame.header.get_string("topic")
            fields = Header.read(BytesIO(_UINT32.pack(len(frame.data)) + frame.data))
            msgtype = normalize_msgtype(fields.get_string("type"))
            definition = fields.get_string("message_definition")
            digest = fields.get_string("md5sum")
        decoder.add_ros(conn, normalize(topic), msgtype, ("msg", definition), digest)
    elif frame.op == RecordType.MSGDATA:
        with library_errors(path):
            conn = frame.header.get_uint32("conn")
            log_time = frame.header.get_time("time")
        decoded = decoder.decode(conn, log_time, frame.data)
        if decoded is not None:
            yield decoded
