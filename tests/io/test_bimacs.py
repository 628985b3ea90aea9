"""KIT Bimanual Actions ground-truth label files."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from pipeline.errors import InputError, UsageError
from pipeline.io import writers
from pipeline.io.keypoints import read_keypoints
from pipeline.io.readers.bimacs import frame_to_ns
from pipeline.io.rejected import read_rejected
from pipeline.model.actions import Observation
from pipeline.stages.extract import ExtractOptions, extract

S = 1_000_000_000

# The kit_demo fixture as the dataset writes it: ids 0 idle, 1 approach, 2 retreat,
# 5 hold, 6 pour; null is unknown.
KIT_DEMO_LABELS: dict[str, list[int | None]] = {
    "right_hand": [0, 0, 12, 1, 45, 6, 90, None, 93, 2, 120],
    "left_hand": [0, 1, 30, 5, 99, 0, 120],
}


def write_labels(path: Path, doc: object) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


def extract_rows(
    sources: list[Path], out: Path, options: ExtractOptions | None = None
) -> list[dict[str, Any]]:
    extract(sources, out, options, show_progress=False)
    return [{str(k): v for k, v in row.items()} for row in read_keypoints(out).to_dict("records")]


def segments(rows: list[dict[str, Any]]) -> list[tuple[str, str, int, int]]:
    return [(r["hand"], r["verb"], r["start_ns"], r["end_ns"]) for r in rows]


@pytest.mark.parametrize(
    ("frame", "fps", "ns"),
    [
        (0, 30, 0),
        (45, 30, 1_500_000_000),
        (1, 30, 33_333_333),  # 33333333.3 rounds down
        (2, 30, 66_666_667),  # 66666666.7 rounds up
        (30, 30, S),
        (1, 29.97, 33_366_700),  # 1e11 / 2997 = 33366700.03
        (30, 29.97, 1_001_001_001),  # 3e12 / 2997 = 1001001001.001
        (2997, 29.97, 100 * S),  # 29.97 is taken as 2997/100 exactly
        (1, 2e9, 0),  # 0.5 ns: half to even
        (3, 2e9, 2),  # 1.5 ns
        (5, 2e9, 2),  # 2.5 ns
    ],
)
def test_frame_to_ns_rounds_the_exact_frame_time_half_to_even(
    frame: int, fps: float, ns: int
) -> None:
    assert frame_to_ns(frame, fps) == ns


def test_writer_gives_the_dataset_label_lists(kit_demo: list[Observation], tmp_path: Path) -> None:
    writers.write_bimacs(tmp_path / "take_0.json", kit_demo)

    assert json.loads((tmp_path / "take_0.json").read_text()) == KIT_DEMO_LABELS


def test_extract_reads_kit_labels_at_30_fps_by_default(tmp_path: Path) -> None:
    path = write_labels(tmp_path / "take_0.json", KIT_DEMO_LABELS)

    rows = extract_rows([path], tmp_path / "k.parquet")

    def at(frame: int) -> int:
        return frame * S // 30  # every frame here is a multiple of 3: exact

    assert segments(rows) == [
        ("left", "approach", at(0), at(30)),
        ("left", "hold", at(30), at(99)),
        ("left", "idle", at(99), at(120)),
        ("right", "idle", at(0), at(12)),
        ("right", "approach", at(12), at(45)),
        ("right", "pour", at(45), at(90)),
        ("right", "unknown", at(90), at(93)),
        ("right", "retreat", at(93), at(120)),
    ]
    assert {r["object"] for r in rows} == {""}
    assert {r["demo_id"] for r in rows} == {"take_0"}


@pytest.mark.parametrize(("fps", "ns_per_frame"), [(10, 100_000_000), (25.0, 40_000_000)])
def test_fps_option_changes_the_times(fps: float, ns_per_frame: int, tmp_path: Path) -> None:
    path = write_labels(
        tmp_path / "take_0.json", {"right_hand": [3, 6, 50, 2, 51], "left_hand": [0]}
    )

    rows = extract_rows([path], tmp_path / "k.parquet", ExtractOptions(fps=fps))

    assert segments(rows) == [
        ("right", "pour", 3 * ns_per_frame, 50 * ns_per_frame),
        ("right", "retreat", 50 * ns_per_frame, 51 * ns_per_frame),
    ]


def test_fps_29_97_gives_times_of_the_exact_frame_rate(tmp_path: Path) -> None:
    path = write_labels(tmp_path / "take_0.json", {"right_hand": [0, 5, 2997], "left_hand": [0]})

    rows = extract_rows([path], tmp_path / "k.parquet", ExtractOptions(fps=29.97))

    assert segments(rows) == [("right", "hold", 0, 100 * S)]


@pytest.mark.parametrize("fps", [0, -30, math.nan, math.inf])
def test_fps_that_is_not_positive_and_finite_is_a_usage_error(fps: float, tmp_path: Path) -> None:
    path = write_labels(tmp_path / "take_0.json", KIT_DEMO_LABELS)

    with pytest.raises(UsageError, match=r"^fps must be positive") as err:
        extract([path], tmp_path / "k.parquet", ExtractOptions(fps=fps), show_progress=False)
    assert err.value.flagged().startswith("--fps must be positive")  # as the CLI says it


def test_null_action_is_read_as_unknown(tmp_path: Path) -> None:
    path = write_labels(
        tmp_path / "t.json", {"right_hand": [0, None, 9], "left_hand": [4, None, 5]}
    )

    rows = extract_rows([path], tmp_path / "k.parquet")

    assert [(r["hand"], r["verb"], r["action"]) for r in rows] == [
        ("left", "unknown", "unknown"),
        ("right", "unknown", "unknown"),
    ]


# case -> (right_hand labels, the rejected records, text of the first reason)
BAD_RECORDS: dict[str, tuple[list[Any], list[str], str]] = {
    "action-id-too-large": ([0, 1, 10, 14, 20, 2, 30], ["right_hand[3]"], "action id 14"),
    "action-id-negative": ([0, 1, 10, -1, 20], ["right_hand[3]"], "action id -1"),
    "action-id-name": ([0, 1, 10, "pour", 20], ["right_hand[3]"], "action id 'pour'"),
    "action-id-boolean": ([0, 1, 10, True, 20], ["right_hand[3]"], "action id True"),
    "action-id-float": ([0, 1, 10, 6.0, 20], ["right_hand[3]"], "action id 6.0"),
    # A frame boundary ends one segment and starts the next: both are rejected.
    "frame-not-integer": ([0, 1, 10, 6, 20.5, 2, 30], ["right_hand[3]", "right_hand[5]"], "20.5"),
    "frame-string": ([0, 1, "10", 6, 20], ["right_hand[1]", "right_hand[3]"], "'10'"),
    "frame-negative": ([-3, 1, 10, 6, 20], ["right_hand[1]"], "-3"),
}


@pytest.mark.parametrize("case", sorted(BAD_RECORDS))
def test_invalid_record_is_an_error_naming_the_hand_and_position(
    case: str, tmp_path: Path
) -> None:
    labels, records, reason = BAD_RECORDS[case]
    path = write_labels(tmp_path / "t.json", {"right_hand": labels, "left_hand": [0, 3, 9]})

    with pytest.raises(InputError) as info:
        extract([path], tmp_path / "k.parquet", show_progress=False)

    assert (info.value.path, info.value.record) == (path, records[0])
    assert reason in info.value.reason
    assert not (tmp_path / "k.parquet").exists()


@pytest.mark.parametrize("case", sorted(BAD_RECORDS))
def test_skip_invalid_lists_every_bad_record_and_keeps_the_others(
    case: str, tmp_path: Path
) -> None:
    labels, records, _ = BAD_RECORDS[case]
    path = write_labels(tmp_path / "t.json", {"right_hand": labels, "left_hand": [0, 3, 9]})
    out = tmp_path / "k.parquet"

    result = extract([path], out, ExtractOptions(skip_invalid=True), show_progress=False)

    assert [(r.path, r.record) for r in read_rejected(out.with_name("k.rejected.parquet"))] == [
        (path, record) for record in records
    ]
    kept = {r.split(":")[-1] for r in read_keypoints(out)["source"]}
    good = {f"right_hand[{pos}]" for pos in range(1, len(labels), 2)} - set(records)
    assert kept == good | {"left_hand[1]"}
    assert result.rows == len(kept)


@pytest.mark.parametrize(
    ("doc", "reason"),
    [
        ({"right_hand": [0, 1, 9]}, "left_hand, right_hand"),
        ({"left_hand": [0, 1, 9]}, "left_hand, right_hand"),
        ({"segments": []}, "left_hand, right_hand"),
        ([[0, 1, 9], [0, 1, 9]], "left_hand, right_hand"),
        ({"right_hand": [0, 1], "left_hand": [0]}, "odd length"),
        ({"right_hand": [], "left_hand": [0]}, "odd length"),
        ({"right_hand": {"0": 1}, "left_hand": [0]}, "odd length"),
    ],
    ids=repr,
)
def test_json_that_is_no_kit_label_file_is_an_input_error(
    doc: object, reason: str, tmp_path: Path
) -> None:
    path = write_labels(tmp_path / "t.json", doc)

    with pytest.raises(InputError, match=reason) as info:
        extract([path], tmp_path / "k.parquet", show_progress=False)

    assert info.value.path == path


def test_json_file_that_is_not_json_is_an_input_error(tmp_path: Path) -> None:
    path = tmp_path / "t.json"
    path.write_text('{"right_hand": [0, 1, 9], ')

    with pytest.raises(InputError, match="not JSON") as info:
        extract([path], tmp_path / "k.parquet", show_progress=False)

    assert info.value.path == path


# --- demo ids -----------------------------------------------------------------------


def test_demo_id_is_the_path_below_the_directory_given_without_json(tmp_path: Path) -> None:
    data = tmp_path / "bimacs"
    write_labels(
        data / "subject_1" / "task_2" / "take_0.json", {"right_hand": [0, 3, 9], "left_hand": [0]}
    )
    write_labels(
        data / "subject_2" / "task.v2" / "take_1.json", {"right_hand": [0, 3, 9], "left_hand": [0]}
    )

    rows = extract_rows([data], tmp_path / "k.parquet")

    assert [r["demo_id"] for r in rows] == ["subject_1/task_2/take_0", "subject_2/task.v2/take_1"]


def test_demo_id_is_relative_to_the_directory_named_not_the_dataset_root(
    tmp_path: Path,
) -> None:
    data = tmp_path / "bimacs"
    write_labels(
        data / "subject_1" / "task_2" / "take_0.json", {"right_hand": [0, 3, 9], "left_hand": [0]}
    )

    rows = extract_rows([data / "subject_1"], tmp_path / "k.parquet")

    assert [r["demo_id"] for r in rows] == ["task_2/take_0"]


def test_demo_id_is_the_stem_when_the_file_itself_is_given(tmp_path: Path) -> None:
    path = write_labels(
        tmp_path / "bimacs" / "subject_1" / "task_2" / "take_0.json",
        {"right_hand": [0, 3, 9], "left_hand": [0]},
    )

    rows = extract_rows([path], tmp_path / "k.parquet")

    assert [r["demo_id"] for r in rows] == ["take_0"]
