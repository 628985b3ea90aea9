"""``ttm-pipe batch``: one model per task of a dataset folder, on real recordings."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import pytest
from conftest import S, pouring_demo
from jsonschema import Draft202012Validator
from typer.testing import Result

from pipeline.errors import UsageError
from pipeline.io import writers
from pipeline.io.constraints import read_constraints
from pipeline.io.contracts import load_json_contract
from pipeline.model.actions import Observation
from pipeline.stages.batch import BatchOptions, batch, folder_names
from pipeline.stages.batch import job as batch_job
from pipeline.stages.extract import extract
from pipeline.stages.fit import fit
from pipeline.stages.infer import InferOptions, infer
from pipeline.stages.synth import SynthOptions, synth

POURING = Path(__file__).parents[2] / "sample_logs" / "pouring" / "spec.toml"


@pytest.fixture(scope="module")
def kit_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two tasks in the KIT layout, ``subject_k/task_.../take_n.json``, by the real writer."""
    root = tmp_path_factory.mktemp("kit")
    staging = tmp_path_factory.mktemp("staging")
    for seed, task in enumerate(("task_1_pouring", "task_2_pour_again")):
        out = staging / task
        synth(POURING, out, SynthOptions(demos=6, seed=seed, format="bimacs"), show_progress=False)
        for i, take in enumerate(sorted((out / "bimacs").glob("*.json"))):
            target = root / f"subject_{i % 2 + 1}" / task / f"take_{i}.json"
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(take, target)
    return root


# A batch run over three tasks (about 20 s on 2 cores): its users are marked slow.
@pytest.fixture(scope="module")
def learned(kit_dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("batch") / "out"
    result = batch([kit_dataset], out, jobs=1, show_progress=False)
    assert result.exit_code == 0, result.failed
    return out


@pytest.mark.slow
def test_each_task_gets_the_model_extract_fit_infer_give_it_alone(
    kit_dataset: Path, learned: Path, tmp_path: Path
) -> None:
    for task in ("task_1_pouring", "task_2_pour_again"):
        alone = tmp_path / task
        # The task's takes alone, as a user would run the stages on them (ids keep the
        # subject folders: extract the dataset root, keep only this task's files).
        for take in kit_dataset.glob(f"*/{task}/*.json"):
            target = alone / "data" / take.relative_to(kit_dataset)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(take, target)
        extract([alone / "data"], alone / "kp.parquet", show_progress=False)
        fit(alone / "kp.parquet", alone / "apkm.json", show_progress=False)
        infer(alone / "apkm.json", alone / "constraints.json")
        expected = read_constraints(alone / "constraints.json")
        got = read_constraints(learned / task / "constraints.json")
        assert got.sttcs == expected.sttcs
        assert got.subtasks == expected.subtasks
        assert got.ssttcs == expected.ssttcs
        assert (learned / task / "report" / "report.html").is_file()
        assert (learned / task / "plan.json").is_file()


@pytest.mark.slow
def test_the_index_and_batch_json_list_every_task(learned: Path) -> None:
    doc = json.loads((learned / "batch.json").read_text(encoding="utf-8"))
    Draft202012Validator(load_json_contract("batch.schema.json")).validate(doc)
    rows = {t["task"]: t for t in doc["tasks"]}
    assert sorted(rows) == ["task_1_pouring", "task_2_pour_again"]
    for row in rows.values():
        model = read_constraints(learned / row["folder"] / "constraints.json")
        assert (row["demos"], row["actions"], row["sttcs"]) == (6, 10, len(model.sttcs))
        assert row["subtasks"] == len(model.subtasks)
        assert row["error"] is None
        assert 0.0 <= row["violation_rate"] <= 1.0
        assert 0.0 <= row["within_1_std"] <= row["within_2_std"] <= 1.0
        validation = json.loads(
            (learned / row["folder"] / "validation" / "validation.json").read_text()
        )
        assert validation["parameters"]["folds"] == 5
    index = (learned / "index.html").read_text(encoding="utf-8")
    for task in rows:
        assert f'href="{task}/report/report.html"' in index


def _csv_dataset(directory: Path, demo_ids: list[str]) -> Path:
    observations: list[Observation] = []
    for i, demo in enumerate(demo_ids):
        observations += pouring_demo(demo, i * 20 * S)
    directory.mkdir(parents=True)
    writers.write_csv(directory / "labels.csv", observations)
    return directory


@pytest.mark.slow
def test_a_rerun_reuses_unchanged_tasks_and_redoes_a_changed_one(tmp_path: Path) -> None:
    ids = ["a/take_0", "a/take_1", "b/take_0", "b/take_1"]
    data = _csv_dataset(tmp_path / "data", ids)
    out = tmp_path / "out"
    options = BatchOptions(group_by=r"^(?P<task>[^/]+)/")
    first = batch([data], out, options, jobs=1, show_progress=False)
    assert [t.reused for t in first.tasks] == [False, False]
    # One take of task b loses its last segment: only that task is redone.
    observations = [o for i, d in enumerate(ids) for o in pouring_demo(d, i * 20 * S)]
    writers.write_csv(data / "labels.csv", observations[:-1])
    changed = batch([data], out, options, jobs=1, show_progress=False)
    assert [t.reused for t in changed.tasks] == [True, False]
    # Other parameters are another model: nothing is reused.
    retuned = replace(options, infer=InferOptions(tau=0.8))
    assert [t.reused for t in batch([data], out, retuned, jobs=1, show_progress=False).tasks] == [
        False,
        False,
    ]


def test_a_rerun_by_other_code_reuses_no_task(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Another installation of the same version (another commit) records another digest.
    data = _csv_dataset(tmp_path / "data", ["a/take_0", "a/take_1"])
    out, options = tmp_path / "out", BatchOptions(group_by=r"^(?P<task>[^/]+)/")
    assert [t.reused for t in batch([data], out, options, jobs=1, show_progress=False).tasks] == [
        False
    ]
    monkeypatch.setattr(batch_job, "code_digest", lambda: "0" * 64)
    assert [t.reused for t in batch([data], out, options, jobs=1, show_progress=False).tasks] == [
        False
    ]


@pytest.mark.slow
def test_a_failing_task_is_listed_and_does_not_stop_the_others(tmp_path: Path) -> None:
    ids = ["good/take_0", "good/take_1", "good/take_2", "lonely/take_0"]
    data = _csv_dataset(tmp_path / "data", ids)
    options = BatchOptions(group_by=r"^(?P<task>[^/]+)/")
    result = batch([data], tmp_path / "out", options, jobs=1, show_progress=False)
    by_task = {t.task: t for t in result.tasks}
    assert by_task["good"].error is None
    assert by_task["good"].sttcs > 0
    assert by_task["lonely"].error is not None
    assert "1 demonstration(s); a task needs at least 2" in by_task["lonely"].error
    assert result.exit_code == 2
    index = (tmp_path / "out" / "index.html").read_text(encoding="utf-8")
    assert "failed: " in index
    assert "1 learned, 1 failed" in index


@pytest.mark.slow
def test_task_names_from_the_recordings_never_write_outside_the_output(tmp_path: Path) -> None:
    hostile = ["../../escaped", "ctl\x1b[2J\x07", "index.html"]
    ids = [f"{name}|take_{i}" for name in hostile for i in range(2)]
    data = _csv_dataset(tmp_path / "data", ids)
    before = set(tmp_path.rglob("*"))
    out = tmp_path / "deep" / "out"
    options = BatchOptions(group_by=r"^(?P<task>.+)\|take_")
    result = batch([data], out, options, jobs=1, show_progress=False)
    written = set(tmp_path.rglob("*")) - before
    assert written, "nothing written"
    for path in written:
        assert path == out.parent or out in (path, *path.parents), path
    doc = json.loads((out / "batch.json").read_text(encoding="utf-8"))
    assert sorted(t["task"] for t in doc["tasks"]) == sorted(hostile)
    folders = [t["folder"] for t in doc["tasks"]]
    assert len(set(folders)) == len(folders)
    assert "index.html" not in folders
    assert all(t.error is None for t in result.tasks), result.failed


def test_folder_names_are_plain_distinct_and_keep_plain_names() -> None:
    names = folder_names(["task_1_cooking", "Task_1_cooking", "a b", "a_b", ".", "..", "/abs"])
    assert names["task_1_cooking"] == "task_1_cooking"
    assert len({n.lower() for n in names.values()}) == len(names)
    for name in names.values():
        assert name
        assert not name.startswith(".")
        assert all(c.isalnum() or c in "._-" for c in name)


@pytest.mark.parametrize(
    ("group_by", "message"),
    [
        ("(", "is no regular expression"),
        ("task_", "has no group named task"),
        (r"^(?P<task>nomatch)/", "do not match --group-by"),
    ],
)
def test_a_bad_grouping_is_a_usage_error(tmp_path: Path, group_by: str, message: str) -> None:
    data = _csv_dataset(tmp_path / "data", ["a/take_0", "a/take_1"])
    with pytest.raises(UsageError, match=message):
        batch([data], tmp_path / "out", BatchOptions(group_by=group_by), show_progress=False)
    assert not (tmp_path / "out").exists()


def test_the_command_says_what_failed_and_exits_with_its_status(
    cli: Callable[..., Result], tmp_path: Path
) -> None:
    data = _csv_dataset(tmp_path / "data", ["good/take_0", "good/take_1", "bad/take_0"])
    result = cli("batch", data, "-o", tmp_path / "out", "--group-by", "^(?P<task>[^/]+)/", "-j1")
    assert result.exit_code == 2, result.output
    assert result.stdout == ""
    assert "batch: bad failed: " in result.stderr
    assert "batch: 1 of 2 tasks learned (0 reused)" in result.stderr
