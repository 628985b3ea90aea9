"""One task of a batch: fit, infer, report, validate and plan into its folder, resumably.

A :class:`Job` is one task's work, run in a worker process or on a cluster
(:func:`run_task`); its :class:`TaskOutcome` is what became of it, written last to the
task's ``task.json`` with the task's :func:`task_fingerprint` (its observations, the
parameters and the code), so that a rerun reuses a task whose fingerprint is unchanged
and whose outputs are all there (:func:`reusable`). A task that fails keeps its
one-line error.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Final

import pyarrow as pa

from pipeline._version import __version__
from pipeline.errors import InputError, PipelineError
from pipeline.io.digest import code_digest
from pipeline.io.jsonartefact import read_json_artefact, write_json_artefact
from pipeline.stages.batch.options import BatchOptions
from pipeline.stages.fit import fit
from pipeline.stages.infer import infer
from pipeline.stages.plan import PlanOptions, plan
from pipeline.stages.report import report
from pipeline.stages.validate import validate

__all__ = ["MIN_DEMOS", "Job", "TaskOutcome", "reusable", "run_task", "task_fingerprint"]


MIN_DEMOS: Final = 2
"""Fewest demonstrations a task needs: one demonstration has no variation to learn."""

_OUTPUTS: Final = (
    "keypoints.parquet",
    "apkm.json",
    "apkm.samples.parquet",
    "constraints.json",
    "report/report.html",
    "validation/report.html",
    "plan.json",
)
_TASK_CONTRACT: Final = "batch_task.schema.json"


@dataclass(frozen=True, slots=True)
class TaskOutcome:
    """What became of one task.

    Attributes:
        task: The task's name as the demonstration ids give it.
        folder: Its folder's name under ``OUT``.
        demos: Its demonstrations.
        actions: Its actions (0 when it failed before fitting).
        subtasks: Subtasks learned.
        sttcs: STTCs learned.
        violation_rate: Share of the held-out observation pairs that break the STTCs
            learned without them (``None``: none checked, or not validated).
        within_1_std, within_2_std: Shares of the held-out keypoint differences within
            1 and 2 stds of their SSTTC's mean.
        error: The one-line error that stopped it, ``None`` if it ran through.
        exit_code: The exit status the error would give alone (0 if none).
        reused: Found complete from an earlier run with the same inputs and parameters.
    """

    task: str
    folder: str
    demos: int
    actions: int = 0
    subtasks: int = 0
    sttcs: int = 0
    violation_rate: float | None = None
    within_1_std: float | None = None
    within_2_std: float | None = None
    error: str | None = None
    exit_code: int = 0
    reused: bool = False

    def row(self) -> dict[str, Any]:
        """The outcome as ``batch.json`` lists it."""
        doc = asdict(self)
        del doc["reused"]
        return doc


def task_fingerprint(table: pa.Table, parameters: dict[str, Any]) -> str:
    """SHA-256 of a task's observations (columns, not metadata), the parameters and the code.

    The code is :func:`~pipeline.io.digest.code_digest`: a rerun after ttm-pipe changed
    relearns every task, even where the version is the same.
    """
    digest = hashlib.sha256()
    bare = pa.table(table.columns, names=table.column_names)
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, bare.schema) as writer:
        writer.write_table(bare)
    digest.update(sink.getvalue().to_pybytes())
    what = {"ttm_pipe": __version__, "code": code_digest(), "parameters": parameters}
    text = json.dumps(what, sort_keys=True)
    digest.update(text.encode("utf-8"))
    return digest.hexdigest()


@dataclass(frozen=True, slots=True)
class Job:
    """One task's work: its name, folder, demonstrations, fingerprint and the options."""

    task: str
    folder: Path
    demos: int
    fingerprint: str
    options: BatchOptions


def _task_doc(job: Job, outcome: TaskOutcome) -> dict[str, Any]:
    return {
        "schema": "batch_task/1",
        "ttm_pipe": __version__,
        "fingerprint": job.fingerprint,
        "outcome": outcome.row(),
    }


def reusable(job: Job) -> TaskOutcome | None:
    """The outcome an earlier run recorded for ``job``, if it still stands."""
    path = job.folder / "task.json"
    if not path.is_file() or not all((job.folder / o).is_file() for o in _OUTPUTS):
        return None
    try:
        doc = read_json_artefact(path, _TASK_CONTRACT, "batch_task/1")
    except InputError:
        return None  # damaged or of another version: recompute
    if doc["fingerprint"] != job.fingerprint or doc["outcome"]["error"] is not None:
        return None
    return replace(TaskOutcome(**doc["outcome"]), reused=True)


def run_task(job: Job) -> TaskOutcome:
    """Fit, infer, report and plan one task whose keypoints are in its folder."""
    folder = job.folder
    keypoints = folder / "keypoints.parquet"
    outcome = TaskOutcome(job.task, folder.name, job.demos)
    try:
        if job.demos < MIN_DEMOS:
            msg = f"{job.demos} demonstration(s); a task needs at least {MIN_DEMOS}"
            raise InputError(keypoints, msg)
        fitted = fit(keypoints, folder / "apkm.json", job.options.fit, show_progress=False, jobs=1)
        outcome = replace(outcome, actions=fitted.actions)
        inferred = infer(folder / "apkm.json", folder / "constraints.json", job.options.infer)
        model = inferred.model
        outcome = replace(outcome, subtasks=len(model.subtasks), sttcs=len(model.sttcs))
        report(folder / "constraints.json", folder / "report")
        checked = validate(
            keypoints,
            folder / "validation",
            job.options.validate_options(job.demos),
            show_progress=False,
            jobs=1,
        ).validation.final
        outcome = replace(
            outcome,
            violation_rate=checked.violations.rate,
            within_1_std=checked.calibration.share_1,
            within_2_std=checked.calibration.share_2,
        )
        plan(
            folder / "constraints.json",
            folder / "plan.json",
            PlanOptions(),
            timeline=folder / "plan.png",
        )
    except PipelineError as err:
        outcome = replace(outcome, error=" ".join(str(err).split()), exit_code=err.exit_code)
    write_json_artefact(_task_doc(job, outcome), folder / "task.json", _TASK_CONTRACT)
    return outcome
