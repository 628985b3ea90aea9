"""The keypoint table: its contract, deterministic bytes, metadata, and checks on reading."""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from conftest import FORMATS

from pipeline.errors import InputError
from pipeline.io.keypoints import (
    InputDigest,
    check_segments,
    keypoint_schema,
    keypoints_table,
    read_keypoints,
    read_observations,
    write_keypoints,
)
from pipeline.io.messages import DEFAULT_TOPIC
from pipeline.io.records import Segment
from pipeline.model.actions import Observation
from pipeline.stages.extract import ExtractOptions, extract

CONTRACT = Path(__file__).resolve().parents[2] / "schemas" / "keypoints.schema.json"
SORT_KEYS = ("demo_id", "hand", "start_ns", "end_ns", "action", "source")


def segments_of(observations: list[Observation]) -> list[Segment]:
    path = Path("labels.csv")
    return [Segment.read(o, path, f"line {i + 2}", "labels") for i, o in enumerate(observations)]


def good_table(observations: list[Observation]) -> pa.Table:
    kept, rejected = check_segments(segments_of(observations))
    assert rejected == []
    digest = InputDigest("labels.csv", "0" * 64)
    return keypoints_table(kept, [digest], {"fps": 30.0})


def write_rows(
    path: Path, table: pa.Table, change: Callable[[list[dict[str, Any]]], None]
) -> Path:
    """Write ``table`` with its rows changed by ``change``, schema and metadata kept."""
    rows = table.to_pylist()
    change(rows)
    pq.write_table(pa.Table.from_pylist(rows, schema=table.schema), path)
    return path


# --- the contract ----------------------------------------------------------------------


def test_keypoint_schema_has_the_columns_of_the_contract() -> None:
    contract = json.loads(CONTRACT.read_text(encoding="utf-8"))
    assert [(f.name, str(f.type), f.nullable) for f in keypoint_schema()] == [
        (c["name"], c["type"], False) for c in contract["columns"]
    ]
    assert tuple(contract["sort_by"]) == SORT_KEYS


def test_keypoints_table_sorts_rows_and_numbers_each_hand(demos: list[Observation]) -> None:
    table = good_table(list(reversed(demos)))
    frame = table.to_pandas()
    assert list(frame.columns) == [f.name for f in keypoint_schema()]
    assert frame.equals(frame.sort_values(list(SORT_KEYS)).reset_index(drop=True))
    left_01 = frame[(frame["demo_id"] == "demo_01") & (frame["hand"] == "left")]
    assert list(left_01["seq_idx"]) == [0, 1, 2, 3, 4]
    assert list(left_01["action"]) == [
        "approach cup",
        "lift cup",
        "hold cup",
        "place cup",
        "retreat",
    ]


# --- bytes and metadata ----------------------------------------------------------------


@pytest.mark.parametrize("fmt", sorted(FORMATS))
def test_extract_gives_byte_identical_tables_for_the_same_inputs(
    tmp_path: Path, demos: list[Observation], fmt: str
) -> None:
    source = FORMATS[fmt](tmp_path / "rec", demos)
    first, second = tmp_path / "a" / "keypoints.parquet", tmp_path / "b" / "keypoints.parquet"
    extract([source], first, show_progress=False)
    extract([source], second, show_progress=False)
    assert first.read_bytes() == second.read_bytes()
    assert len(read_keypoints(first)) == len(demos)


def test_write_keypoints_gives_the_same_bytes_for_the_same_table(
    tmp_path: Path, demos: list[Observation]
) -> None:
    write_keypoints(good_table(demos), tmp_path / "a.parquet")
    write_keypoints(good_table(demos), tmp_path / "b.parquet")
    assert (tmp_path / "a.parquet").read_bytes() == (tmp_path / "b.parquet").read_bytes()


def _sha256_of_bag(bag: Path) -> str:
    """The digest of a ROS 2 bag: each file's relative path, a NUL, then its bytes, sorted."""
    digest = hashlib.sha256()
    for file in sorted(p for p in bag.rglob("*") if p.is_file()):
        digest.update(file.relative_to(bag).as_posix().encode() + b"\0")
        digest.update(file.read_bytes())
    return digest.hexdigest()


def test_keypoint_metadata_carries_the_inputs_sha256_and_the_parameters(
    tmp_path: Path, demos: list[Observation]
) -> None:
    csv_path = FORMATS["csv"](tmp_path / "csv", demos[:10]) / "labels.csv"
    bag = FORMATS["ros2-sqlite3"](tmp_path / "bags", demos[10:]) / "demo_02"
    out = tmp_path / "keypoints.parquet"
    extract([csv_path, bag], out, ExtractOptions(fps=25.0), show_progress=False)

    metadata = pq.read_schema(out).metadata
    assert metadata[b"ttm.schema"] == b"keypoints/1"
    inputs = [  # paths relative to the table's folder
        {"path": "csv/labels.csv", "sha256": hashlib.sha256(csv_path.read_bytes()).hexdigest()},
        {"path": "bags/demo_02", "sha256": _sha256_of_bag(bag)},
    ]
    parameters = {"fps": 25.0, "skip_invalid": False, "topic": DEFAULT_TOPIC}
    assert json.loads(metadata[b"ttm.inputs"]) == inputs
    assert json.loads(metadata[b"ttm.parameters"]) == parameters
    frame = read_keypoints(out)
    assert frame.attrs["ttm.inputs"] == inputs
    assert frame.attrs["ttm.parameters"] == parameters


def test_keypoint_metadata_changes_when_an_input_changes(
    tmp_path: Path, demos: list[Observation]
) -> None:
    csv_path = FORMATS["csv"](tmp_path / "csv", demos) / "labels.csv"
    out = tmp_path / "keypoints.parquet"
    extract([csv_path], out, show_progress=False)
    before = read_keypoints(out).attrs["ttm.inputs"]
    csv_path.write_bytes(csv_path.read_bytes() + b"\n")  # same rows, other bytes
    extract([csv_path], out, show_progress=False)
    after = read_keypoints(out).attrs["ttm.inputs"]
    assert before[0]["sha256"] != after[0]["sha256"]
    assert after[0]["sha256"] == hashlib.sha256(csv_path.read_bytes()).hexdigest()


# --- reading checks the contract -------------------------------------------------------


def test_read_keypoints_returns_the_table_as_written(
    tmp_path: Path, demos: list[Observation]
) -> None:
    table = good_table(demos)
    write_keypoints(table, tmp_path / "keypoints.parquet")
    frame = read_keypoints(tmp_path / "keypoints.parquet")
    assert frame.equals(table.to_pandas())
    assert frame.attrs["ttm.parameters"] == {"fps": 30.0}


def test_read_keypoints_rejects_a_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "keypoints.parquet"
    with pytest.raises(InputError, match=f"^{re.escape(str(path))}: no such file$"):
        read_keypoints(path)


def test_read_keypoints_rejects_a_file_that_is_not_parquet(tmp_path: Path) -> None:
    path = tmp_path / "keypoints.parquet"
    path.write_bytes(b"demo_id,hand\n")
    with pytest.raises(InputError, match=f"^{re.escape(str(path))}: not a readable Parquet file"):
        read_keypoints(path)


def test_read_keypoints_rejects_a_plain_parquet_table(tmp_path: Path) -> None:
    path = tmp_path / "keypoints.parquet"
    pq.write_table(pa.table({"demo_id": ["d1"], "start_ns": [1]}), path)
    with pytest.raises(
        InputError,
        match=f"^{re.escape(str(path))}: "
        + re.escape("not a keypoint table of version keypoints/1 (found 'no tag')"),
    ):
        read_keypoints(path)


def test_read_keypoints_rejects_another_version_of_the_table(
    tmp_path: Path, demos: list[Observation]
) -> None:
    table = good_table(demos)
    metadata = {**table.schema.metadata, b"ttm.schema": b"keypoints/2"}
    path = tmp_path / "keypoints.parquet"
    pq.write_table(table.replace_schema_metadata(metadata), path)
    with pytest.raises(InputError, match=re.escape("(found 'keypoints/2')")) as err:
        read_keypoints(path)
    assert err.value.path == path


def test_read_keypoints_rejects_a_table_without_a_column(
    tmp_path: Path, demos: list[Observation]
) -> None:
    table = good_table(demos)
    path = tmp_path / "keypoints.parquet"
    pq.write_table(table.drop_columns(["source"]), path)
    with pytest.raises(
        InputError,
        match="^" + re.escape(f"{path}: columns do not match keypoints.schema.json"),
    ):
        read_keypoints(path)


def test_read_keypoints_rejects_a_column_of_another_type(
    tmp_path: Path, demos: list[Observation]
) -> None:
    table = good_table(demos)
    index = table.schema.get_field_index("seq_idx")
    wider = table.set_column(
        index, pa.field("seq_idx", pa.int64(), nullable=False), table["seq_idx"].cast(pa.int64())
    )
    path = tmp_path / "keypoints.parquet"
    pq.write_table(wider, path)
    with pytest.raises(InputError, match=re.escape("columns do not match keypoints.schema.json")):
        read_keypoints(path)


def _end_at_start(rows: list[dict[str, Any]]) -> None:
    rows[2]["end_ns"] = rows[2]["start_ns"]


def _overlap(rows: list[dict[str, Any]]) -> None:
    # By one nanosecond, far below the resolution of a float64 at epoch times.
    rows[3]["start_ns"] = rows[2]["end_ns"] - 1


def _wrong_seq_idx(rows: list[dict[str, Any]]) -> None:
    rows[1]["seq_idx"] = 7


def _right_hand_first(rows: list[dict[str, Any]]) -> None:
    # demo_01's right hand (rows 5..9) before its left hand (rows 0..4).
    rows[:10] = rows[5:10] + rows[0:5]


def _unknown_hand(rows: list[dict[str, Any]]) -> None:
    for row in rows[20:25]:
        row["hand"] = "middle"


def _wrong_action(rows: list[dict[str, Any]]) -> None:
    rows[4]["action"] = "retreat cup"


def _empty_verb(rows: list[dict[str, Any]]) -> None:
    rows[4]["verb"] = ""  # retreat, no object
    rows[4]["action"] = ""


BROKEN_RULES: dict[str, tuple[Callable[[list[dict[str, Any]]], None], int, str]] = {
    "end-at-start": (_end_at_start, 2, "breaks rule positive-duration: end is not after start"),
    "overlap": (_overlap, 3, "breaks rule no-overlap: overlaps the previous observation"),
    "wrong-seq-idx": (_wrong_seq_idx, 1, "breaks rule seq-idx: seq_idx is not the rank by start"),
    "unsorted": (_right_hand_first, 0, "breaks rule sorted: rows are not sorted by demo_id, "),
    "unknown-hand": (_unknown_hand, 20, "breaks rule known-hand: "),
    "wrong-action": (_wrong_action, 4, "breaks rule action-id: "),
    "empty-verb": (_empty_verb, 4, "breaks rule verb-given: empty verb"),
}


@pytest.mark.parametrize("case", sorted(BROKEN_RULES))
def test_read_keypoints_names_the_first_row_that_breaks_a_rule(
    tmp_path: Path, demos: list[Observation], case: str
) -> None:
    change, row, reason = BROKEN_RULES[case]
    path = write_rows(tmp_path / "keypoints.parquet", good_table(demos), change)
    for read in (read_keypoints, read_observations):  # with pandas, and without (fit)
        with pytest.raises(
            InputError, match=f"^{re.escape(f'{path}: row {row}: {reason}')}"
        ) as err:
            read(path)
        assert err.value.record == f"row {row}"


def test_write_keypoints_refuses_a_table_that_breaks_a_rule(
    tmp_path: Path, demos: list[Observation]
) -> None:
    table = good_table(demos)
    rows = table.to_pylist()
    _overlap(rows)
    broken = pa.Table.from_pylist(rows, schema=table.schema)
    path = tmp_path / "keypoints.parquet"
    with pytest.raises(ValueError, match="breaks rule no-overlap at row 3"):
        write_keypoints(broken, path)
    assert list(tmp_path.iterdir()) == []


def test_write_keypoints_refuses_a_table_of_another_schema(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="keypoint table has schema"):
        write_keypoints(pa.table({"demo_id": ["d1"]}), tmp_path / "keypoints.parquet")
    assert list(tmp_path.iterdir()) == []
