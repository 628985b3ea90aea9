"""Every format extract reads gives the same keypoint table for the same demonstrations."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
from conftest import FORMATS

from pipeline.io import writers
from pipeline.io.keypoints import read_keypoints
from pipeline.io.messages import DEFAULT_TOPIC
from pipeline.model.actions import Observation
from pipeline.stages.extract import extract

Row = dict[str, Any]

# How each ROS/MCAP format of conftest.FORMATS names the recording of a demonstration.
RECORDING_SUFFIX = {
    "mcap-ros2": ".mcap",
    "mcap-ros2-string": ".mcap",
    "mcap-json": ".mcap",
    "ros2-sqlite3": "",  # a bag directory
    "ros2-mcap": "",
    "ros2-string": "",
    "ros1": ".bag",
    "ros1-string": ".bag",
}


def expected_rows(observations: Sequence[Observation]) -> list[Row]:
    """The keypoint table built by hand: sorted by demo, hand, start; seq_idx per hand."""
    ordered = sorted(observations, key=lambda o: (o.demo_id, o.hand, o.start_ns))
    rows: list[Row] = []
    for obs in ordered:
        before = [r for r in rows if (r["demo_id"], r["hand"]) == (obs.demo_id, obs.hand)]
        rows.append(
            {
                "demo_id": obs.demo_id,
                "hand": obs.hand,
                "seq_idx": len(before),
                "verb": obs.verb,
                "object": obs.object,
                "action": f"{obs.verb} {obs.object}" if obs.object else obs.verb,
                "start_ns": obs.start_ns,
                "end_ns": obs.end_ns,
            }
        )
    return rows


def extract_table(sources: Sequence[Path], out: Path) -> pd.DataFrame:
    extract(sources, out, show_progress=False)
    return read_keypoints(out)


def rows_without_source(frame: pd.DataFrame) -> list[Row]:
    return [
        {str(key): value for key, value in row.items() if key != "source"}
        for row in frame.to_dict("records")
    ]


@pytest.mark.parametrize("fmt", sorted(FORMATS))
def test_extract_gives_the_hand_built_keypoint_table_for_every_format(
    fmt: str, demos: list[Observation], tmp_path: Path
) -> None:
    recordings = FORMATS[fmt](tmp_path / "recordings", demos)

    table = extract_table([recordings], tmp_path / "keypoints.parquet")

    assert rows_without_source(table) == expected_rows(demos)
    assert table["start_ns"].dtype == "int64"
    assert table["end_ns"].dtype == "int64"


@pytest.mark.parametrize("fmt", sorted(set(FORMATS) - {"csv"}))
def test_ros_and_mcap_sources_name_the_file_topic_and_log_time(
    fmt: str, demos: list[Observation], tmp_path: Path
) -> None:
    recordings = FORMATS[fmt](tmp_path / "recordings", demos)

    table = extract_table([recordings], tmp_path / "keypoints.parquet")

    # The writers log each annotation at the end of its segment.
    suffix = RECORDING_SUFFIX[fmt]
    expected = [
        f"{recordings / (demo + suffix)}:{DEFAULT_TOPIC}@{end}"
        for demo, end in zip(table["demo_id"], table["end_ns"], strict=True)
    ]
    assert table["source"].tolist() == expected


def test_csv_sources_name_the_file_and_line(demos: list[Observation], tmp_path: Path) -> None:
    recordings = FORMATS["csv"](tmp_path / "recordings", demos)

    table = extract_table([recordings], tmp_path / "keypoints.parquet")

    # conftest writes the observations in list order after the header (line 1).
    line_of = {(o.demo_id, o.hand, o.start_ns): i + 2 for i, o in enumerate(demos)}
    expected = [
        f"{recordings / 'labels.csv'}:line {line_of[demo, hand, start]}"
        for demo, hand, start in zip(
            table["demo_id"], table["hand"], table["start_ns"], strict=True
        )
    ]
    assert table["source"].tolist() == expected


def test_every_format_gives_an_identical_table(demos: list[Observation], tmp_path: Path) -> None:
    tables = {
        fmt: extract_table([write(tmp_path / fmt, demos)], tmp_path / f"{fmt}.parquet")
        for fmt, write in FORMATS.items()
    }

    reference = tables["csv"].drop(columns="source")
    for fmt, table in tables.items():
        pd.testing.assert_frame_equal(table.drop(columns="source"), reference, obj=fmt)


def test_csv_record_spanning_lines_is_named_by_its_first_line(tmp_path: Path) -> None:
    path = tmp_path / "labels.csv"
    writers.write_csv(
        path,
        [
            Observation("take\nwith\nnewlines", "left", "hold", "cup", 0, 10),
            Observation("take_b", "left", "hold", "cup", 0, 10),
        ],
    )

    table = extract_table([path], tmp_path / "keypoints.parquet")

    assert table["demo_id"].tolist() == ["take\nwith\nnewlines", "take_b"]
    assert table["source"].tolist() == [f"{path}:line 2", f"{path}:line 5"]


def test_kit_labels_give_the_same_rows_as_the_same_observations_as_csv(
    kit_demo: list[Observation], tmp_path: Path
) -> None:
    kit_dir = tmp_path / "kit"
    kit_dir.mkdir()
    writers.write_bimacs(kit_dir / "take_0.json", kit_demo)
    csv_path = tmp_path / "take_0.csv"
    writers.write_csv(csv_path, kit_demo)

    kit = extract_table([kit_dir], tmp_path / "kit.parquet")
    from_csv = extract_table([csv_path], tmp_path / "csv.parquet")

    assert rows_without_source(kit) == rows_without_source(from_csv)
    assert rows_without_source(kit) == expected_rows(kit_demo)
    # idle and unknown are kept by extract (fit drops them).
    assert {"idle", "unknown"} <= set(kit["verb"])
    # The KIT records are the action positions of each hand's label list.
    label = kit_dir / "take_0.json"
    assert kit["source"].tolist() == [
        *(f"{label}:left_hand[{pos}]" for pos in (1, 3, 5)),
        *(f"{label}:right_hand[{pos}]" for pos in (1, 3, 5, 7, 9)),
    ]
