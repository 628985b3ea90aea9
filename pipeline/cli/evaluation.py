"""The commands that score what is learned: sweep, evaluate, batch, evaluation-report.

Each parses its options and calls its stage, imported when the command runs.
"""

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, cast

import typer

from pipeline.cli.common import (
    INTERRUPTED,
    Epsilon,
    Fps,
    Ignore,
    MethodOption,
    Methods,
    Tau,
    Topic,
    _count,
    _exist,
    _handle_errors,
    _items,
    _jobs,
    _occurrences,
    _output,
    _say,
    _scheduler,
    app,
)
from pipeline.defaults import (
    DEFAULT_DEMOS,
    DEFAULT_EPSILON,
    DEFAULT_FOLDS,
    DEFAULT_GROUP_BY,
    DEFAULT_IGNORE,
    DEFAULT_MIN_STD,
    DEFAULT_TAU,
    DEFAULT_TOPIC,
    METHODS,
    Method,
)
from pipeline.errors import UsageError

if TYPE_CHECKING:
    from pipeline.stages.evaluate import EvaluateResult

__all__: list[str] = []


@app.command("sweep")
@_handle_errors
def sweep_command(
    apkm: Annotated[list[Path], typer.Argument(help="APKM files.", show_default=False)],
    truth: Annotated[
        list[Path], typer.Option(help="Truth of each APKM file, in order (repeatable).")
    ],
    output: Annotated[Path, _output("Folder for the results.")],
    taus: Annotated[
        str, typer.Option(help="Grid of tau: start:stop:step or a,b,c.")
    ] = "0.3:0.95:0.05",
    epsilon: Epsilon = DEFAULT_EPSILON,
    methods: Methods = ",".join(METHODS),
) -> None:
    """Score inference over a grid of tau on fitted datasets (sweep.csv, sweep.png)."""
    _exist(*apkm, *truth)
    from pipeline.stages.sweep import parse_grid, sweep

    chosen = list(_items(methods))
    if unknown := [m for m in chosen if m not in METHODS]:
        msg = f"unknown method {unknown[0]!r}; choose apkm and/or symbolic"
        raise UsageError(msg)
    result = sweep(
        apkm,
        truth,
        output,
        parse_grid(taus),
        methods=cast("list[Method]", chosen),
        epsilon=epsilon,
    )
    _say(f"sweep: {_count(len(result.rows), 'row')} -> {result.table}, {result.picture}")


@app.command("evaluate")
@_handle_errors
def evaluate_command(
    dataset: Annotated[
        Path,
        typer.Argument(
            help="Keypoint table (.parquet), or recordings (a file or folder) read as "
            "extract reads them by default.",
            show_default=False,
        ),
    ],
    truth: Annotated[Path, typer.Option(help="Ground truth to score against (truth.json).")],
    output: Annotated[
        Path,
        typer.Option(
            "--output",
            "-o",
            help="Folder for evaluation.json, scenarios/, evaluation.parquet, the figures "
            "and report.html; a run into it again resumes.",
        ),
    ],
    scenarios: Annotated[int, typer.Option(help="Number of learning scenarios.")] = 100,
    demos: Annotated[
        int | None,
        typer.Option(
            help="Demonstrations added one by one in each scenario.",
            show_default=f"{DEFAULT_DEMOS}, or all if the dataset has fewer",
        ),
    ] = None,
    methods: Methods = ",".join(METHODS),
    seed: Annotated[int, typer.Option(help="Seed of the scenarios' random draws.")] = 0,
    jobs: Annotated[
        int | None,
        _jobs("Worker processes, each running whole scenarios (1: in this process).", "all cores"),
    ] = None,
    scheduler: Annotated[str | None, _scheduler("Run the scenarios")] = None,
    tau: Annotated[
        float | None,
        typer.Option(help="Least degree of a candidate STTC.", show_default=str(DEFAULT_TAU)),
    ] = None,
    epsilon: Annotated[
        float | None,
        typer.Option(help="Equality margin, seconds.", show_default=str(DEFAULT_EPSILON)),
    ] = None,
    min_std: Annotated[
        float | None,
        typer.Option(
            help="Variance floor of the GMMs as a std, seconds.",
            show_default=str(DEFAULT_MIN_STD),
        ),
    ] = None,
    ignore: Ignore = ",".join(DEFAULT_IGNORE),
    cold: Annotated[
        bool,
        typer.Option(
            "--cold",
            help="Fit every step's GMMs from cold starts, not from the previous step's "
            "fits (the reference for the warm starts).",
        ),
    ] = False,
    restart: Annotated[
        bool,
        typer.Option(
            "--restart", help="Discard the scenarios of an earlier evaluation in the folder."
        ),
    ] = False,
    occurrences: Annotated[bool, _occurrences()] = False,
    sweep: Annotated[
        str | None,
        typer.Option(
            help="Evaluate at every value of a grid of tau, epsilon or min-std, e.g. "
            "tau=0.5:0.95:0.05 or min-std=0.01,0.02: one folder <parameter>=<value> per "
            "value, then sweep.csv and sweep.png.",
            show_default=False,
        ),
    ] = None,
) -> None:
    """Run the paper's learning scenarios: add demonstrations one by one, score each step.

    Leaves the table, the figures and report.html in the output folder.
    """
    _exist(dataset, folders=True)
    _exist(truth)
    from pipeline.stages.evaluate import EvaluateOptions, evaluate
    from pipeline.stages.evaluate_sweep import evaluate_sweep, parse_sweep

    grid = parse_sweep(sweep) if sweep is not None else None
    given = {"tau": tau, "epsilon": epsilon, "min_std": min_std}
    if grid is not None and given[grid.parameter] is not None:
        msg = f"--{grid.option} and --sweep {grid.option}=... both set {grid.option}: give one"
        raise UsageError(msg)
    options = EvaluateOptions(
        scenarios=scenarios,
        demos=demos,
        methods=cast("tuple[Method, ...]", _items(methods)),
        seed=seed,
        tau=DEFAULT_TAU if tau is None else tau,
        epsilon=DEFAULT_EPSILON if epsilon is None else epsilon,
        min_std=DEFAULT_MIN_STD if min_std is None else min_std,
        ignore=_items(ignore),
        cold=cold,
        occurrences=occurrences,
    )
    try:
        if grid is None:
            result = evaluate(
                dataset, truth, output, options, jobs=jobs, scheduler=scheduler, restart=restart
            )
            _say_evaluation("evaluate", result, all_demos=demos is None)
        else:
            swept = evaluate_sweep(
                dataset,
                truth,
                output,
                grid,
                options,
                jobs=jobs,
                scheduler=scheduler,
                restart=restart,
                on_point=lambda name, point: _say_evaluation(
                    f"evaluate: {name}", point, all_demos=demos is None
                ),
            )
            figures = ", ".join(str(f) for f in swept.figures)
            _say(
                f"evaluate: {grid.option} at {_count(len(grid.settings), 'value')} -> "
                f"{swept.table}, {figures}"
            )
    except KeyboardInterrupt:
        _say(
            f"evaluate: interrupted; the finished scenarios are kept in {output}: "
            "run the same command again to go on"
        )
        raise typer.Exit(INTERRUPTED) from None


def _say_evaluation(prefix: str, result: "EvaluateResult", *, all_demos: bool) -> None:
    """The status lines of one evaluation: what ran, the final figures, the report."""
    if all_demos and result.demos < DEFAULT_DEMOS:
        _say(
            f"{prefix}: the dataset has {_count(result.available, 'demonstration')}, "
            f"each scenario adds all of them"
        )
    scenarios = result.scenarios_run + result.scenarios_reused
    _say(
        f"{prefix}: {_count(scenarios, 'scenario')} x {_count(result.demos, 'demonstration')} "
        f"({_count(len(result.methods), 'method')}) -> {result.output} "
        f"({result.scenarios_run} computed, {result.scenarios_reused} reused, "
        f"{result.seconds:.1f} s)"
    )
    for final in result.final:
        _say(
            f"{prefix}: {final.method} after {_count(result.demos, 'demonstration')}: "
            f"precision {final.precision:.3f} +- {final.precision_std:.3f}, "
            f"recall {final.recall:.3f} +- {final.recall_std:.3f}, "
            f"{final.correct} of {_count(scenarios, 'scenario')} correct"
        )
    _say(f"{prefix}: report -> {result.report}")


@app.command("batch")
@_handle_errors
def batch_command(
    sources: Annotated[
        list[Path],
        typer.Argument(
            help="Recordings or directories of several tasks, as extract reads them.",
            show_default=False,
        ),
    ],
    output: Annotated[Path, _output("Folder to write: one folder per task.")],
    group_by: Annotated[
        str,
        typer.Option(
            help="Regular expression on the demonstration id whose group (?P<task>...) "
            "names its task; the default fits the KIT layout subject_k/task_.../take_n.",
        ),
    ] = DEFAULT_GROUP_BY,
    topic: Topic = DEFAULT_TOPIC,
    fps: Fps = 30.0,
    skip_invalid: Annotated[
        bool, typer.Option("--skip-invalid", help="Leave bad records out, as extract does.")
    ] = False,
    ignore: Ignore = ",".join(DEFAULT_IGNORE),
    epsilon: Epsilon = DEFAULT_EPSILON,
    tau: Tau = DEFAULT_TAU,
    method: MethodOption = "apkm",
    occurrences: Annotated[bool, _occurrences()] = False,
    folds: Annotated[
        int, typer.Option(help="Folds of each task's cross-validation (validate --folds).")
    ] = DEFAULT_FOLDS,
    validate_by: Annotated[
        str | None,
        typer.Option(
            help="Cross-validate by the groups of this regular expression on the "
            "demonstration id (validate --group-by), e.g. by subject.",
            show_default="by demonstration",
        ),
    ] = None,
    jobs: Annotated[
        int | None, _jobs("Worker processes, each running whole tasks.", "all cores")
    ] = None,
    scheduler: Annotated[str | None, _scheduler("Run the tasks")] = None,
) -> None:
    """Learn one model, report and plan per task of a dataset, and an index of them."""
    _exist(*sources, folders=True)
    from pipeline.stages.batch import BatchOptions, batch
    from pipeline.stages.extract import ExtractOptions
    from pipeline.stages.fit import FitOptions
    from pipeline.stages.infer import InferOptions

    labels = _items(ignore)
    options = BatchOptions(
        group_by=group_by,
        extract=ExtractOptions(topic=topic, fps=fps, skip_invalid=skip_invalid),
        fit=FitOptions(ignore=labels, occurrences=occurrences),
        infer=InferOptions(epsilon=epsilon, tau=tau, method=method),
        folds=folds,
        validate_by=validate_by,
    )
    result = batch(sources, output, options, jobs=jobs, scheduler=scheduler)
    for task in result.failed:
        _say(f"batch: {task.task} failed: {task.error}")
    reused = sum(t.reused for t in result.tasks)
    _say(
        f"batch: {len(result.tasks) - len(result.failed)} of {_count(len(result.tasks), 'task')} "
        f"learned ({reused} reused) -> {result.index}"
    )
    if result.failed:
        raise typer.Exit(result.exit_code)


@app.command("evaluation-report")
@_handle_errors
def evaluation_report_command(
    runs: Annotated[
        list[Path],
        typer.Argument(
            help="Output folders of ttm-pipe evaluate, one dataset each.", show_default=False
        ),
    ],
    output: Annotated[Path, _output("Folder for report.html and the figures.")],
) -> None:
    """Combine finished evaluations into one report: figures, summary.csv, report.html."""
    _exist(*runs, folders=True)
    from pipeline.stages.evaluation_report import evaluation_report

    result = evaluation_report(runs, output)
    _say(
        f"evaluation-report: {_count(len(result.datasets), 'dataset')} "
        f"({', '.join(result.datasets)}) -> {result.html}, {result.summary}"
    )
