"""Reading a keypoint table without pandas: its rules on Arrow, and the columns ``fit`` uses.

The rules (:func:`keypoint_violations`) were checked with pandas before; that check is
kept here as the reference, and both must find the same (row, rule, reason) on any
table, broken or not.
"""

from __future__ import annotations

import re
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.errors import InputError
from pipeline.io.keypoints import (
    INT64_MAX,
    InputDigest,
    check_segments,
    keypoint_schema,
    keypoint_violations,
    keypoints_table,
    read_keypoints,
    read_observations,
    table_violations,
    write_keypoints,
)
from pipeline.io.observations import Coded, Observations, numpy_of
from pipeline.io.records import Segment
from pipeline.model.actions import HANDS, Observation, action_id

SORT_KEYS = ["demo_id", "hand", "start_ns", "end_ns", "action", "source"]


def pandas_violations(frame: pd.DataFrame) -> list[tuple[int, str, str]]:
    """The rules as pandas checked them (ttm-pipe up to ee4e399): the reference."""
    found: list[tuple[int, str, str]] = []

    def report(mask: pd.Series[bool], rule: str, reason: str) -> None:
        found.extend((int(row), rule, reason) for row in frame.index[mask.to_numpy()])

    report(frame.isna().any(axis=1), "no-nulls", "a column is null")
    report(~frame["hand"].isin(HANDS), "known-hand", "hand is not 'left' or 'right'")
    report(frame["verb"] == "", "verb-given", "empty verb")
    expected = [action_id(v, o) for v, o in zip(frame["verb"], frame["object"], strict=True)]
    report(
        frame["action"] != pd.Series(expected, index=frame.index, dtype=object),
        "action-id",
        "action is not the id of (verb, object)",
    )
    report(frame["end_ns"] <= frame["start_ns"], "positive-duration", "end is not after start")
    groups = frame.groupby(["demo_id", "hand"], sort=False)
    previous_end = groups["end_ns"].shift(1, fill_value=-INT64_MAX - 1)
    report(frame["start_ns"] < previous_end, "no-overlap", "overlaps the previous observation")
    report(frame["seq_idx"] != groups.cumcount(), "seq-idx", "seq_idx is not the rank by start")
    ordered = frame.sort_values(SORT_KEYS, kind="stable").index
    if not (ordered == frame.index).all():
        report(
            pd.Series(ordered != frame.index, index=frame.index),
            "sorted",
            "rows are not sorted by " + ", ".join(SORT_KEYS),
        )
    return sorted(found)


# Few values per column, so that rows share demos, hands and times, and tie on sort keys;
# text beyond ASCII, where code point order is not what a locale would say.
TIMES = st.sampled_from([-(2**63), -5, 0, 1, 2, 3, 10, 1_700_000_000_000_000_001, INT64_MAX])


@st.composite
def rows(draw: st.DrawFn) -> list[dict[str, Any]]:
    """Rows of a keypoint table, of any validity: often sorted and numbered, as written."""
    found: list[dict[str, Any]] = []
    for _ in range(draw(st.integers(0, 12))):
        verb = draw(st.sampled_from(["", "lift", "hold", "Über"]))
        obj = draw(st.sampled_from(["", "cup", "zebra", "été"]))
        proper = action_id(verb, obj)
        found.append(
            {
                "demo_id": draw(st.sampled_from(["d1", "d2", "Z", "é", "d1 "])),
                "hand": draw(st.sampled_from(["left", "right", "left", "middle", ""])),
                "seq_idx": draw(st.integers(0, 3)),
                "verb": verb,
                "object": obj,
                "action": draw(st.sampled_from([proper, proper, proper, "lift cup", ""])),
                "start_ns": draw(TIMES),
                "end_ns": draw(TIMES),
                "source": draw(st.sampled_from(["a:1", "a:2", "b:1", "ä:1"])),
            }
        )
    for _ in range(draw(st.integers(0, 3)) if found else 0):  # ties on all but source
        copy = dict(draw(st.sampled_from(found)))
        copy["source"] = draw(st.sampled_from(["a:1", "a:2", "b:1", "ä:1"]))
        found.append(copy)
    if draw(st.booleans()):
        found.sort(key=lambda r: tuple(r[k] for k in SORT_KEYS))
    swap = draw(st.booleans())
    if found and swap:  # one swap: a table out of order in one place
        i, j = draw(st.integers(0, len(found) - 1)), draw(st.integers(0, len(found) - 1))
        found[i], found[j] = found[j], found[i]
    if draw(st.booleans()):
        rank: dict[tuple[str, str], int] = {}
        for r in found:
            key = (str(r["demo_id"]), str(r["hand"]))
            r["seq_idx"] = rank[key] = rank.get(key, -1) + 1
    return found


@settings(max_examples=300, deadline=None)
@given(rows())
def test_the_rules_on_arrow_find_what_the_rules_on_pandas_found(
    table_rows: list[dict[str, Any]],
) -> None:
    table = pa.Table.from_pylist(table_rows, schema=keypoint_schema())
    expected = pandas_violations(table.to_pandas())
    assert keypoint_violations(table) == expected
    assert table_violations(table.to_pandas()) == expected


def test_a_null_breaks_no_nulls_on_its_rows() -> None:
    table = pa.Table.from_pylist(
        [
            {"demo_id": "d", "hand": "left", "seq_idx": 0, "verb": "lift", "object": None},
            {"demo_id": "d", "hand": None, "seq_idx": 1, "verb": "lift", "object": "cup"},
            {"demo_id": "d", "hand": "left", "seq_idx": 2, "verb": "lift", "object": "cup"},
        ]
    )
    null = "a column is null"
    assert keypoint_violations(table) == [(0, "no-nulls", null), (1, "no-nulls", null)]


def test_an_empty_table_breaks_no_rule() -> None:
    assert keypoint_violations(keypoint_schema().empty_table()) == []


# --- the columns fit reads -------------------------------------------------------------


def written(tmp_path: Path, observations: list[Observation]) -> Path:
    path = Path("labels.csv")
    segments = [
        Segment.read(o, path, f"line {i + 2}", "labels") for i, o in enumerate(observations)
    ]
    kept, rejected = check_segments(segments)
    assert rejected == []
    out = tmp_path / "keypoints.parquet"
    write_keypoints(keypoints_table(kept, [InputDigest("labels.csv", "0" * 64)]), out)
    return out


def test_read_observations_holds_the_columns_of_read_keypoints(
    tmp_path: Path, demos: list[Observation]
) -> None:
    # A demo id beyond ASCII and one after it in code point order, not in a locale's.
    names = {"demo_01": "é", "demo_02": "z"}
    renamed = [replace(o, demo_id=names.get(o.demo_id, o.demo_id)) for o in demos]
    path = written(tmp_path, renamed)
    frame = read_keypoints(path)
    observations = read_observations(path)
    assert len(observations) == len(frame)
    for column, name in (
        (observations.demo, "demo_id"),
        (observations.hand, "hand"),
        (observations.verb, "verb"),
        (observations.action, "action"),
    ):
        assert column.strings() == frame[name].tolist()
        assert list(column.names) == sorted(set(frame[name]))
    assert observations.demo.names == ("demo_03", "z", "é")
    assert observations.start_ns.tolist() == frame["start_ns"].tolist()
    assert observations.end_ns.tolist() == frame["end_ns"].tolist()
    assert same(Observations.of_frame(frame), observations)


def same(a: Observations | Coded, b: Observations | Coded) -> bool:
    """Whether two sets of columns hold the same codes, names and times."""
    if isinstance(a, Coded) and isinstance(b, Coded):
        return a.names == b.names and np.array_equal(a.codes, b.codes)
    if isinstance(a, Observations) and isinstance(b, Observations):
        return all(
            same(x, y) if isinstance(x, Coded) else np.array_equal(x, y)
            for x, y in ((getattr(a, f.name), getattr(b, f.name)) for f in fields(a))
        )
    return False


def test_read_observations_names_the_file_and_row_as_read_keypoints_does(
    tmp_path: Path, demos: list[Observation]
) -> None:
    path = written(tmp_path, demos)
    rows_ = pq.read_table(path).to_pylist()
    rows_[3]["start_ns"] = rows_[2]["end_ns"] - 1  # overlaps row 2 by a nanosecond
    pq.write_table(pa.Table.from_pylist(rows_, schema=pq.read_schema(path)), path)
    message = f"{path}: row 3: breaks rule no-overlap: overlaps the previous observation"
    for read in (read_keypoints, read_observations):
        with pytest.raises(InputError, match=f"^{re.escape(message)}$"):
            read(path)


def test_an_unreadable_file_gets_the_message_of_pyarrows_reader(tmp_path: Path) -> None:
    path = tmp_path / "keypoints.parquet"
    path.write_bytes(b"PAR1 but not Parquet")
    with pytest.raises(pa.ArrowInvalid) as arrow:
        pq.read_table(path)
    expected = f"{path}: not a readable Parquet file: {arrow.value}"
    with pytest.raises(InputError, match=f"^{re.escape(expected)}$"):
        read_observations(path)


def test_observations_keep_the_rows_asked_for_and_only_the_names_they_use() -> None:
    table = pa.table(
        {
            "demo_id": ["b", "a", "b"],
            "hand": ["left", "left", "right"],
            "verb": ["lift", "hold", "hold"],
            "action": ["lift cup", "hold", "hold"],
            "start_ns": pa.array([3, 1, 2], pa.int64()),
            "end_ns": pa.array([4, 2, 3], pa.int64()),
        }
    )
    observations = Observations.of_table(table)
    kept = observations.take(np.array([True, False, True]))
    assert same(kept.demo, Coded(np.array([0, 0]), ("b",)))
    assert kept.action.strings() == ["lift cup", "hold"]
    assert kept.action.names == ("hold", "lift cup")
    assert kept.start_ns.tolist() == [3, 2]
    numbered = kept.with_actions(Coded.of_strings(["x #1", "x #2"]))
    assert numbered.action.strings() == ["x #1", "x #2"]
    assert numbered.demo is kept.demo
    with pytest.raises(ValueError, match="1 action ids for 2 observations"):
        kept.with_actions(Coded.of_strings(["x"]))


def test_coded_columns_agree_from_arrow_pandas_and_strings() -> None:
    strings = ["z", "é", "Z", "a", "z", "", "ä"]
    expected = Coded.of_strings(strings)
    assert expected.names == ("", "Z", "a", "z", "ä", "é")  # by code point
    assert expected.strings() == strings
    chunked = pa.chunked_array([strings[:3], strings[3:]])
    assert same(Coded.of_arrow(chunked), expected)
    assert same(Coded.of_series(pd.Series(strings)), expected)
    assert same(Coded.of_series(pd.Series(strings, dtype=object)), expected)


def test_numpy_of_reads_an_integer_column_without_pandas_conversion() -> None:
    values = pa.array([5, -1, 2**62, 7], pa.int64())
    assert numpy_of(values.slice(1, 2)).tolist() == [-1, 2**62]
    assert numpy_of(pa.chunked_array([values[:1], values[1:]])).tolist() == values.to_pylist()
    assert numpy_of(pa.array([1, 2], pa.int32())).dtype == np.int32
    assert numpy_of(values.slice(0, 0)).tolist() == []
    with pytest.raises(ValueError, match="nulls"):
        numpy_of(pa.array([1, None], pa.int64()))
    with pytest.raises(TypeError, match="not an integer column: string"):
        numpy_of(pa.array(["a"]))
