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
stopped; a folder of another evaluation is refused unless ``restart`` discards it.
A scenario's rows do not depend on how many jobs run it, nor on which scenarios ran
before, so a resumed evaluation gives the table an uninterrupted one gives.
"""

from __future__ import annotations

import functools
import shutil
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Final

import pandas as pd
import pyarrow as pa

from pipeline._version import __version__
from pipeline.defaults import DEFAULT_DEMOS, DEFAULT_IGNORE
from pipeline.errors import InfeasibleError, InputError, OutputError, UsageError
from pipeline.io.evaluation import (
    RUN_FILE,
    TABLE_FILE,
    evaluation_table,
    read_evaluation_run,
    read_evaluation_table,
    sort_table,
    write_evaluation_run,
    write_evaluation_table,
)
from pipeline.io.inputs import input_ref
from pipeline.io.keypoints import read_keypoints
from pipeline.io.truth import read_truth
from pipeline.limits import MAX_EVALUATE_SCENARIOS
from pipeline.model.constraints.inference import DEFAULT_TAU
from pipeline.model.constraints.task import Method
from pipeline.model.evaluation.learning import (
    METHODS,
    LearningConfig,
    Prepared,
    prepare,
    run_scenario,
    scenario_order,
)
from pipeline.model.evaluation.scoring import closure_of
from pipeline.model.evaluation.truth import Truth
from pipeline.model.mixture import DEFAULT_MIN_STD, MixtureConfig
from pipeline.model.relations.fuzzy import DEFAULT_EPSILON
from pipeline.stages.checks import Check, learning_checks, raise_first
from pipeline.stages.evaluation_report import REPORT_FILE, SUMMARY_FILE, evaluation_report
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


PARTS: Final = "scenarios"


@dataclass(frozen=True, slots=True)
class EvaluateOptions:
    """Parameters of the evaluate stage (all recorded in ``evaluation.json``).

    Attributes:
        scenarios: Number of scenarios S.
        demos: Demonstrations per scenario D; ``None``: :data:`DEFAULT_DEMOS`, or all
            of them if the dataset has fewer.
        methods: The methods scored at each step, of ``apkm`` and ``symbolic``.
        seed: Seed of the scenarios' draws (scenario s draws from (seed, s)).
        tau: Least degree of a candidate STTC.
        epsilon: Equality margin, seconds.
        min_std: Variance floor of the GMMs as a standard deviation, seconds.
        max_components: Largest number of GMM components tried.
        ignore: Labels left out (verbs or action ids), as in ``ttm-pipe fit``.
        cold: Fit every step's GMMs from cold starts (``ttm-pipe fit``'s fits) instead
            of starting from the previous step's: the reference for the warm starts.
        occurrences: Learn repeated actions as their occurrences, as ``ttm-pipe fit
            --occurrences`` does (the truth must then name them ``action #k``).
    """

    scenarios: int = 100
    demos: int | None = None
    methods: tuple[Method, ...] = METHODS
    seed: int = 0
    tau: float = DEFAULT_TAU
    epsilon: float = DEFAULT_EPSILON
    min_std: float = DEFAULT_MIN_STD
    max_components: int = 10
    ignore: tuple[str, ...] = DEFAULT_IGNORE
    cold: bool = False
    occurrences: bool = False

    def check(self) -> None:
        """Raise :class:`UsageError` for an option out of range."""
        scenarios = self.scenarios
        raise_first(
            [
                Check(scenarios < 1, "scenarios", f"must be at least 1, got {scenarios}"),
                Check(
                    scenarios > MAX_EVALUATE_SCENARIOS,
                    "scenarios",
                    f"may be at most {MAX_EVALUATE_SCENARIOS}, got {scenarios}",
                ),
                Check(
                    self.demos is not None and self.demos < 1,
                    "demos",
                    f"must be at least 1, got {self.demos}",
                ),
                *learning_checks(
                    seed=self.seed,
                    tau=self.tau,
                    epsilon=self.epsilon,
                    min_std=self.min_std,
                    max_components=self.max_components,
                ),
            ]
        )
        choices = ", ".join(METHODS)
        if unknown := [m for m in self.methods if m not in METHODS]:
            msg = f"methods names an unknown one, {unknown[0]!r}; choose from {choices}"
            raise UsageError(msg, option="methods")
        if not self.methods:
            msg = f"methods names no method; choose from {choices}"
            raise UsageError(msg, option="methods")

    def chosen_methods(self) -> tuple[Method, ...]:
        """The methods, each once, in :data:`~pipeline.model.evaluation.learning.METHODS` order."""
        return tuple(m for m in METHODS if m in self.methods)

    def learning_config(self) -> LearningConfig:
        """How each step learns with these options."""
        mixture = MixtureConfig(max_components=self.max_components, min_std=self.min_std)
        return LearningConfig(
            mixture=mixture,
            epsilon=self.epsilon,
            tau=self.tau,
            methods=self.chosen_methods(),
            warm_start=not self.cold,
        )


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


def part_path(output_dir: Path, scenario: int) -> Path:
    """Return where the scores of one scenario go.

    >>> part_path(Path("ev"), 42).as_posix()
    'ev/scenarios/scenario_00042.parquet'
    """
    return output_dir / PARTS / f"scenario_{scenario:05d}.parquet"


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


_UNSET: Final[dict[str, Any]] = {"occurrences": False}
"""Parameters recorded only when set, and their value when absent."""


def _value(parameters: dict[str, Any], key: str) -> Any:  # noqa: ANN401 - any parameter
    return parameters.get(key, _UNSET.get(key))


def _differences(found: dict[str, Any], wanted: dict[str, Any]) -> list[str]:
    """What differs between a recorded run and this one, in words."""
    changes = [
        f"the {kind} has changed (sha256)"
        for kind in ("dataset", "truth")
        if found[kind]["sha256"] != wanted[kind]["sha256"]
    ]
    old, new = found["parameters"], wanted["parameters"]
    # Over the keys of both: an option recorded only when set differs by its absence.
    changes += [
        f"{key.replace('_', '-')}: {_value(old, key)!r} there, {_value(new, key)!r} now"
        for key in [*new, *(k for k in old if k not in new)]
        if _value(old, key) != _value(new, key)
    ]
    return changes


def _open_run(output_dir: Path, run: dict[str, Any], *, restart: bool) -> None:
    """Make ``output_dir`` hold this evaluation: new, resumed, or (``restart``) redone."""
    run_file, parts = output_dir / RUN_FILE, output_dir / PARTS
    advice = "choose another output folder, or pass --restart to start this one over"
    if restart:
        try:
            if parts.exists():
                shutil.rmtree(parts)
            # the table, and the report of it (written anew at the end)
            for name in (TABLE_FILE, REPORT_FILE, SUMMARY_FILE):
                (output_dir / name).unlink(missing_ok=True)
        except OSError as err:
            raise OutputError(output_dir, f"cannot discard the earlier evaluation: {err}") from err
    elif run_file.exists():
        try:
            found = read_evaluation_run(run_file)
        except InputError as err:
            msg = f"{err}; {advice}"
            raise UsageError(msg) from err
        if changes := _differences(found, run):
            listed = "; ".join(changes)
            msg = f"{output_dir} holds an evaluation of other inputs or parameters ({listed})"
            msg = f"{msg}: {advice}"
            raise UsageError(msg)
        return
    elif parts.exists():
        msg = f"{parts} holds scenarios of an evaluation without {RUN_FILE}: {advice}"
        raise UsageError(msg)
    write_evaluation_run(run, run_file)


def _finished(path: Path, run: dict[str, Any], scenario: int, rows: int) -> pa.Table | None:
    """The scores of a scenario finished before, or ``None`` if its part is not whole."""
    try:
        table = read_evaluation_table(path, run)
    except InputError:
        return None
    scenarios = table.column("scenario").unique().to_pylist()
    return table if table.num_rows == rows and scenarios == [scenario] else None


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
                int(rows["correct"].sum()),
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
    parameters: dict[str, Any] = {
        "scenarios": options.scenarios,
        "demos": demos,
        "methods": list(methods),
        "seed": options.seed,
        "tau": options.tau,
        "epsilon": options.epsilon,
        "min_std": options.min_std,
        "max_components": options.max_components,
        "ignore": sorted(set(options.ignore)),
        "cold": options.cold,
    }
    if options.occurrences:  # absent otherwise: folders of earlier runs still resume
        parameters["occurrences"] = True
    run = {
        "ttm_pipe": __version__,
        "dataset": input_ref(dataset, output_dir / RUN_FILE),
        "truth": input_ref(truth_path, output_dir / RUN_FILE),
        "task": truth_model.task,
        "demonstrations": available,
        "parameters": parameters,
    }
    _open_run(output_dir, run, restart=restart)

    rows_per_scenario = demos * len(methods)
    parts: dict[int, pa.Table] = {}
    for s in range(options.scenarios):
        if (found := _finished(part_path(output_dir, s), run, s, rows_per_scenario)) is not None:
            parts[s] = found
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
