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

The batch's parts: its options (:mod:`~pipeline.stages.batch.options`), the tasks and
their folder names (:mod:`~pipeline.stages.batch.tasks`), one task's job
(:mod:`~pipeline.stages.batch.job`) and the index (:mod:`~pipeline.stages.batch.index`);
here, the run that reads the recordings once and runs the jobs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc

from pipeline.defaults import DEFAULT_GROUP_BY
from pipeline.errors import InputError
from pipeline.io.jsonartefact import write_json_artefact
from pipeline.io.keypoints import write_keypoints
from pipeline.stages.batch.index import BATCH_CONTRACT, batch_doc, write_index
from pipeline.stages.batch.job import Job, TaskOutcome, reusable, run_task, task_fingerprint
from pipeline.stages.batch.options import BatchOptions
from pipeline.stages.batch.tasks import folder_names, group_demos
from pipeline.stages.extract import read_recordings
from pipeline.stages.parallel import run_parallel
from pipeline.stages.progress import progress_bar

__all__ = [
    "DEFAULT_GROUP_BY",
    "BatchOptions",
    "BatchResult",
    "TaskOutcome",
    "batch",
    "folder_names",
    "group_demos",
]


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
    pending: list[Job] = []
    for task, demos in tasks.items():
        rows = table.filter(pc.is_in(table["demo_id"], value_set=pa.array(demos)))
        fingerprint = task_fingerprint(rows, parameters)
        job = Job(task, output_dir / folders[task], len(demos), fingerprint, options)
        if (found := reusable(job)) is not None:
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

        run_parallel(run_task, pending, jobs=jobs, scheduler=scheduler, on_result=done)
    ordered = tuple(outcomes[t] for t in tasks)
    summary = output_dir / "batch.json"
    write_json_artefact(batch_doc(sources, options, ordered), summary, BATCH_CONTRACT)
    index = output_dir / "index.html"
    write_index(index, ordered)
    return BatchResult(output_dir, ordered, index, summary)
