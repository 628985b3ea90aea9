"""Label files written by hand in the producers' formats, not by our writers.

The other reader tests write their inputs with ttm-pipe's own writers, which shows that
reader and writer agree, not that the reader reads what the real producers write. The
files under tests/data/ were typed by hand, and every expected value below was worked
out by hand from them (the arithmetic is in the comments), so that a reader that drifts
away from the real format fails here even if our writer drifts with it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from typer.testing import Result

from pipeline import extract, read_keypoints
from pipeline.stages.extract import ExtractOptions

DATA = Path(__file__).resolve().parents[1] / "data"

# The KIT Bimanual Actions Dataset (Dreher, Waechter and Asfour, "Learning Object-Action
# Relations from Bimanual Human Demonstration Using Graph Networks", RA-L 2020) ships its
# action ground truth as bimacs_rgbd_data_ground_truth/subject_<s>/task_<t>_<k|w>_<name>/
# take_<n>.json: {"right_hand": [f0, a0, f1, a1, ..., fN], "left_hand": [...]}, frame
# boundaries at even positions and action ids at odd ones, null where a hand is not
# labelled. The ids are those of the dataset's information page (0 idle, 1 approach,
# 2 retreat, 3 lift, 4 place, 5 hold, 6 pour, ... 13 wipe); the videos run at 30 fps, 83
# of the 540 recordings at 15 fps. The file here is one take of task 3 (pouring), laid out
# as the dataset's loaders quote a file (two-space indent, each list on one line).
KIT_ROOT = DATA / "bimacs_rgbd_data_ground_truth"
KIT_TAKE = KIT_ROOT / "subject_1" / "task_3_k_pouring" / "take_0.json"
KIT_DEMO = "subject_1/task_3_k_pouring/take_0"  # the path below the folder given

# (hand, seq_idx, verb, start_ns, end_ns, record) of the take at 30 fps: frame f starts at
# f / 30 s, rounded to the nanosecond (half to even). Segment i runs from f_i to f_(i+1):
# README ("Extract: recordings in, keypoint table out").
# Note: the dataset's loaders count fN as the last frame of the video (a take has fN + 1
# frames), so there the last segment also holds frame fN; ttm-pipe ends it at fN / fps,
# one frame (33 ms) earlier. Kept as the reader documents it.
KIT_AT_30_FPS = [
    ("left", 0, "idle", 0, 600_000_000, "left_hand[1]"),  # frames 0..18: 18 / 30 = 0.6 s
    ("left", 1, "approach", 600_000_000, 1_300_000_000, "left_hand[3]"),  # 39 / 30 = 1.3 s
    ("left", 2, "hold", 1_300_000_000, 5_400_000_000, "left_hand[5]"),  # 162 / 30 = 5.4 s
    ("left", 3, "unknown", 5_400_000_000, 5_600_000_000, "left_hand[7]"),  # null; 168 / 30
    ("left", 4, "retreat", 5_600_000_000, 6_200_000_000, "left_hand[9]"),  # 186 / 30 = 6.2 s
    ("left", 5, "idle", 6_200_000_000, 7_100_000_000, "left_hand[11]"),  # 213 / 30 = 7.1 s
    # 25 / 30 s = 833,333,333.3 ns, rounded down
    ("right", 0, "idle", 0, 833_333_333, "right_hand[1]"),
    # 47 / 30 s = 1,566,666,666.7 ns, rounded up
    ("right", 1, "approach", 833_333_333, 1_566_666_667, "right_hand[3]"),
    ("right", 2, "lift", 1_566_666_667, 2_200_000_000, "right_hand[5]"),  # 66 / 30 = 2.2 s
    ("right", 3, "pour", 2_200_000_000, 5_000_000_000, "right_hand[7]"),  # 150 / 30 = 5 s
    ("right", 4, "place", 5_000_000_000, 5_700_000_000, "right_hand[9]"),  # 171 / 30 = 5.7 s
    ("right", 5, "retreat", 5_700_000_000, 6_500_000_000, "right_hand[11]"),  # 195 / 30
    ("right", 6, "idle", 6_500_000_000, 7_100_000_000, "right_hand[13]"),  # 213 / 30
]

# A CSV label file as a spreadsheet program saves it ("CSV UTF-8" in Excel): a byte-order
# mark, CRLF line ends, a notes column of the annotator's own (extra columns are
# ignored), quotes only around the cells that need them (a comma, a doubled quote, a line
# break typed within the cell, which spans lines 8-9), empty cells for no object or no
# note, numbers as the cell shows them ("8", "7.75"), and no line end after the last row.
CSV_FILE = DATA / "csv" / "labels.csv"

# (demo_id, hand, seq_idx, verb, object, start_ns, end_ns, line) of labels.csv: seconds
# are read as decimals, so "0.1" is exactly 100,000,000 ns, "3.333333333" 3,333,333,333.
CSV_ROWS = [
    ("pour_01", "left", 0, "approach", "cup", 0, 1_200_000_000, 2),
    ("pour_01", "left", 1, "lift", "cup", 1_200_000_000, 1_900_000_000, 3),
    ("pour_01", "left", 2, "hold", "cup", 1_900_000_000, 6_400_000_000, 4),
    ("pour_01", "left", 3, "place", "cup", 6_400_000_000, 7_100_000_000, 5),
    ("pour_01", "left", 4, "retreat", "", 7_100_000_000, 8_000_000_000, 6),
    ("pour_01", "right", 0, "approach", "milk", 300_000_000, 1_600_000_000, 7),
    ("pour_01", "right", 1, "pour", "milk", 2_400_000_000, 5_900_000_000, 8),  # lines 8-9
    ("pour_01", "right", 2, "retreat", "", 6_800_000_000, 7_750_000_000, 10),
    ("pour_02", "left", 0, "hold", "cup", 100_000_000, 3_333_333_333, 11),
    ("pour_02", "right", 0, "pour", "milk", 1_125_000_000, 3_250_000_000, 12),
]


def table_rows(path: Path) -> list[dict[str, Any]]:
    return [{str(k): v for k, v in row.items()} for row in read_keypoints(path).to_dict("records")]


def kit_rows(expected: list[tuple[str, int, str, int, int, str]]) -> list[dict[str, Any]]:
    """The keypoint table's rows for ``expected``: KIT labels carry no objects."""
    return [
        {
            "demo_id": KIT_DEMO,
            "hand": hand,
            "seq_idx": seq_idx,
            "verb": verb,
            "object": "",
            "action": verb,
            "start_ns": start,
            "end_ns": end,
            "source": f"{KIT_TAKE}:{record}",
        }
        for hand, seq_idx, verb, start, end, record in expected
    ]


def test_the_kit_take_is_read_frame_by_frame_at_30_fps(tmp_path: Path) -> None:
    extract([KIT_ROOT], tmp_path / "k.parquet", show_progress=False)

    assert table_rows(tmp_path / "k.parquet") == kit_rows(KIT_AT_30_FPS)


def test_the_kit_take_of_a_15_fps_recording_takes_twice_as_long(tmp_path: Path) -> None:
    extract([KIT_TAKE], tmp_path / "k.parquet", ExtractOptions(fps=15), show_progress=False)

    right = [r for r in table_rows(tmp_path / "k.parquet") if r["hand"] == "right"]
    assert [(r["verb"], r["start_ns"], r["end_ns"]) for r in right] == [
        ("idle", 0, 1_666_666_667),  # 25 / 15 s = 1,666,666,666.7 ns, rounded up
        ("approach", 1_666_666_667, 3_133_333_333),  # 47 / 15 s = 3,133,333,333.3 ns
        ("lift", 3_133_333_333, 4_400_000_000),  # 66 / 15 = 4.4 s
        ("pour", 4_400_000_000, 10_000_000_000),  # 150 / 15 = 10 s
        ("place", 10_000_000_000, 11_400_000_000),  # 171 / 15 = 11.4 s
        ("retreat", 11_400_000_000, 13_000_000_000),  # 195 / 15 = 13 s
        ("idle", 13_000_000_000, 14_200_000_000),  # 213 / 15 = 14.2 s
    ]
    # A file given by itself is its own root: the demo id is the file's stem.
    assert {r["demo_id"] for r in right} == {"take_0"}


def test_ttm_pipe_extract_reads_a_folder_of_kit_takes(
    cli: Callable[..., Result], tmp_path: Path
) -> None:
    out = tmp_path / "keypoints.parquet"

    result = cli("extract", KIT_ROOT, "-o", out)

    assert result.exit_code == 0, result.output
    assert result.stdout == ""
    assert result.stderr.splitlines() == [
        f"extract: 13 observations of 1 demonstration from 1 recording -> {out}"
    ]
    assert table_rows(out) == kit_rows(KIT_AT_30_FPS)


def test_a_spreadsheets_csv_labels_are_read_as_typed(tmp_path: Path) -> None:
    raw = CSV_FILE.read_bytes()
    # What the file is meant to hold, lest an editor or git "fix" it.
    assert raw.startswith(b"\xef\xbb\xbfdemo_id,hand,verb,object,start,end,notes\r\n")
    # 12 lines, 11 line ends: CRLF, but the break within a cell is a bare LF (as Excel has it).
    assert raw.count(b"\r\n") == 10
    assert raw.count(b"\n") == 11
    assert b'twice:\n""pour""' in raw
    assert not raw.endswith(b"\n")

    extract([CSV_FILE], tmp_path / "k.parquet", show_progress=False)

    expected = [
        {
            "demo_id": demo,
            "hand": hand,
            "seq_idx": seq_idx,
            "verb": verb,
            "object": obj,
            "action": f"{verb} {obj}" if obj else verb,
            "start_ns": start,
            "end_ns": end,
            "source": f"{CSV_FILE}:line {line}",
        }
        for demo, hand, seq_idx, verb, obj, start, end, line in CSV_ROWS
    ]
    assert table_rows(tmp_path / "k.parquet") == expected
