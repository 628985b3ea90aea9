"""Every stage refuses an input beyond :mod:`pipeline.limits` up front, with a clear error.

The inputs here reach the real limits while staying cheap: a table whose two actions
are labelled thousands of times in one demonstration has millions of observation
pairs in a few thousand rows, and a sparse file is large without taking disk space.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import pytest
from conftest import S, error_line
from typer.testing import Result

from pipeline.errors import UsageError
from pipeline.io import writers
from pipeline.io.messages import DEFAULT_TOPIC
from pipeline.io.writers import write_csv
from pipeline.limits import (
    MAX_ACTIONS,
    MAX_EVALUATE_SCENARIOS,
    MAX_FILE_BYTES,
    MAX_MESSAGE_BYTES,
    MAX_PLAN_ACTIONS,
    MAX_SAMPLES_PER_PAIR,
    MAX_SYNTH_DEMOS,
)
from pipeline.model.actions import Observation
from pipeline.model.apkm import DurationStats
from pipeline.model.constraints.task import TaskConstraints
from pipeline.stages import recordings as recordings_support
from pipeline.stages.plan import PlanOptions, plan_model

Cli = Callable[..., Result]
SPECS = Path(__file__).resolve().parent.parent / "sample_logs" / "specs"


def keypoints_of(cli: Cli, folder: Path, rows: list[tuple[str, str, str, int, int]]) -> Path:
    """The keypoint table of (demo, hand, verb, start s, end s) rows, by CSV and extract."""
    labels = folder / "labels.csv"
    write_csv(labels, [Observation(d, h, v, "", a * S, b * S) for d, h, v, a, b in rows])
    keypoints = folder / "k.parquet"
    assert cli("extract", labels, "-o", keypoints).exit_code == 0
    return keypoints


def test_fit_refuses_an_action_pair_with_too_many_observation_pairs(
    cli: Cli, tmp_path: Path
) -> None:
    # a and b alternate on two hands: n * n observation pairs in one demonstration.
    n = int(MAX_SAMPLES_PER_PAIR**0.5) + 1
    rows = [("d", "left", "a", 2 * i, 2 * i + 1) for i in range(n)]
    rows += [("d", "right", "b", 2 * i, 2 * i + 1) for i in range(n)]
    keypoints = keypoints_of(cli, tmp_path, rows)
    out = tmp_path / "apkm.json"
    line = error_line(cli("fit", keypoints, "-o", out))
    assert f"('a', 'b') have {n * n} observation pairs" in line
    assert f"at most {MAX_SAMPLES_PER_PAIR} per action pair" in line
    assert str(keypoints) in line
    assert not out.exists()


def test_fit_refuses_more_actions_than_it_pairs(cli: Cli, tmp_path: Path) -> None:
    rows = [("d", "left", f"a{i:04d}", i, i + 1) for i in range(MAX_ACTIONS + 1)]
    keypoints = keypoints_of(cli, tmp_path, rows)
    line = error_line(cli("fit", keypoints, "-o", tmp_path / "apkm.json"))
    assert f"{MAX_ACTIONS + 1} actions to pair; the fit takes at most {MAX_ACTIONS}" in line


@pytest.mark.parametrize("command", ["infer", "plan", "report"])
def test_a_json_artefact_larger_than_the_limit_is_refused_unread(
    cli: Cli, tmp_path: Path, command: str
) -> None:
    huge = tmp_path / "huge.json"
    with huge.open("wb") as stream:  # sparse: no disk space taken
        stream.truncate(MAX_FILE_BYTES + 1)
    line = error_line(cli(command, huge, "-o", tmp_path / "out"))
    assert f"{huge}: {MAX_FILE_BYTES + 1} bytes; files read whole may have at most" in line


def test_a_task_spec_larger_than_the_limit_is_refused_unread(cli: Cli, tmp_path: Path) -> None:
    huge = tmp_path / "spec.toml"
    with huge.open("wb") as stream:
        stream.truncate(MAX_FILE_BYTES + 1)
    line = error_line(cli("synth", huge, "-o", tmp_path / "out"))
    assert "files read whole may have at most" in line


def test_synth_refuses_more_demonstrations_than_its_limit(cli: Cli, tmp_path: Path) -> None:
    spec = SPECS / "pouring.toml"
    line = error_line(cli("synth", spec, "-o", tmp_path / "out", "--demos", MAX_SYNTH_DEMOS + 1))
    assert f"synth writes at most {MAX_SYNTH_DEMOS} demonstrations" in line
    assert not (tmp_path / "out").exists()


def test_evaluate_refuses_more_scenarios_than_its_limit(cli: Cli, tmp_path: Path) -> None:
    table, truth = tmp_path / "k.parquet", tmp_path / "t.json"
    for unread in (table, truth):  # refused before either is read
        unread.write_text("unread")
    args = ("--truth", truth, "-o", tmp_path / "ev")
    too_many = str(MAX_EVALUATE_SCENARIOS + 1)
    line = error_line(cli("evaluate", table, *args, "--scenarios", too_many))
    assert f"--scenarios may be at most {MAX_EVALUATE_SCENARIOS}" in line


def test_a_plan_refuses_more_actions_than_its_limit() -> None:
    actions = tuple(f"a{i:04d}" for i in range(MAX_PLAN_ACTIONS + 1))
    stats = DurationStats(1, 1.0, 0.0, 1.0, 1.0, start=0.0, hands={"left": 1})
    model = TaskConstraints(actions, (), (), (), (actions,), (), (), dict.fromkeys(actions, stats))
    with pytest.raises(UsageError, match=f"a plan takes at most {MAX_PLAN_ACTIONS} actions"):
        plan_model(model)
    assert len(plan_model(model, PlanOptions(actions=actions[:3])).actions) == 3


@pytest.mark.parametrize(
    "write",
    [writers.write_mcap_ros2, writers.write_mcap_json, writers.write_ros1_bag],
    ids=["mcap-ros2", "mcap-json", "ros1"],
)
def test_an_oversized_annotation_message_is_a_bad_record_rejected_before_decoding(
    cli: Cli, tmp_path: Path, demos: list[Observation], write: Callable[..., None]
) -> None:
    huge = replace(demos[0], object="x" * MAX_MESSAGE_BYTES)
    suffix = ".bag" if write is writers.write_ros1_bag else ".mcap"
    recording = tmp_path / f"rec{suffix}"
    write(recording, [huge, *demos[1:]])
    line = error_line(cli("extract", recording, "-o", tmp_path / "k.parquet"))
    assert f"{recording}: {DEFAULT_TOPIC}@{huge.end_ns}: message of " in line
    assert f"an annotation message may have at most {MAX_MESSAGE_BYTES}" in line
    result = cli("extract", recording, "-o", tmp_path / "k.parquet", "--skip-invalid")
    assert result.exit_code == 0, result.output
    assert "skipped 1 invalid record" in result.stderr


def test_extract_refuses_more_records_than_one_table_takes(
    cli: Cli, tmp_path: Path, demos: list[Observation], monkeypatch: pytest.MonkeyPatch
) -> None:
    # 10 million records cost a test too much: the same check, with a limit of 5.
    monkeypatch.setattr(recordings_support, "MAX_OBSERVATIONS", 5)
    labels = tmp_path / "labels.csv"
    write_csv(labels, demos)
    for flags in ((), ("--skip-invalid",)):
        line = error_line(cli("extract", labels, "-o", tmp_path / "k.parquet", *flags))
        assert f"more than 5 records by {labels}" in line
