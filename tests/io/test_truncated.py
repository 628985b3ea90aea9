"""Truncated recordings (a recorder that crashed): what extract recovers, and what it says.

Recordings are written by the real writers, then cut at byte offsets: every offset of one
recording, and of the others the offsets around each message's end, inside the headers,
and a seeded sample. Where a message's record ends is found independently of the
readers: its serialised payload, which ends the record, is searched for in the file
(uncompressed formats), or its chunk's extent is taken from the intact file's summary
(compressed chunks, whose messages only come back with their compression block).
"""

from __future__ import annotations

import random
import re
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import pytest
from conftest import S, error_line, pouring_demo
from mcap.reader import make_reader
from typer.testing import Result

from pipeline.errors import InputError
from pipeline.io import writers
from pipeline.io.messages import (
    ACTION_SEGMENT,
    STRING,
    observation_to_json,
    ros1_typestore,
    ros2_typestore,
    time_from_ns,
)
from pipeline.io.records import Truncated
from pipeline.io.rejected import read_rejected, rejected_path
from pipeline.model.actions import Observation
from pipeline.stages.extract import Extracted, ExtractOptions, read_recordings

Cli = Callable[..., Result]
Row = tuple[str, str, str, str, int, int]

DEMO = pouring_demo("demo_01", 1_700_000_000 * S)
IN_LOG_ORDER = sorted(DEMO, key=lambda o: o.end_ns)  # how the writers log them
SKIP = ExtractOptions(skip_invalid=True)


def ros_payload(obs: Observation, encoding: writers.Encoding, *, ros1: bool) -> bytes:
    """The message as the ROS writers serialise it: ActionSegment or String, CDR or ROS 1."""
    store = ros1_typestore() if ros1 else ros2_typestore()
    if encoding == "string":
        msgtype, msg = STRING, store.types[STRING](data=observation_to_json(obs))
    else:
        time = store.types["builtin_interfaces/msg/Time"]
        msgtype = ACTION_SEGMENT
        msg = store.types[ACTION_SEGMENT](
            demo_id=obs.demo_id,
            hand=obs.hand,
            verb=obs.verb,
            object=obs.object,
            start=time(*time_from_ns(obs.start_ns)),
            end=time(*time_from_ns(obs.end_ns)),
        )
    return bytes(store.serialize_ros1(msg, msgtype) if ros1 else store.serialize_cdr(msg, msgtype))


@dataclass(frozen=True)
class Format:
    """A recording format: its writer, and the payload of a message in the file.

    ``payload`` is ``None`` for compressed chunks, where no payload is in the file as is.
    """

    write: Callable[[Path, Sequence[Observation]], None]
    payload: Callable[[Observation], bytes] | None
    suffix: str  # "" for a ROS 2 bag directory


FORMATS: dict[str, Format] = {
    "mcap-ros2": Format(
        lambda p, o: writers.write_mcap_ros2(p, o, compression="none"),
        lambda o: ros_payload(o, "segment", ros1=False),
        ".mcap",
    ),
    "mcap-ros2-string": Format(
        lambda p, o: writers.write_mcap_ros2(p, o, encoding="string", compression="none"),
        lambda o: ros_payload(o, "string", ros1=False),
        ".mcap",
    ),
    "mcap-json": Format(
        lambda p, o: writers.write_mcap_json(p, o, chunk_size=None),
        lambda o: observation_to_json(o).encode(),
        ".mcap",
    ),
    "ros2-mcap": Format(
        lambda p, o: writers.write_ros2_bag(p, o, storage="mcap"),
        lambda o: ros_payload(o, "segment", ros1=False),
        "",
    ),
    "ros1": Format(
        writers.write_ros1_bag,
        lambda o: ros_payload(o, "segment", ros1=True),
        ".bag",
    ),
    "ros1-string": Format(
        lambda p, o: writers.write_ros1_bag(p, o, encoding="string"),
        lambda o: ros_payload(o, "string", ros1=True),
        ".bag",
    ),
    # Small chunks, so that a file holds several.
    "mcap-json-zstd": Format(
        lambda p, o: writers.write_mcap_json(p, o, chunk_size=300, compression="zstd"),
        None,
        ".mcap",
    ),
    "mcap-ros2-lz4": Format(
        lambda p, o: writers.write_mcap_ros2(p, o, chunk_size=300, compression="lz4"),
        None,
        ".mcap",
    ),
}
EXACT = sorted(name for name, fmt in FORMATS.items() if fmt.payload is not None)
CHUNKED = sorted(name for name, fmt in FORMATS.items() if fmt.payload is None)


@dataclass(frozen=True)
class Written:
    """A recording as written, and the file to cut (itself, or a bag's storage file)."""

    recording: Path
    storage: Path
    data: bytes

    def cut(self, at: int) -> None:
        self.storage.write_bytes(self.data[:at])


def write(tmp_path: Path, name: str) -> Written:
    fmt = FORMATS[name]
    recording = tmp_path / f"demo_01{fmt.suffix}"
    fmt.write(recording, DEMO)
    storage = next(recording.glob("*.mcap")) if recording.is_dir() else recording
    return Written(recording, storage, storage.read_bytes())


def message_ends(written: Written, payload: Callable[[Observation], bytes]) -> list[int]:
    """Where each message's record ends in the file (its payload is the record's end)."""
    ends: list[int] = []
    for obs in IN_LOG_ORDER:
        data = payload(obs)
        ends.append(written.data.index(data, ends[-1] if ends else 0) + len(data))
    return ends


def chunk_extents(written: Written) -> list[tuple[int, int]]:
    """(first byte, end) of the chunk that holds each message, from the intact summary."""
    with written.storage.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    extents = []
    for obs in IN_LOG_ORDER:
        [chunk] = [
            c
            for c in summary.chunk_indexes
            if c.message_start_time <= obs.end_ns <= c.message_end_time
        ]
        extents.append((chunk.chunk_start_offset, chunk.chunk_start_offset + chunk.chunk_length))
    return extents


def sample_cuts(size: int, ends: Sequence[int]) -> list[int]:
    """Cuts in the magic and headers, around each message's end, and a seeded sample."""
    cuts = {0, 1, 5, 8, 9, 12, 13, 17, 40, size - 1}
    cuts |= {end + d for end in ends for d in (-1, 0, 1)}
    cuts |= set(random.Random(size).sample(range(size), 25))  # noqa: S311 - test data
    return sorted(c for c in cuts if 0 <= c < size)


def rows(observations: Sequence[Observation]) -> list[Row]:
    return sorted(
        (o.demo_id, o.hand, o.verb, o.object, o.start_ns, o.end_ns) for o in observations
    )


def table_rows(extracted: Extracted) -> list[Row]:
    return sorted(
        (r["demo_id"], r["hand"], r["verb"], r["object"], r["start_ns"], r["end_ns"])
        for r in extracted.table.to_pylist()
    )


def recovered_at(written: Written, at: int) -> int:
    """Cut the recording at ``at``; check what extract keeps and reports; return the count.

    The kept rows must be exactly the first messages written, and the one rejected entry
    the truncation, naming the recording, the cut and the count (at byte 0, an empty
    file: nothing to recover).
    """
    written.cut(at)
    extracted = read_recordings([written.recording], SKIP, show_progress=False)
    if at == 0:  # nothing of a recording was written: an empty file, not a cut one
        [empty] = extracted.rejected
        assert (empty.path, empty.record) == (written.recording, None)
        assert "empty file (0 bytes)" in empty.reason
        assert extracted.truncated == ()
        assert extracted.table.num_rows == 0
        return 0
    [truncated] = extracted.rejected
    assert isinstance(truncated, Truncated)
    assert extracted.truncated == (truncated,)
    assert truncated.path == written.recording
    assert truncated.record is None
    assert truncated.size == at
    k = truncated.recovered
    assert table_rows(extracted) == rows(IN_LOG_ORDER[:k])
    assert f" truncated at byte {at}" in truncated.reason
    return k


def fails_at(written: Written, at: int, recovered: int) -> None:
    """Without skip_invalid, the cut recording is one clear error naming it and the cut."""
    written.cut(at)
    with pytest.raises(InputError) as caught:
        read_recordings([written.recording], show_progress=False)
    assert caught.value.path == written.recording
    if at == 0:
        assert "empty file (0 bytes)" in caught.value.reason
        return
    noun = "message" if recovered == 1 else "messages"
    assert caught.value.reason.endswith(
        f"truncated at byte {at} (a recorder that stopped mid-write?); "
        f"--skip-invalid keeps the {recovered} complete {noun} before the cut"
    )


# --- what is recovered -------------------------------------------------------------------


@pytest.mark.slow
def test_every_cut_of_a_ros2_mcap_recovers_exactly_the_messages_that_end_before_it(
    tmp_path: Path,
) -> None:
    written = write(tmp_path, "mcap-ros2")
    payload = FORMATS["mcap-ros2"].payload
    assert payload is not None
    ends = message_ends(written, payload)
    size = len(written.data)
    for at in range(size):
        assert recovered_at(written, at) == sum(end <= at for end in ends), at
    written.cut(size)
    whole = read_recordings([written.recording], SKIP, show_progress=False)
    assert table_rows(whole) == rows(DEMO)
    assert whole.rejected == ()


@pytest.mark.parametrize("name", EXACT)
def test_a_cut_recording_keeps_each_message_whose_record_ends_before_the_cut(
    tmp_path: Path, name: str
) -> None:
    written = write(tmp_path, name)
    payload = FORMATS[name].payload
    assert payload is not None
    ends = message_ends(written, payload)
    for at in sample_cuts(len(written.data), ends):
        expected = sum(end <= at for end in ends)
        assert recovered_at(written, at) == expected, at
        fails_at(written, at, expected)


@pytest.mark.parametrize("name", CHUNKED)
def test_a_cut_compressed_chunk_loses_at_most_its_own_messages(tmp_path: Path, name: str) -> None:
    written = write(tmp_path, name)
    extents = chunk_extents(written)
    assert len(set(extents)) >= 3  # several chunks
    ends = sorted({end for _, end in extents})
    for at in sample_cuts(len(written.data), ends):
        in_whole_chunks = sum(end <= at for _, end in extents)
        in_begun_chunks = sum(start < at for start, _ in extents)
        assert in_whole_chunks <= recovered_at(written, at) <= in_begun_chunks, at


@pytest.mark.parametrize("name", ["mcap-json", "ros1", "ros2-mcap"])
def test_a_cut_after_the_last_message_loses_only_the_index(tmp_path: Path, name: str) -> None:
    written = write(tmp_path, name)
    at = len(written.data) - 1  # the closing magic or the index's last byte
    written.cut(at)
    extracted = read_recordings([written.recording], SKIP, show_progress=False)
    assert table_rows(extracted) == rows(DEMO)
    [truncated] = extracted.truncated
    assert truncated.data_complete
    what = f"storage file {written.storage.name}" if name == "ros2-mcap" else "file"
    assert truncated.reason == (
        f"{what} truncated at byte {at}, after its last message: "
        f"all {len(DEMO)} messages recovered, only the index lost"
    )


def test_a_ros2_bag_with_a_cut_storage_file_is_named_with_the_file(tmp_path: Path) -> None:
    written = write(tmp_path, "ros2-mcap")
    payload = FORMATS["ros2-mcap"].payload
    assert payload is not None
    at = message_ends(written, payload)[3] + 2  # four whole messages, the fifth cut
    written.cut(at)
    extracted = read_recordings([written.recording], SKIP, show_progress=False)
    assert table_rows(extracted) == rows(IN_LOG_ORDER[:4])
    [truncated] = extracted.truncated
    assert truncated.path == written.recording  # the bag, as the normal reader names it
    assert truncated.reason == (
        f"storage file {written.storage.name} truncated at byte {at}: "
        "4 complete messages recovered, the rest lost"
    )


def test_a_ros1_bag_its_recorder_never_closed_is_read_to_its_end(tmp_path: Path) -> None:
    # A recorder writes index_pos 0 into the bag header first and the real one on close;
    # killed before, it leaves a bag whose header points to no index.
    written = write(tmp_path, "ros1")
    data = bytearray(written.data)
    field = data.index(b"index_pos=") + len(b"index_pos=")
    (index_pos,) = struct.unpack_from("<Q", data, field)
    data[field : field + 8] = bytes(8)
    crashed = Written(written.recording, written.storage, bytes(data[:index_pos]))
    crashed.cut(index_pos)
    extracted = read_recordings([crashed.recording], SKIP, show_progress=False)
    assert table_rows(extracted) == rows(DEMO)
    [truncated] = extracted.truncated
    assert truncated.recovered == len(DEMO)


def test_a_damaged_chunk_before_the_cut_is_an_error_not_a_cut(tmp_path: Path) -> None:
    path = tmp_path / "demo_01.mcap"
    writers.write_mcap_json(path, DEMO, chunk_size=300, compression="none")
    data = bytearray(path.read_bytes())
    data[data.index(b'"hand":"') + len(b'"hand":"')] ^= 0x20  # inside the first chunk
    path.write_bytes(bytes(data[:-1]))  # every chunk whole, so each is checked
    with pytest.raises(InputError, match=r"unreadable recording: crc validation failed") as err:
        read_recordings([path], show_progress=False)
    assert err.value.path == path
    # With skip_invalid the stage keeps what came before the damage: here nothing.
    extracted = read_recordings([path], SKIP, show_progress=False)
    assert extracted.table.num_rows == 0
    [rejected] = extracted.rejected
    assert not isinstance(rejected, Truncated)
    assert rejected.reason.startswith("unreadable recording: crc validation failed")


def test_a_cut_sqlite_bag_is_rejected_whole(tmp_path: Path) -> None:
    # SQLite pages are not a log: a cut database is unreadable, not recoverable.
    bag = tmp_path / "demo_01"
    writers.write_ros2_bag(bag, DEMO)
    [database] = bag.glob("*.db3")
    data = database.read_bytes()
    database.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="unreadable recording: ") as err:
        read_recordings([bag], show_progress=False)
    assert err.value.path == bag
    extracted = read_recordings([bag], SKIP, show_progress=False)
    assert extracted.table.num_rows == 0
    assert [r.path for r in extracted.rejected] == [bag]


# --- the command line --------------------------------------------------------------------


def test_extract_says_what_it_recovered_and_lists_the_loss(cli: Cli, tmp_path: Path) -> None:
    written = write(tmp_path, "mcap-json")
    payload = FORMATS["mcap-json"].payload
    assert payload is not None
    at = message_ends(written, payload)[6] + 5  # seven whole messages, the eighth cut
    written.cut(at)
    out = tmp_path / "build" / "keypoints.parquet"

    line = error_line(cli("extract", written.recording, "-o", out))
    assert line == (
        f"error: {written.recording}: file truncated at byte {at} (a recorder that stopped "
        "mid-write?); --skip-invalid keeps the 7 complete messages before the cut"
    )
    assert not out.exists()

    result = cli("extract", written.recording, "-o", out, "--skip-invalid")
    assert result.exit_code == 0, result.output
    assert result.stderr.splitlines() == [
        f"extract: 7 observations of 1 demonstration from 1 recording -> {out}",
        (
            f"extract: {written.recording} is truncated at byte {at}: "
            "recovered 7 complete messages before the cut"
        ),
        f"extract: skipped 1 invalid record -> {rejected_path(out)}",
    ]
    [rejected] = read_rejected(rejected_path(out))
    assert rejected.path == written.recording
    assert rejected.record is None
    assert re.fullmatch(
        rf"file truncated at byte {at}: 7 complete messages recovered, the rest lost",
        rejected.reason,
    )
