"""Truncated MCAP files (CDR or JSON channels), read in file order.

An MCAP file is complete when it ends with its footer and magic: the normal readers
(rosbags for CDR, mcap's seeking reader for JSON) need them, as they find the messages
through the summary the footer points to. A recorder that crashed leaves a file without
them, usually cut inside a record; such a file (or a ROS 2 bag whose mcap storage file
is one) is read here from the start with mcap's
:class:`~mcap.stream_reader.StreamReader`, and every complete message on the annotation
topic is decoded as the normal readers would decode it.

The stream reader stops with an exception at the cut, but a damaged record stops it as
well: the framing (opcode, length) of the record it was reading tells them apart, as a
record that runs past the end of the file is the cut. It also drops a cut chunk whole,
though the chunk's readable start may hold complete messages (every one before the cut
when uncompressed, those of its complete compression blocks otherwise); they are parsed
here with mcap's record classes.
"""

from __future__ import annotations

import struct
from collections.abc import Generator, Iterator
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path
from typing import BinaryIO, Final

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, DataEnd, McapRecord, Message, Schema
from mcap.stream_reader import StreamReader

from pipeline.errors import InputError
from pipeline.io.readers.base import ReadOptions, Recording, library_errors
from pipeline.io.readers.recovery import (
    Decoder,
    DefinitionFormat,
    decompress_prefix,
    read_within,
)
from pipeline.io.records import Record, Truncated

__all__ = ["MCAP_MAGIC", "McapRecoveryReader", "mcap_is_complete", "truncated_storage"]

MCAP_MAGIC: Final = b"\x89MCAP0\r\n"
_FOOTER_START: Final = bytes([Opcode.FOOTER]) + struct.pack("<Q", 20)  # opcode, length
_TAIL: Final = len(_FOOTER_START) + 20 + len(MCAP_MAGIC)  # footer record, closing magic
_RECORD_HEAD: Final = struct.Struct("<BQ")  # opcode, length of the body
_CHUNK_HEAD: Final = struct.Struct("<QQQII")  # times, uncompressed size, crc, len(compression)
_DEFINITION_FORMATS: Final[dict[str, DefinitionFormat]] = {
    "ros2msg": "msg",
    "ros2idl": "idl",
    "omgidl": "idl",
}


def mcap_is_complete(path: Path) -> bool:
    """Whether an MCAP file ends with its footer and closing magic, as a finished one does."""
    size = path.stat().st_size
    if size < len(MCAP_MAGIC) + _TAIL:
        return False
    with path.open("rb") as stream:
        stream.seek(size - _TAIL)
        tail = stream.read(_TAIL)
    return tail.startswith(_FOOTER_START) and tail.endswith(MCAP_MAGIC)


def truncated_storage(bag: Path) -> list[Path]:
    """Return the mcap storage files of a ROS 2 bag directory that are not complete."""
    return [f for f in sorted(bag.glob("*.mcap")) if not mcap_is_complete(f)]


@dataclass(frozen=True, slots=True)
class _Frame:
    opcode: int
    body: bytes
    complete: bool  # False for the last record of a cut stream: body is its start only


def _frames(stream: BinaryIO, start: int, end: int) -> Iterator[_Frame]:
    """Yield the records from offset ``start`` to ``end`` (of a cut chunk's data).

    The last one may be cut; one whose opcode and length are not all there is not
    yielded. Lengths are trusted only up to ``end``, so a damaged one makes no huge read.
    """
    pos = start
    while end - pos >= _RECORD_HEAD.size:
        opcode, length = _RECORD_HEAD.unpack(stream.read(_RECORD_HEAD.size))
        pos += _RECORD_HEAD.size
        body, pos = read_within(stream, length, pos, end)
        yield _Frame(opcode, body, complete=len(body) == length)
        if len(body) < length:
            return


class McapRecoveryReader:
    """Reads the complete messages of a truncated MCAP file or ROS 2 mcap bag, then the loss."""

    name = "mcap-recovery"

    def read(self, recording: Recording, options: ReadOptions) -> Iterator[Record]:
        """Yield the segments on ``options.topic`` in file order, then a :class:`Truncated`.

        A bag directory's complete storage files are read the same way; each cut one
        gets its own :class:`Truncated`.

        Raises:
            InputError: The file is damaged before the cut (a bad checksum, a record
                that does not parse), or the topic carries something else; or the data
                section is complete and holds no channel on the topic.
        """
        path = recording.path
        files = sorted(path.glob("*.mcap")) if path.is_dir() else [path]
        for file in files:
            complete = mcap_is_complete(file)
            decoder = Decoder(recording, options.topic)
            data_complete = yield from _read_file(file, decoder)
            if data_complete and not decoder.has_topic:
                topics = ", ".join(decoder.topics) or "none"
                msg = f"no topic {options.topic!r} (topics: {topics}); choose one with --topic"
                raise InputError(path, msg)
            if not complete:
                yield Truncated.at(
                    path,
                    file.stat().st_size,
                    decoder.recovered,
                    data_complete=data_complete,
                    storage=file.name if path.is_dir() else None,
                )


def _read_file(file: Path, decoder: Decoder) -> Generator[Record, None, bool]:
    """Yield the records of one file's complete messages.

    Returns:
        Whether its data section (up to the DataEnd record) was all there.

    Raises:
        InputError: A record before the cut is damaged.
    """
    size = file.stat().st_size
    schemas: dict[int, Schema] = {}
    with file.open("rb") as stream:
        magic = stream.read(len(MCAP_MAGIC))
        if magic != MCAP_MAGIC:
            if MCAP_MAGIC.startswith(magic):  # cut inside the magic
                return False
            raise InputError(decoder.recording.path, f"{file.name} is not an MCAP file")
        stream.seek(0)
        # No record is longer than the file: the limit keeps a damaged length from
        # making a huge read.
        records = StreamReader(stream, validate_crcs=True, record_size_limit=size).records
        end = len(MCAP_MAGIC)  # where the last complete top-level record ends
        while True:
            try:
                record = next(records)
            except StopIteration:
                return True  # the footer: a complete storage file of a bag
            except Exception as err:  # a cut or damage, told apart here
                cut = _cut_record(stream, end, size)
                if cut is None:
                    reason = f"unreadable recording: {err or type(err).__name__}"
                    raise InputError(decoder.recording.path, reason) from err
                if cut.opcode == Opcode.CHUNK:
                    for inner in _cut_chunk(cut.body, file):
                        yield from _handle(inner, schemas, decoder)
                return False
            # The reader yields a chunk's records once it has read all of the chunk.
            end = stream.tell()
            if isinstance(record, DataEnd):
                return True  # the summary after it holds no messages
            yield from _handle(record, schemas, decoder)


def _cut_record(stream: BinaryIO, start: int, size: int) -> _Frame | None:
    """Return the record at ``start`` if it runs past the end of the file, else ``None``."""
    stream.seek(start)
    head = stream.read(_RECORD_HEAD.size)
    if len(head) < _RECORD_HEAD.size:
        return _Frame(-1, b"", complete=False)  # cut inside its opcode or length
    opcode, length = _RECORD_HEAD.unpack(head)
    if start + len(head) + length <= size:
        return None
    return _Frame(opcode, stream.read(), complete=False)


def _parse_inner(frame: _Frame, stream: ReadDataStream) -> list[McapRecord]:
    """Parse a record that may sit inside a chunk (the only ones extract needs)."""
    if frame.opcode == Opcode.SCHEMA:
        return [Schema.read(stream)]
    if frame.opcode == Opcode.CHANNEL:
        return [Channel.read(stream)]
    if frame.opcode == Opcode.MESSAGE:
        return [Message.read(stream, len(frame.body))]
    return []  # indexes, attachments, metadata: no annotations there


def _cut_chunk(body: bytes, file: Path) -> list[McapRecord]:
    """Parse the complete records at the start of a chunk whose end was cut off."""
    if len(body) < _CHUNK_HEAD.size:
        return []
    *_, compression_length = _CHUNK_HEAD.unpack_from(body)
    start = _CHUNK_HEAD.size + compression_length + 8  # after the compression and data length
    if len(body) < start:
        return []
    with library_errors(file):
        compression = body[_CHUNK_HEAD.size : start - 8].decode()
    data = decompress_prefix(body[start:], compression, file)
    records: list[McapRecord] = []
    for frame in _frames(BytesIO(data), 0, len(data)):
        if not frame.complete:
            break
        with library_errors(file):
            records += _parse_inner(frame, ReadDataStream(BytesIO(frame.body)))
    return records


def _handle(record: McapRecord, schemas: dict[int, Schema], decoder: Decoder) -> Iterator[Record]:
    if isinstance(record, Schema):
        schemas[record.id] = record
    elif isinstance(record, Channel):
        if record.message_encoding != "cdr":
            decoder.add_json(record.id, record.topic, record.message_encoding)
            return
        schema = schemas.get(record.schema_id)
        if schema is None:
            # rosbags names a channel without a schema so; the topic check rejects it.
            decoder.add_ros(record.id, record.topic, "__schemaless__", ("", ""))
            return
        fmt = _DEFINITION_FORMATS.get(schema.encoding, "")
        with library_errors(decoder.recording.path):
            text = schema.data.decode()
        decoder.add_ros(record.id, record.topic, schema.name, (fmt, text))
    elif isinstance(record, Message):
        decoded = decoder.decode(record.channel_id, record.log_time, record.data)
        if decoded is not None:
            yield decoded
