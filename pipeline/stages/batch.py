"""The batch stage: one model, report, validation and plan per task of a dataset.

A recorded dataset holds many tasks (the KIT Bimanual Actions dataset: 9 tasks x 6
subjects x 10 takes, ``subject_k/task_.../take_n.json``). :func:`batch` reads the
recordings once, as extract does, splits the demonstrations into tasks by a regular
expression on the demonstration id (its named group ``task``), and runs fit, infer,
report, validate and plan for each task into ``OUT/<task>/``; ``OUT/index.html`` lists
the tasks and ``OUT/batch.json`` (``schemas/batch.schema.json``) holds the same as data.

- **Untrusted names.** Task names come from the recordings' paths and contents. Each
  gets a folder name of letters, digits, ``.``, ``_`` and ``-`` only, never starting
  with a dot (:func:`folder_names`), so that no name (``../../x``, control characters,
  an absolute path) makes the batch write outside ``OUT``; ``batch.json`` keeps the
  original.
- **Failures stay local.** A task that fails (too few demonstrations, a plan whose
  constraints conflict) is listed with its one-line error; the others go on, and the
  result says that something failed.
- **Resumable.** Each task folder gets a ``task.json`` last, with a fingerprint of the
  task's observations and the parameters; a rerun reuses a task whose fingerprint is
  unchanged and whose outputs are all there.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Final

import pyarrow as pa
import pyarrow.compute as pc

from pipeline._version import __version__
from pipeline.defaults import DEFAULT_GROUP_BY
from pipeline.errors import InputError, PipelineError, UsageError
from pipeline.io.jsonartefact import plain, read_json_artefact, write_json_artefact
from pipeline.io.keypoints import write_keypoints
from pipeline.model.evaluation.validation import DEFAULT_FOLDS
from pipeline.stages.extract import ExtractOptions, read_recordings
from pipeline.stages.fit import FitOptions, fit
from pipeline.stages.infer import InferOptions, infer
from pipeline.stages.parallel import run_parallel
from pipeline.stages.plan import PlanOptions, plan
from pipeline.stages.progress import progress_bar
from pipeline.stages.report import report
from pipeline.stages.validate import ValidateOptions, validate

__all__ = [
    "DEFAULT_GROUP_BY",
    "BatchOptions",
    "BatchResult",
    "TaskOutcome",
    "batch",
    "folder_names",
    "group_demos",
]


MIN_DEMOS: Final = 2
"""Fewest demonstrations a task needs: one demonstration has no variation to learn."""

_NAME_LIMIT: Final = 80  # characters of a folder name: far below every file system's 255
_OUTPUTS: Final = (
    "keypoints.parquet",
    "apkm.json",
    "apkm.samples.parquet",
    "constraints.json",
    "report/report.html",
    "validation/report.html",
    "plan.json",
)
_BATCH_CONTRACT: Final = "batch.schema.json"
_TASK_CONTRACT: Final = "batch_task.schema.json"
_RESERVED: Final = ("index.html", "batch.json")  # the batch's own files in OUT


@dataclass(frozen=True, slots=True)
class BatchOptions:
    """Parameters of a batch run.

    Attributes:
        group_by: Regular expression searched in each demonstration id; its group
            ``task`` names the demonstration's task.
        extract: How the recordings are read.
        fit: The fit of each task's APKM.
        infer: The inference of each task's constraints.
        folds: Folds of each task's cross-validation (fewer for a task with fewer
            demonstrations).
        validate_by: Regular expression giving each demonstration's group in the
            cross-validation (``ttm-pipe validate --group-by``); ``None``: by
            demonstration.
    """

    group_by: str = DEFAULT_GROUP_BY
    extract: ExtractOptions = field(default_factory=ExtractOptions)
    fit: FitOptions = field(default_factory=FitOptions)
    infer: InferOptions = field(default_factory=InferOptions)
    folds: int = DEFAULT_FOLDS
    validate_by: str | None = None

    def validate_options(self, demos: int) -> ValidateOptions:
        """The cross-validation of a task of ``demos`` demonstrations.

        At most one fold per demonstration, and no learning curve: the index gives the
        held-out figures of the models learned from all the other folds (``ttm-pipe
        validate`` on a task's keypoints draws the curve).
        """
        fit, infer = self.fit, self.infer
        return ValidateOptions(
            folds=min(self.folds, demos),
            group_by=self.validate_by,
            fractions=(1.0,),
            method=infer.method,
            epsilon=infer.epsilon,
            tau=infer.tau,
            ignore=fit.ignore,
            min_std=fit.min_std,
            max_components=fit.max_components,
            seed=fit.seed,
            fitter=fit.fitter,
            occurrences=fit.occurrences,
        )

    def pattern(self) -> re.Pattern[str]:
        """The compiled ``group_by``.

        Raises:
            UsageError: It is no regular expression, or has no group ``task``.
        """
        try:
            pattern = re.compile(self.group_by)
        except re.error as err:
            msg = f"group_by {self.group_by!r} is no regular expression: {err}"
            raise UsageError(msg, option="group_by") from None
        if "task" not in pattern.groupindex:
            msg = f"group_by {self.group_by!r} has no group named task: (?P<task>...)"
            raise UsageError(msg, option="group_by")
        return pattern

    def fingerprint_parameters(self) -> dict[str, Any]:
        """The parameters a task's outputs depend on (not how the recordings were found)."""
        return {
            "fit": plain(asdict(self.fit)),
            "infer": plain(asdict(self.infer)),
            "folds": self.folds,
            "validate_by": self.validate_by,
        }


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


@dataclass(frozen=True, slots=True)
class BatchResult:
    """What a batch run wrote."""

    output_dir: Path
    tasks: tuple[TaskOutcome, ...]
    index: Path
    summary: Path

    @property
    def failed(self) -> tuple[TaskOutcome, ...]:
        """The tasks that stopped with an error."""
        return tuple(t for t in self.tasks if t.error is not None)

    @property
    def exit_code(self) -> int:
        """0 if every task ran through, else the highest exit status of the failures."""
        return max((t.exit_code for t in self.failed), default=0)


def group_demos(demo_ids: Sequence[str], pattern: re.Pattern[str]) -> dict[str, list[str]]:
    """Task name -> its demonstration ids (sorted), by ``pattern``'s group ``task``.

    >>> group_demos(
    ...     ["s1/task_a/take_0", "s2/task_a/take_1", "s1/task_b/take_0"],
    ...     re.compile(DEFAULT_GROUP_BY),
    ... )
    {'task_a': ['s1/task_a/take_0', 's2/task_a/take_1'], 'task_b': ['s1/task_b/take_0']}

    Raises:
        UsageError: A demonstration id does not match, or matches with an empty task.
    """
    tasks: dict[str, list[str]] = {}
    unmatched = []
    for demo in sorted(set(demo_ids)):
        found = pattern.search(demo)
        if found is None or not found.group("task"):
            unmatched.append(demo)
        else:
            tasks.setdefault(found.group("task"), []).append(demo)
    if unmatched:
        msg = (
            f"{len(unmatched)} of {len(set(demo_ids))} demonstration ids do not match "
            f"--group-by {pattern.pattern!r} (with a non-empty group task), the first "
            f"{unmatched[0]!r}"
        )
        raise UsageError(msg)
    return dict(sorted(tasks.items()))


def folder_names(tasks: Sequence[str]) -> dict[str, str]:
    r"""Task name -> a folder name that is safe under any output folder, all distinct.

    Runs of characters other than letters, digits, ``.``, ``_`` and ``-`` become ``_``
    and leading dots go, so no name climbs out of its parent, hides, or carries a
    separator or control character; two names that would clash (also in a file system
    that ignores case) get ``-2``, ``-3``, ...

    >>> names = folder_names(["../../etc", "a/b", "A_b", "tab\there", "", "index.html"])
    >>> list(names.values())
    ['_.._etc', 'a_b', 'A_b-2', 'tab_here', 'task', 'index.html-2']
    """
    names: dict[str, str] = {}
    taken = {n.lower() for n in _RESERVED}
    for task in tasks:
        base = re.sub(r"[^A-Za-z0-9._-]+", "_", task).lstrip(".")[:_NAME_LIMIT] or "task"
        name, n = base, 1
        while name.lower() in taken:
            n += 1
            name = f"{base}-{n}"
        taken.add(name.lower())
        names[task] = name
    return names


def _fingerprint(table: pa.Table, parameters: dict[str, Any]) -> str:
    """SHA-256 of a task's observations (columns, not metadata) and the parameters."""
    digest = hashlib.sha256()
    bare = pa.table(table.columns, names=table.column_names)
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, bare.schema) as writer:
        writer.write_table(bare)
    digest.update(sink.getvalue().to_pybytes())
    text = json.dumps({"ttm_pipe": __version__, "parameters": parameters}, sort_keys=True)
    digest.update(text.encode("utf-8"))
    return digest.hexdigest()


@dataclass(frozen=True, slots=True)
class _Job:
    task: str
    folder: Path
    demos: int
    fingerprint: str
    options: BatchOptions


def _task_doc(job: _Job, outcome: TaskOutcome) -> dict[str, Any]:
    return {
        "schema": "batch_task/1",
        "ttm_pipe": __version__,
        "fingerprint": job.fingerprint,
        "outcome": outcome.row(),
    }


def _reusable(job: _Job) -> TaskOutcome | None:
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


def _run_task(job: _Job) -> TaskOutcome:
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


def batch(  # noqa: PLR0913 - keyword-only execution settings
    sources: Sequence[Path | str],
    output_dir: Path | str,
    options: BatchOptions | None = None,
    *,
    jobs: int | None = None,
    scheduler: str | None = None,
    show_progress: bool = True,
) -> BatchResult:
    """Learn one model per task of the recordings in ``sources``, into ``output_dir``.

    Args:
        sources: Recordings or folders of them, as extract reads them.
        output_dir: ``OUT``: one folder per task, ``index.html`` and ``batch.json``.
        options: The grouping and the parameters of each stage.
        jobs: Worker processes, each running whole tasks; ``None``: every core this
            process may use; 1: one task after the other in this process.
        scheduler: Run the tasks on the Dask cluster of this scheduler instead.
        show_progress: Show progress on stderr.

    Raises:
        InputError: A recording cannot be read (without ``--skip-invalid``).
        UsageError: ``group_by`` is invalid or a demonstration id does not match it.
        OutputError: A file cannot be written.

    A task that fails is listed with its error in the result, the index and
    ``batch.json``; it does not stop the others.
    """
    options = options or BatchOptions()
    pattern = options.pattern()  # before any reading: a bad option fails at once
    options.infer.check()
    output_dir = Path(output_dir)
    extracted = read_recordings(sources, options.extract, show_progress=show_progress)
    table = extracted.table
    tasks = group_demos([str(d) for d in table["demo_id"].to_pylist()], pattern)
    if not tasks:
        msg = "no demonstration to learn from"
        raise InputError(Path(str(sources[0])) if sources else output_dir, msg)
    folders = folder_names(list(tasks))
    parameters = options.fingerprint_parameters()
    outcomes: dict[str, TaskOutcome] = {}
    pending: list[_Job] = []
    for task, demos in tasks.items():
        rows = table.filter(pc.is_in(table["demo_id"], value_set=pa.array(demos)))
        fingerprint = _fingerprint(rows, parameters)
        job = _Job(task, output_dir / folders[task], len(demos), fingerprint, options)
        if (found := _reusable(job)) is not None:
            outcomes[task] = found
            continue
        job.folder.mkdir(parents=True, exist_ok=True)
        write_keypoints(rows, job.folder / "keypoints.parquet")
        pending.append(job)
    with progress_bar() as progress:
        bar = progress.add_task(
            "batch", total=len(tasks), completed=len(outcomes), visible=show_progress
        )

        def done(index: int, outcome: TaskOutcome) -> None:
            outcomes[pending[index].task] = outcome
            progress.advance(bar)

        run_parallel(_run_task, pending, jobs=jobs, scheduler=scheduler, on_result=done)
    ordered = tuple(outcomes[t] for t in tasks)
    summary = output_dir / "batch.json"
    write_json_artefact(_batch_doc(sources, options, ordered), summary, _BATCH_CONTRACT)
    index = output_dir / "index.html"
    _write_index(index, ordered)
    return BatchResult(output_dir, ordered, index, summary)


def _batch_doc(
    sources: Sequence[Path | str], options: BatchOptions, tasks: Sequence[TaskOutcome]
) -> dict[str, Any]:
    return {
        "schema": "batch/1",
        "ttm_pipe": __version__,
        "sources": [str(s) for s in sources],
        "parameters": {"group_by": options.group_by, **options.fingerprint_parameters()},
        "tasks": [t.row() for t in tasks],
    }


def _share(x: float | None) -> str:
    return "-" if x is None else f"{x:.4f}"


def _percent(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


def _write_index(path: Path, tasks: Sequence[TaskOutcome]) -> None:
    # The HTML helpers bring matplotlib: imported here, after the tasks ran.
    from pipeline.io.atomic import atomic_output  # noqa: PLC0415
    from pipeline.stages.htmlreport import escape, page  # noqa: PLC0415

    head = (
        "task",
        "demonstrations",
        "actions",
        "subtasks",
        "STTCs",
        "held-out violation rate",
        "within 1 / 2 std",
        "report or error",
    )
    out = ["<table><tr>", *(f"<th>{escape(h)}</th>" for h in head), "</tr>"]
    for t in tasks:
        counts = (t.demos, t.actions, t.subtasks, t.sttcs, _share(t.violation_rate))
        within = f"{_percent(t.within_1_std)} / {_percent(t.within_2_std)}"
        if t.error is None:
            last = (
                f'<a href="{escape(t.folder)}/report/report.html">report</a>, '
                f'<a href="{escape(t.folder)}/validation/report.html">validation</a>'
            )
        else:
            last = f'<span class="note">failed: {escape(t.error)}</span>'
        out.append(f'<tr class="{"FP" if t.error else ""}"><td>{escape(t.task)}</td>')
        out.extend(f'<td class="num">{n}</td>' for n in counts)
        out.append(f'<td class="num">{within}</td>')
        out.append(f"<td>{last}</td></tr>")
    out.append("</table>")
    failed = sum(t.error is not None for t in tasks)
    sections = [
        f"<h1>ttm-pipe batch: {len(tasks)} tasks</h1>",
        f"<p>{len(tasks) - failed} learned, {failed} failed.</p>",
        "".join(out),
    ]
    with atomic_output(path) as tmp:
        tmp.write_text(page("ttm-pipe batch", sections), encoding="utf-8")
