"""``ttm-pipe evaluate``: learning scenarios, their table, resuming, and errors.

The dataset: ten pouring demonstrations sampled by the planner from
``sample_logs/specs/pouring.toml``, written as CSV labels by the real writer and read by
the extract stage; the truth is the bundled ``sample_logs/pouring/truth.json``. A
scenario of eight of them takes a fraction of a second.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from conftest import error_line
from typer.testing import Result

from pipeline.errors import InputError, UsageError
from pipeline.io.digest import sources_digest
from pipeline.io.evaluation import read_evaluation_table, write_evaluation_table
from pipeline.io.taskspec import read_task_spec
from pipeline.io.truth import read_truth, write_truth
from pipeline.io.writers import write_csv
from pipeline.model.evaluation.truth import TruthConstraint
from pipeline.model.synthesis.executions import sample_demonstrations
from pipeline.stages import evaluate as evaluate_module
from pipeline.stages.evaluate import EvaluateOptions, EvaluateResult, evaluate, part_path
from pipeline.stages.extract import extract

Cli = Callable[..., Result]

ROOT = Path(__file__).resolve().parents[2]
TRUTH = ROOT / "sample_logs" / "pouring" / "truth.json"
SMALL = EvaluateOptions(scenarios=3, demos=8)
COLUMNS = {
    "scenario": pa.int32(),
    "step": pa.int32(),
    "demo": pa.string(),
    "method": pa.string(),
    "precision": pa.float64(),
    "recall": pa.float64(),
    "tp": pa.int32(),
    "fp": pa.int32(),
    "fn": pa.int32(),
    "entailed_fp": pa.int32(),
    "ambiguous_hits": pa.int32(),
    "sttcs": pa.int32(),
    "subtasks_correct": pa.bool_(),
    "precedences_correct": pa.bool_(),
    "correct_scenario": pa.bool_(),
}


def write_labels(folder: Path, demos: int = 10) -> Path:
    """Write ``folder``: one CSV label file of planner demonstrations of pouring."""
    folder.mkdir()
    spec = read_task_spec(ROOT / "sample_logs" / "specs" / "pouring.toml")
    sampled = sample_demonstrations(spec, demos, seed=3)
    write_csv(folder / "labels.csv", [o for d in sampled for o in d.observations])
    return folder


def write_keypoints(labels: Path) -> Path:
    """Extract the keypoint table of ``labels`` beside it."""
    out = labels.parent / "keypoints.parquet"
    extract([labels], out, show_progress=False)
    return out


@pytest.fixture(scope="module")
def labels(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with one CSV label file of ten planner demonstrations."""
    return write_labels(tmp_path_factory.mktemp("pouring") / "labels")


@pytest.fixture(scope="module")
def keypoints(labels: Path) -> Path:
    return write_keypoints(labels)


@pytest.fixture(scope="module")
def reference_run(keypoints: Path, tmp_path_factory: pytest.TempPathFactory) -> EvaluateResult:
    """Three scenarios of eight demonstrations, run in this process."""
    out = tmp_path_factory.mktemp("reference")
    result = evaluate(keypoints, TRUTH, out, SMALL, jobs=1, show_progress=False)
    assert (result.scenarios_run, result.scenarios_reused) == (3, 0)
    return result


@pytest.fixture(scope="module")
def reference(reference_run: EvaluateResult) -> pa.Table:
    """The table of :func:`reference_run`."""
    return pq.read_table(reference_run.output)


def rows_of(path: Path) -> list[dict[str, Any]]:
    """The rows of a score table, without its metadata."""
    rows: list[dict[str, Any]] = pq.read_table(path).to_pylist()
    return rows


def run(keypoints: Path, out: Path, **kwargs: Any) -> EvaluateResult:
    return evaluate(keypoints, TRUTH, out, SMALL, show_progress=False, **kwargs)


def leftovers(out: Path) -> list[Path]:
    """Temporary files of interrupted writes (atomic_output's hidden names)."""
    return sorted(p for p in out.rglob(".*") if p.is_file())


def test_a_small_evaluation_scores_every_step_of_every_scenario(
    reference: pa.Table, reference_run: EvaluateResult
) -> None:
    assert reference.num_rows == 3 * 8 * 2
    assert {f.name: f.type for f in reference.schema} == COLUMNS
    assert not any(f.nullable for f in reference.schema)
    rows = reference.to_pylist()
    keys = [(r["scenario"], r["step"], r["method"]) for r in rows]
    assert keys == [(s, t, m) for s in range(3) for t in range(1, 9) for m in ("apkm", "symbolic")]
    assert all(0.0 <= r["precision"] <= 1.0 and 0.0 <= r["recall"] <= 1.0 for r in rows)
    truth = read_truth(TRUTH)
    assert all(r["tp"] + r["fn"] == len(truth.sttcs) for r in rows)
    assert all(
        r["correct_scenario"] == (r["subtasks_correct"] and r["precedences_correct"]) for r in rows
    )
    # Each scenario adds eight different demonstrations; the scenarios draw apart.
    orders = [[r["demo"] for r in rows if r["scenario"] == s][::2] for s in range(3)]
    assert all(len(set(order)) == 8 for order in orders)
    assert len({tuple(order) for order in orders}) == 3
    metadata = reference.schema.metadata
    assert json.loads(metadata[b"ttm.parameters"])["seed"] == 0
    recorded = json.loads(metadata[b"ttm.inputs"])["truth"]["path"]
    # relative to the evaluation's folder
    assert (reference_run.output.parent / recorded).resolve() == TRUTH


def test_the_same_seed_gives_the_same_table(
    keypoints: Path, reference: pa.Table, tmp_path_factory: pytest.TempPathFactory
) -> None:
    # A folder beside the reference's: the inputs' paths, relative to it, are the same.
    result = run(keypoints, tmp_path_factory.mktemp("again"), jobs=1)
    assert pq.read_table(result.output).equals(reference, check_metadata=True)


@pytest.mark.slow
def test_two_jobs_give_the_table_of_one(
    cli: Cli, keypoints: Path, reference: pa.Table, tmp_path: Path
) -> None:
    out = tmp_path / "ev"
    result = cli(
        "evaluate", keypoints, "--truth", TRUTH, "-o", out, "--scenarios", "3", "--demos", "8",
        "--jobs", "2",
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert result.stdout == ""
    lines = result.stderr.splitlines()
    assert re.fullmatch(
        re.escape(
            f"evaluate: 3 scenarios x 8 demonstrations (2 methods) -> "
            f"{out / 'evaluation.parquet'} (3 computed, 0 reused, "
        )
        + r"\d+\.\d s\)",
        lines[0],
    )
    assert re.fullmatch(
        r"evaluate: apkm after 8 demonstrations: precision [01]\.\d{3} \+- 0\.\d{3}, "
        r"recall [01]\.\d{3} \+- 0\.\d{3}, [0-3] of 3 scenarios correct",
        lines[1],
    )
    assert lines[2].startswith("evaluate: symbolic after 8 demonstrations: precision ")
    assert lines[3] == f"evaluate: report -> {out / 'report.html'}"
    assert len(lines) == 4
    assert pq.read_table(out / "evaluation.parquet").equals(reference)


def test_on_a_dask_cluster_the_table_is_the_same(
    keypoints: Path, reference: pa.Table, dask_scheduler: str, tmp_path: Path
) -> None:
    result = run(keypoints, tmp_path / "ev", scheduler=dask_scheduler)
    assert pq.read_table(result.output).equals(reference)


def test_recordings_are_read_as_extract_reads_them(
    labels: Path, reference: pa.Table, tmp_path: Path
) -> None:
    result = evaluate(labels, TRUTH, tmp_path / "ev", SMALL, jobs=1, show_progress=False)
    assert rows_of(result.output) == reference.to_pylist()


def test_a_second_run_recomputes_only_the_missing_scenarios(
    keypoints: Path, reference: pa.Table, tmp_path: Path
) -> None:
    out = tmp_path / "ev"
    run(keypoints, out, jobs=1)
    part_path(out, 1).unlink()
    (out / "evaluation.parquet").unlink()
    part_path(out, 2).write_bytes(b"PAR1 half a file")  # a foreign half-written part
    again = run(keypoints, out, jobs=1)
    assert (again.scenarios_run, again.scenarios_reused, again.rows) == (2, 1, 48)
    assert pq.read_table(again.output).equals(reference)
    finished = run(keypoints, out, jobs=1)
    assert (finished.scenarios_run, finished.scenarios_reused) == (0, 3)
    assert pq.read_table(finished.output).equals(reference)


def test_other_parameters_into_the_same_folder_are_refused_until_restart(
    cli: Cli, keypoints: Path, reference: pa.Table, tmp_path: Path
) -> None:
    out = tmp_path / "ev"
    run(keypoints, out, jobs=1)
    args = ("evaluate", keypoints, "--truth", TRUTH, "-o", out, "--scenarios", "3", "--demos", "8")
    line = error_line(cli(*args, "-j", "1", "--seed", "1"))
    assert line == (
        f"error: {out} holds an evaluation of other inputs, parameters or code "
        "(seed: 0 there, 1 now): choose another output folder, or pass --restart to "
        "start this one over"
    )
    assert pq.read_table(out / "evaluation.parquet").equals(reference)  # untouched
    restarted = cli(*args, "-j", "1", "--seed", "1", "--restart")
    assert restarted.exit_code == 0, restarted.output
    assert "(3 computed, 0 reused, " in restarted.stderr
    assert json.loads((out / "evaluation.json").read_text())["parameters"]["seed"] == 1
    assert not pq.read_table(out / "evaluation.parquet").equals(reference)


def test_a_changed_truth_is_another_evaluation(keypoints: Path, tmp_path: Path) -> None:
    truth = tmp_path / "truth.json"
    shutil.copyfile(TRUTH, truth)
    out = tmp_path / "ev"
    evaluate(keypoints, truth, out, SMALL, jobs=1, show_progress=False)
    write_truth(replace(read_truth(truth), ambiguous=()), truth)
    with pytest.raises(UsageError, match=r"\(the truth has changed \(sha256\)\)"):
        evaluate(keypoints, truth, out, SMALL, jobs=1, show_progress=False)


@pytest.mark.parametrize(
    ("recorded", "said"),
    [
        ("0" * 64, "ttm-pipe's code has changed (sha256 of its sources)"),
        (None, "ttm-pipe's code is not recorded there (an older ttm-pipe)"),
    ],
)
def test_scenarios_of_other_code_are_not_resumed(
    keypoints: Path, tmp_path: Path, recorded: str | None, said: str
) -> None:
    # The version does not tell two commits apart; the sources' digest does.
    out = tmp_path / "ev"
    run(keypoints, out, jobs=1)
    run_file = out / "evaluation.json"
    doc = json.loads(run_file.read_text())
    assert doc["code"] == sources_digest(Path(evaluate_module.__file__).parents[2])
    if recorded is None:
        del doc["code"]
    else:
        doc["code"] = recorded
    run_file.write_text(json.dumps(doc))
    message = f"holds an evaluation of other inputs, parameters or code ({said}): "
    with pytest.raises(UsageError, match=re.escape(message)):
        run(keypoints, out, jobs=1)


def test_an_interrupted_run_keeps_whole_parts_and_resumes(
    keypoints: Path, reference: pa.Table, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "ev"
    calls: list[Path] = []

    def interrupted(table: pa.Table, path: Path) -> None:
        calls.append(path)
        if len(calls) == 2:  # Ctrl-C after the first scenario's part is written
            raise KeyboardInterrupt
        write_evaluation_table(table, path)

    monkeypatch.setattr(evaluate_module, "write_evaluation_table", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run(keypoints, out, jobs=1)
    monkeypatch.undo()
    assert sorted(p.name for p in (out / "scenarios").iterdir()) == ["scenario_00000.parquet"]
    assert not (out / "evaluation.parquet").exists()
    assert leftovers(out) == []
    resumed = run(keypoints, out, jobs=1)
    assert (resumed.scenarios_run, resumed.scenarios_reused) == (2, 1)
    assert pq.read_table(resumed.output).equals(reference)


@pytest.mark.faults
def test_ctrl_c_stops_the_command_with_whole_parts_and_a_hint(
    keypoints: Path, tmp_path: Path
) -> None:
    # The console script in its own process group, as a terminal's Ctrl-C reaches it.
    out = tmp_path / "ev"
    script = Path(sys.executable).with_name("ttm-pipe")
    env = {k: v for k, v in os.environ.items() if k not in {"FORCE_COLOR", "TTY_COMPATIBLE"}}
    args: list[str | Path] = [
        script,
        "evaluate",
        keypoints,
        "--truth",
        TRUTH,
        "-o",
        out,
        "--demos",
        "8",
        "-j",
        "1",
    ]
    # As a terminal starts it: a shell's background job (CI under `nohup ... &`) passes
    # SIGINT on ignored, and Python then never raises KeyboardInterrupt. A handled
    # signal is reset to its default in the child at exec, an ignored one is not.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        process = subprocess.Popen(
            [*args, "--scenarios", "500"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            start_new_session=True,
        )
    finally:
        signal.signal(signal.SIGINT, previous)
    # Generous waits: on a shared machine under load the start and the first scenario
    # have taken over a minute; the test is about what Ctrl-C leaves, not how fast.
    try:
        deadline = time.monotonic() + 120
        while not part_path(out, 0).exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        os.killpg(process.pid, signal.SIGINT)
        stdout, stderr = process.communicate(timeout=120)
    finally:
        process.kill()
    assert (process.returncode, stdout) == (130, ""), stderr[-4000:]
    assert stderr == (
        f"evaluate: interrupted; the finished scenarios are kept in {out}: "
        "run the same command again to go on\n"
    )
    parts = sorted((out / "scenarios").iterdir())
    assert 1 <= len(parts) < 500
    for scenario, part in enumerate(parts):
        assert part == part_path(out, scenario)
        assert read_evaluation_table(part).num_rows == 16
    assert not (out / "evaluation.parquet").exists()
    assert leftovers(out) == []


def test_cold_starts_are_recorded_and_score_every_step(
    keypoints: Path, reference: pa.Table, tmp_path: Path
) -> None:
    options = EvaluateOptions(scenarios=1, demos=8, methods=("apkm",), cold=True)
    result = evaluate(keypoints, TRUTH, tmp_path / "ev", options, jobs=1, show_progress=False)
    assert result.rows == 8
    assert json.loads((tmp_path / "ev" / "evaluation.json").read_text())["parameters"]["cold"]
    warm = [r for r in reference.to_pylist() if r["scenario"] == 0 and r["method"] == "apkm"]
    cold = rows_of(result.output)
    assert [r["demo"] for r in cold] == [r["demo"] for r in warm]
    # On eight demonstrations of pouring both find the same final model.
    assert (cold[-1]["tp"], cold[-1]["fp"]) == (warm[-1]["tp"], warm[-1]["fp"])


def test_without_demos_a_scenario_takes_every_demonstration(
    cli: Cli, keypoints: Path, tmp_path: Path
) -> None:
    out = tmp_path / "ev"
    result = cli("evaluate", keypoints, "--truth", TRUTH, "-o", out, "--scenarios", "1", "-j", "1")
    assert result.exit_code == 0, result.output
    lines = result.stderr.splitlines()
    assert (
        lines[0] == "evaluate: the dataset has 10 demonstrations, each scenario adds all of them"
    )
    assert lines[1].startswith("evaluate: 1 scenario x 10 demonstrations (2 methods)")
    assert pq.read_table(out / "evaluation.parquet").num_rows == 20


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (("--demos", "11"), "error: --demos 11 is more than the 10 demonstrations of the dataset"),
        (
            ("--methods", "apkm,bayes"),
            "error: --methods names an unknown one, 'bayes'; choose from apkm, symbolic",
        ),
        (("--scenarios", "0"), "error: --scenarios must be at least 1, got 0"),
        (("--jobs", "0"), "error: --jobs must be at least 1, got 0"),
        (("--tau", "1.5"), "error: --tau must lie in [0, 1], got 1.5"),
    ],
)
def test_bad_options_are_one_error_line(
    cli: Cli, keypoints: Path, tmp_path: Path, args: tuple[str, ...], expected: str
) -> None:
    out = tmp_path / "ev"
    assert error_line(cli("evaluate", keypoints, "--truth", TRUTH, "-o", out, *args)) == expected
    assert not (out / "evaluation.parquet").exists()


def test_a_missing_truth_file_is_named(cli: Cli, keypoints: Path, tmp_path: Path) -> None:
    missing = tmp_path / "truth.json"
    line = error_line(cli("evaluate", keypoints, "--truth", missing, "-o", tmp_path / "ev"))
    assert line == f"error: {missing}: no such file"
    assert not (tmp_path / "ev").exists()


def test_a_truth_of_another_task_names_both_files(keypoints: Path, tmp_path: Path) -> None:
    other = ROOT / "sample_logs" / "motor_disassembly" / "truth.json"
    with pytest.raises(InputError, match="none of its 20 actions occurs in") as caught:
        evaluate(keypoints, other, tmp_path / "ev", SMALL, jobs=1, show_progress=False)
    assert caught.value.path == other
    assert str(keypoints) in str(caught.value)


def test_a_truth_with_actions_the_dataset_lacks_is_scored(keypoints: Path, tmp_path: Path) -> None:
    # The truth knows one more action, after all others: an STTC never learned.
    model = read_truth(TRUTH)
    wave = TruthConstraint("retreat", "before", "wave", "specified")
    truth = tmp_path / "truth.json"
    write_truth(
        replace(model, actions=(*model.actions, "wave"), sttcs=(*model.sttcs, wave)), truth
    )
    options = EvaluateOptions(scenarios=1, demos=8)
    result = evaluate(keypoints, truth, tmp_path / "ev", options, jobs=1, show_progress=False)
    rows = rows_of(result.output)
    assert len(rows) == 16
    assert all(r["fn"] >= 1 and r["recall"] < 1.0 for r in rows)
    assert all(r["tp"] + r["fn"] == len(model.sttcs) + 1 for r in rows)
