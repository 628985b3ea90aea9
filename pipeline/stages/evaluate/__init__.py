"""The evaluate stage: the paper's learning scenarios on a dataset, scored against a truth.

A scenario is a seeded random order of D demonstrations of the dataset
(:func:`~pipeline.model.evaluation.learning.scenario_order`), added one by one; after
each, both methods learn from the demonstrations seen so far and are scored against the
truth (:func:`~pipeline.model.evaluation.learning.run_scenario`, docs/design.md,
"Learning scenarios"). The scenarios are independent work items for
:func:`~pipeline.stages.parallel.run_parallel`: worker processes here, or a Dask cluster.

The output folder holds ``evaluation.json`` (inputs and parameters, written first), one
``scenarios/scenario_NNNNN.parquet`` per finished scenario (written as it arrives, in
this process) and, at the end, ``evaluation.parquet``: every row, sorted
(:mod:`pipeline.io.evaluation`); then the evaluation's figures and ``report.html``
(:mod:`pipeline.stages.evaluation_report`). A run into a folder that holds the same evaluation
reuses the scenarios finished there, so an interrupted evaluation goes on where it
stopped; a folder of another evaluation is refused unless ``restart`` discards it
(:mod:`pipeline.io.evaluation_folder`). A scenario's rows do not depend on how many
jobs run it, nor on which scenarios ran before, so a resumed evaluation gives the table
an uninterrupted one gives.

The package holds the run; its parameters are :class:`EvaluateOptions`
(:mod:`~pipeline.stages.evaluate.options`).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa

from pipeline._version import __version__
from pipeline.defaults import DEFAULT_DEMOS
from pipeline.errors import InfeasibleError, InputError, UsageError
from pipeline.io.digest import code_digest
from pipeline.io.evaluation import (
    RUN_FILE,
    TABLE_FILE,
    evaluation_table,
    sort_table,
    write_evaluation_table,
)
from pipeline.io.evaluation_folder import finished_parts, open_run, part_path
from pipeline.io.inputs import input_ref
from pipeline.io.keypoints import read_keypoints
from pipeline.io.truth import read_truth
from pipeline.model.constraints.task import Method
from pipeline.model.evaluation.learning import (
    LearningConfig,
    Prepared,
    prepare,
    run_scenario,
    scenario_order,
)
from pipeline.model.evaluation.scoring import closure_of
from pipeline.model.evaluation.truth import Truth
from pipeline.stages.evaluate.options import EvaluateOptions
from pipeline.stages.evaluation_report import (
    COMPARISON_FILE,
    REPORT_FILE,
    SUMMARY_FILE,
    evaluation_report,
)
from pipeline.stages.observations import (
    check_fit_limits,
    learning_observations,
    observation_columns,
    resolution_of,
)
from pipeline.stages.parallel import parallel_map
from pipeline.stages.progress import progress_bar
from pipeline.stages.recordings import read_recordings

__all__ = [
    "DEFAULT_DEMOS",
    "EvaluateOptions",
    "EvaluateResult",
    "FinalScore",
    "evaluate",
    "part_path",
]


@dataclass(frozen=True, slots=True)
class FinalScore:
    """A method's scores at the last step, over the scenarios.

    Attributes:
        method: ``apkm`` or ``symbolic``.
        precision: Mean precision.
        precision_std: Its standard deviation over the scenarios (0 for one).
        recall: Mean recall.
        recall_std: Its standard deviation over the scenarios.
        correct: Scenarios whose subtasks and precedences are right.
    """

    method: Method
    precision: float
    precision_std: float
    recall: float
    recall_std: float
    correct: int


@dataclass(frozen=True, slots=True)
class EvaluateResult:
    """What an evaluate run did and wrote.

    Attributes:
        output: ``evaluation.parquet``.
        scenarios_run: Scenarios computed by this run.
        scenarios_reused: Scenarios found finished in the output folder.
        rows: Rows of the table.
        seconds: Wall time of the run.
        demos: Demonstrations per scenario.
        available: Demonstrations in the dataset.
        methods: The methods scored.
        final: Per method, the scores after the last step.
        task: The truth's task (the dataset's name in the report).
        report: ``report.html`` of the evaluation, in its folder.
    """

    output: Path
    scenarios_run: int
    scenarios_reused: int
    rows: int
    seconds: float
    demos: int
    available: int
    methods: tuple[Method, ...]
    final: tuple[FinalScore, ...]
    task: str
    report: Path


def _read_dataset(path: Path, show_progress: bool) -> pd.DataFrame:
    """A keypoint table (``.parquet``) as it is; anything else read as recordings."""
    if path.suffix == ".parquet" and not path.is_dir():
        return read_keypoints(path)
    return read_recordings([path], show_progress=show_progress).table.to_pandas()


def _check_truth(truth: Truth, truth_path: Path, actions: set[str], dataset: Path) -> None:
    """Refuse a truth that shares no action with the dataset, or contradicts itself."""
    if not actions & set(truth.actions):
        shown = ", ".join(repr(a) for a in sorted(actions)[:3])
        msg = (
            f"none of its {len(truth.actions)} actions occurs in {dataset} "
            f"(whose {len(actions)} actions begin {shown}): is it the truth of another task?"
        )
        raise InputError(truth_path, msg)
    try:
        closure_of(truth)
    except InfeasibleError as err:
        raise InputError(truth_path, str(err)) from err


def _demos(options: EvaluateOptions, available: int) -> int:
    if options.demos is None:
        return min(DEFAULT_DEMOS, available)
    if options.demos > available:
        msg = f"--demos {options.demos} is more than the {available} demonstrations of the dataset"
        raise UsageError(msg)
    return options.demos


def _scenario_rows(
    prepared: Prepared,
    truth: Truth,
    config: LearningConfig,
    item: tuple[int, tuple[int, ...]],
) -> list[dict[str, Any]]:
    """Run one scenario (a work item: ``(number, order)``); return its rows."""
    scenario, order = item
    results = run_scenario(prepared, order, truth, config, scenario=scenario)
    return [r.metrics() for r in results]


def _final_scores(table: pa.Table, methods: Sequence[Method]) -> tuple[FinalScore, ...]:
    frame = table.to_pandas()
    last = frame[frame["step"] == frame["step"].max()]
    scores = []
    for method in methods:
        rows = last[last["method"] == method]
        scores.append(
            FinalScore(
                method,
                float(rows["precision"].mean()),
                float(rows["precision"].std(ddof=0)),
                float(rows["recall"].mean()),
                float(rows["recall"].std(ddof=0)),
                int(rows["correct_scenario"].sum()),
            )
        )
    return tuple(scores)


def evaluate(  # noqa: PLR0913 - keyword-only execution settings
    dataset: Path | str,
    truth: Path | str,
    output_dir: Path | str,
    options: EvaluateOptions | None = None,
    *,
    jobs: int | None = None,
    scheduler: str | None = None,
    restart: bool = False,
    show_progress: bool = True,
) -> EvaluateResult:
    """Run the learning scenarios of ``dataset`` against ``truth``; write ``output_dir``.

    Args:
        dataset: A keypoint table (``.parquet``), or recordings (a file or a folder)
            read as ``ttm-pipe extract`` reads them with its defaults.
        truth: The task's ``truth.json``. Actions it names that the dataset lacks are
            scored as never found; it must share at least one action with the dataset.
        output_dir: Folder for ``evaluation.json``, ``scenarios/``,
            ``evaluation.parquet`` and, at the end, the evaluation's report
            (:func:`~pipeline.stages.evaluation_report.evaluation_report`); made if
            missing.
        options: The evaluation's parameters.
        jobs: Worker processes, each running whole scenarios; ``None``: every core this
            process may use; 1: one after the other in this process.
        scheduler: Run the scenarios on the Dask cluster of this scheduler instead.
        restart: Discard the scenarios, the table and its report in ``output_dir`` first.
        show_progress: Show a progress bar on stderr (if it is a terminal).

    Raises:
        InputError: The dataset or the truth cannot be read, they share no action, the
            truth contradicts itself, or the dataset has fewer than two actions left.
        UsageError: An option is out of range or names an unknown method, ``--demos``
            exceeds the dataset, or ``output_dir`` holds another evaluation.
        OutputError: A file cannot be written, or (``restart``) removed.
    """
    began = time.perf_counter()
    options = options or EvaluateOptions()
    options.check()
    run_all = parallel_map(jobs, scheduler)  # checks jobs before any work
    dataset, truth_path, output_dir = Path(dataset), Path(truth), Path(output_dir)
    truth_model = read_truth(truth_path)
    kept = learning_observations(
        _read_dataset(dataset, show_progress),
        options.ignore,
        occurrences=options.occurrences,
        source=dataset,
    )
    check_fit_limits(kept, dataset)
    actions = set(kept["action"])
    if len(actions) < 2:  # noqa: PLR2004 - a pair needs two actions
        ignored = ", ".join(options.ignore) or "none"
        msg = f"{len(actions)} action(s) left after ignoring {ignored}; scenarios need two"
        raise InputError(dataset, msg)
    _check_truth(truth_model, truth_path, actions, dataset)
    prepared = prepare(*observation_columns(kept))
    available = len(prepared.demos)
    demos = _demos(options, available)
    methods = options.chosen_methods()
    run = {
        "ttm_pipe": __version__,
        "code": code_digest(),
        "dataset": input_ref(dataset, output_dir / RUN_FILE),
        "truth": input_ref(truth_path, output_dir / RUN_FILE),
        "task": truth_model.task,
        "demonstrations": available,
        "parameters": options.parameters(demos),
    }
    open_run(
        output_dir, run, restart=restart, derived=(REPORT_FILE, SUMMARY_FILE, COMPARISON_FILE)
    )

    parts = finished_parts(output_dir, run, options.scenarios, demos * len(methods))
    reused = len(parts)
    pending = [
        (s, scenario_order(available, demos, options.seed, s))
        for s in range(options.scenarios)
        if s not in parts
    ]
    # The labels' frame grid is the dataset's (hashed above), as fit records it.
    config = replace(options.learning_config(), resolution=resolution_of(kept))
    work = functools.partial(_scenario_rows, prepared, truth_model, config)
    with progress_bar() as progress:
        task = progress.add_task(
            "evaluate", total=options.scenarios, completed=reused, visible=show_progress
        )

        def keep(index: int, rows: list[dict[str, Any]]) -> None:
            scenario = pending[index][0]
            parts[scenario] = evaluation_table(rows, run)
            write_evaluation_table(parts[scenario], part_path(output_dir, scenario))
            progress.advance(task)

        run_all(work, pending, on_result=keep)

    table = sort_table(pa.concat_tables([parts[s] for s in range(options.scenarios)]))
    output = output_dir / TABLE_FILE
    write_evaluation_table(table, output)
    report = evaluation_report([output_dir], output_dir)
    return EvaluateResult(
        output=output,
        scenarios_run=len(pending),
        scenarios_reused=reused,
        rows=table.num_rows,
        seconds=time.perf_counter() - began,
        demos=demos,
        available=available,
        methods=methods,
        final=_final_scores(table, methods),
        task=truth_model.task,
        report=report.html,
    )
