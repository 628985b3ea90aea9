"""The ``ttm-pipe`` command line: parses options and calls a stage, nothing more.

Errors a user can cause (:class:`~pipeline.errors.PipelineError`) are turned into one
``error: ...`` line on stderr and their exit status here, in one place; ``--debug``
shows the traceback instead. Any other exception is a bug: exit 1 with the traceback.
A command line that does not parse (an unknown option, a value of the wrong type, a
missing ``-o``) is one ``error: ...`` line and exit 2 as well (:class:`_Group`).

Start-up is part of every command's time, so this module imports only typer, the
standard library and :mod:`pipeline.defaults`: each command imports its stage (and
with it numpy, pandas, scikit-learn) when it runs, after its inputs are found to exist,
and ``--help``, ``--version`` or a missing file cost a fraction of a second
(``tests/test_startup.py``).
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, ParamSpec, TypeVar, cast

import typer
from typer.core import TyperGroup

from pipeline._version import __version__
from pipeline.defaults import (
    DEFAULT_DEMOS,
    DEFAULT_EPSILON,
    DEFAULT_FOLDS,
    DEFAULT_GROUP_BY,
    DEFAULT_IGNORE,
    DEFAULT_MARGIN,
    DEFAULT_MIN_STD,
    DEFAULT_TARGET_MIN_STD,
    DEFAULT_TAU,
    DEFAULT_TOPIC,
    METHODS,
    Fitter,
    Method,
    OrderKey,
    RecordingFormat,
)
from pipeline.errors import InputError, PipelineError, UsageError

if TYPE_CHECKING:
    from typer._click.core import Context
    from typer._click.exceptions import UsageError as ClickUsageError

    from pipeline.model.occurrences import Repeat
    from pipeline.stages.evaluate import EvaluateResult
else:
    # click's UsageError, the base of every error in parsing a command line: typer >= 0.26
    # raises those of its own copy of click, older typer click's; BadParameter is one
    # of them either way.
    ClickUsageError = typer.BadParameter.__base__

__all__ = ["app", "main"]

DEBUG = "--debug"


class _Group(TyperGroup):
    """The app's command group: a command line that does not parse is one error line.

    typer would print click's usage error as a boxed panel of several lines; here it
    is one ``error: ...`` line and exit status 2, as every other error. ``--debug`` is
    the group's option, also taken after the command (``ttm-pipe fit ... --debug``).
    """

    def make_context(
        self,
        info_name: str | None,
        args: list[str],
        parent: Context | None = None,
        **extra: Any,  # noqa: ANN401 - click's own signature
    ) -> Context:
        """Parse the command line, ``--debug`` moved to the front; errors as one line."""
        with _one_line_usage_errors():
            return super().make_context(info_name, _debug_first(args), parent, **extra)

    def invoke(self, ctx: Context) -> Any:  # noqa: ANN401 - click's own signature
        """Run the command; the errors in parsing its own options as one line."""
        with _one_line_usage_errors():
            return super().invoke(ctx)


def _debug_first(args: list[str]) -> list[str]:
    """``args`` with ``--debug`` (before any ``--``) moved to the front, where the group takes it.

    A value of an option that reads ``--debug`` (``--title --debug``) would be taken
    for the flag too: no option of ttm-pipe has a use for such a value.
    """
    end = args.index("--") if "--" in args else len(args)
    if DEBUG not in args[:end]:
        return args
    return [DEBUG, *(a for a in args[:end] if a != DEBUG), *args[end:]]


@contextlib.contextmanager
def _one_line_usage_errors() -> Iterator[None]:
    """Print a usage error of click as one ``error:`` line with a hint; exit 2."""
    try:
        yield
    except ClickUsageError as err:
        if type(err).__name__ == "NoArgsIsHelpError":  # the help is already printed
            raise
        message = _as_ours(err.format_message())
        if err.ctx is not None:
            message += f" (see {err.ctx.command_path} --help)"
        _print_error(message)
        raise typer.Exit(err.exit_code) from None


def _as_ours(text: str) -> str:
    """A message of click as ours read: no capital after ``error:`` or the first colon.

    >>> _as_ours("Invalid value for '--tau': Input should be a valid number.")
    "invalid value for '--tau': input should be a valid number"
    """
    head, sep, tail = text.strip().rstrip(".").partition(": ")
    # "Value error, ": how pydantic, which converts typer's values, starts some reasons.
    return _lower_first(head) + sep + _lower_first(tail.removeprefix("Value error, "))


def _lower_first(text: str) -> str:
    """``"Missing option"`` -> ``"missing option"``; ``"MCAP ..."`` stays as it is."""
    if text[:1].isupper() and text[1:2].islower():
        return text[0].lower() + text[1:]
    return text


app = typer.Typer(
    name="ttm-pipe",
    cls=_Group,
    help="Learn temporal task models from recorded bimanual demonstrations.",
    rich_markup_mode="rich",
    no_args_is_help=True,
    pretty_exceptions_show_locals=False,
)

INTERRUPTED = 130
"""Exit status of a run stopped by Ctrl-C (128 + SIGINT, as shells report it)."""

# Options several commands take, declared once: the same flag, help and type wherever
# it appears. Those whose help names what the command runs are made by a function.
Ignore = Annotated[
    str, typer.Option(help="Labels to leave out, comma-separated (verbs or action ids).")
]
Epsilon = Annotated[float, typer.Option(help="Equality margin, seconds.")]
Tau = Annotated[float, typer.Option(help="Least degree of a candidate STTC.")]
MinStd = Annotated[float, typer.Option(help="Variance floor of the GMMs as a std, seconds.")]
GmmSeed = Annotated[int, typer.Option(help="Seed of the GMM initialisation.")]
MethodOption = Annotated[
    Method, typer.Option(help="apkm: fuzzy relations; symbolic: the crisp baseline.")
]
Methods = Annotated[str, typer.Option(help="Methods, comma-separated.")]
Topic = Annotated[str, typer.Option(help="Annotation topic in ROS and MCAP recordings.")]
Fps = Annotated[float, typer.Option(help="Frame rate of KIT Bimanual Actions label files.")]


def _output(help_text: str) -> Any:  # noqa: ANN401 - typer's OptionInfo
    """``--output``/``-o``: what the command writes."""
    return typer.Option("--output", "-o", help=help_text)


def _jobs(help_text: str, default: str) -> Any:  # noqa: ANN401 - typer's OptionInfo
    """``--jobs``/``-j``: worker processes; ``help_text`` says what each runs."""
    return typer.Option("--jobs", "-j", help=help_text, show_default=default)


def _scheduler(what: str) -> Any:  # noqa: ANN401 - typer's OptionInfo
    """``--scheduler``: run ``what`` on a Dask cluster instead of local processes."""
    return typer.Option(
        help=f"{what} on the Dask cluster of this scheduler, tcp://host:port "
        r"(needs ttm-pipe\[cluster]).",  # \[: not rich markup
        show_default=False,
    )


def _occurrences(
    help_text: str = "Learn repeated actions as their occurrences, as fit --occurrences does.",
) -> Any:  # noqa: ANN401 - typer's OptionInfo
    """``--occurrences``: learn an action repeated within a demonstration per occurrence."""
    return typer.Option("--occurrences", help=help_text)


P = ParamSpec("P")
R = TypeVar("R")


class _State:
    debug = False


def _handle_errors(command: Callable[P, R]) -> Callable[P, R]:
    """Report a PipelineError as one line (its traceback with --debug) and its exit status."""

    @functools.wraps(command)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        try:
            return command(*args, **kwargs)
        except PipelineError as err:
            if _State.debug:
                from pipeline.stages.progress import stderr

                stderr.print_exception()
            else:
                _print_error(str(err))
            raise typer.Exit(err.exit_code) from None

    return wrapper


def _print_error(text: str) -> None:
    """Print ``error: <text>`` on stderr as one line (``error:`` in red on a terminal).

    click's echo, not rich: printing one line must not cost rich's import.
    """
    typer.secho("error:", fg="red", bold=True, err=True, nl=False)
    typer.echo(f" {_one_line(text)}", err=True)


def _one_line(text: str) -> str:
    """Join the lines of a message: a library's reason (a YAML error) may span several."""
    return " ".join(line.strip() for line in text.splitlines() if line.strip())


def _say(text: str) -> None:
    """Print one status line on stderr, unwrapped, as it is."""
    typer.echo(text, err=True)


def _exist(*paths: Path, folders: bool = False) -> None:
    """Refuse a missing input before its stage is imported: a typo costs no start-up.

    The stage checks again (a Python caller passes through no command line); the
    message is the same.
    """
    for path in paths:
        if not path.exists():
            raise InputError(path, "no such file or directory" if folders else "no such file")


def _count(n: int, noun: str) -> str:
    """Return ``"1 record"`` or ``"3 records"``."""
    return f"{n} {noun}{'' if n == 1 else 's'}"


def _version(value: bool) -> None:
    if value:
        typer.echo(f"ttm-pipe {__version__}")
        raise typer.Exit


@app.callback()
def _main(
    debug: Annotated[
        bool,
        typer.Option(DEBUG, help="Show the traceback of an error (also after the command)."),
    ] = False,
    version: Annotated[  # noqa: ARG001 - handled by its callback
        bool,
        typer.Option("--version", callback=_version, is_eager=True, help="Show the version."),
    ] = False,
) -> None:
    """Learn temporal task models from recorded bimanual demonstrations."""
    _State.debug = debug


@app.command("extract")
@_handle_errors
def extract_command(
    sources: Annotated[
        list[Path],
        typer.Argument(
            help="Recordings or directories: MCAP, ROS 1/2 bags, CSV or KIT JSON labels.",
            show_default=False,
        ),
    ],
    output: Annotated[Path, _output("The keypoint table to write (.parquet).")],
    topic: Topic = DEFAULT_TOPIC,
    fps: Fps = 30.0,
    skip_invalid: Annotated[
        bool,
        typer.Option(
            "--skip-invalid",
            help="Leave bad records out and list them beside the output "
            "(-o kp.parquet: in kp.rejected.parquet).",
        ),
    ] = False,
) -> None:
    """Read annotated recordings into a keypoint table, one row per action observation."""
    _exist(*sources, folders=True)
    from pipeline.io.readers import describe_artefacts
    from pipeline.stages.extract import ExtractOptions, extract

    result = extract(
        sources,
        output,
        ExtractOptions(topic=topic, fps=fps, skip_invalid=skip_invalid),
        show_progress=True,
    )
    _say(
        f"extract: {_count(result.rows, 'observation')} of "
        f"{_count(result.demos, 'demonstration')} from "
        f"{_count(result.recordings, 'recording')} -> {result.output}"
    )
    if result.artefacts:
        _say(f"extract: left out {describe_artefacts(result.artefacts)}")
    for cut in result.truncated:
        _say(
            f"extract: {cut.path} is truncated at byte {cut.size}: recovered "
            f"{_count(cut.recovered, 'complete message')} before the cut"
        )
    if result.rejected_output is not None:
        _say(
            f"extract: skipped {_count(len(result.rejected), 'invalid record')} "
            f"-> {result.rejected_output}"
        )


@app.command("fit")
@_handle_errors
def fit_command(
    keypoints: Annotated[Path, typer.Argument(help="Keypoint table.", show_default=False)],
    output: Annotated[Path, _output("APKM file to write (.json).")],
    ignore: Ignore = ",".join(DEFAULT_IGNORE),
    min_std: MinStd = DEFAULT_MIN_STD,
    seed: GmmSeed = 0,
    fitter: Annotated[
        Fitter,
        typer.Option(help="batched: numpy EM over all sets at once; sklearn: the reference."),
    ] = "batched",
    jobs: Annotated[
        int | None, _jobs("Worker processes to fit in.", "all cores with --fitter sklearn, else 1")
    ] = None,
    scheduler: Annotated[str | None, _scheduler("Fit")] = None,
    occurrences: Annotated[
        bool,
        _occurrences(
            "Learn an action done more than once on a hand of a demonstration as its "
            'occurrences, "hold bowl #1", "hold bowl #2", ... by start time.'
        ),
    ] = False,
) -> None:
    """Fit the Action Pair Keypoint Model: a GMM per keypoint difference of every pair."""
    _exist(keypoints)
    from pipeline.stages.fit import FitOptions, fit

    labels = tuple(x.strip() for x in ignore.split(",") if x.strip())
    options = FitOptions(
        ignore=labels, min_std=min_std, seed=seed, fitter=fitter, occurrences=occurrences
    )
    result = fit(keypoints, output, options, jobs=jobs, scheduler=scheduler)
    _say(
        f"fit: {_count(result.pairs, 'action pair')} of {_count(result.actions, 'action')} "
        f"from {_count(result.demos, 'demonstration')} -> {result.output}"
    )
    if result.repeats:
        _say_repeats(result.repeats, learned=occurrences)


def _say_repeats(found: tuple[Repeat, ...], *, learned: bool) -> None:
    """One line on the actions that repeat within a demonstration, and what fit did."""
    more = ", ..." if len(found) > 3 else ""  # noqa: PLR2004 - a short list
    if learned:
        shown = ", ".join(f"{r.action} #1 .. #{r.most}" for r in found[:3])
        _say(f"fit: {_count(len(found), 'repeated action')} learned as occurrences: {shown}{more}")
        return
    shown = ", ".join(f"{r.action}, up to {r.most} times" for r in found[:3])
    repeat = "repeats" if len(found) == 1 else "repeat"
    _say(
        f"fit: note: {_count(len(found), 'action')} {repeat} within a demonstration "
        f"({shown}{more}); --occurrences learns each occurrence as an action of its own"
    )


@app.command("infer")
@_handle_errors
def infer_command(
    apkm: Annotated[Path, typer.Argument(help="APKM file (apkm.json).", show_default=False)],
    output: Annotated[Path, _output("Constraints file to write (.json).")],
    epsilon: Epsilon = DEFAULT_EPSILON,
    tau: Tau = DEFAULT_TAU,
    method: MethodOption = "apkm",
) -> None:
    """Infer contradiction-free STTCs, subtasks and SSTTCs from an APKM."""
    _exist(apkm)
    from pipeline.stages.infer import InferOptions, infer

    result = infer(apkm, output, InferOptions(epsilon=epsilon, tau=tau, method=method))
    model = result.model
    _say(
        f"infer: {_count(len(model.sttcs), 'STTC')} "
        f"({len(model.dropped)} dropped for consistency), "
        f"{_count(len(model.subtasks), 'subtask')}, {_count(len(model.ssttcs), 'SSTTC')} "
        f"-> {result.output}"
    )


@app.command("report")
@_handle_errors
def report_command(
    constraints: Annotated[
        Path, typer.Argument(help="Constraints file (constraints.json).", show_default=False)
    ],
    output: Annotated[Path, _output("Folder for the report.")],
    truth: Annotated[
        Path | None,
        typer.Option(help="Ground truth to score against (truth.json).", show_default=False),
    ] = None,
    pair: Annotated[
        list[str] | None,
        typer.Option(
            help='Action pair whose GMMs to draw, "a1,a2" (repeatable).', show_default=False
        ),
    ] = None,
    demos: Annotated[int, typer.Option(help="Demonstrations drawn as timelines.")] = 3,
) -> None:
    """Write an HTML report (and metrics.json) of learned constraints."""
    _exist(constraints, *([truth] if truth is not None else []))
    from pipeline.stages.report import report

    pairs = []
    for text in pair or ():
        a1, sep, a2 = text.partition(",")
        if not sep or not a1.strip() or not a2.strip():
            msg = f'--pair takes "a1,a2", got {text!r}'
            raise UsageError(msg)
        pairs.append((a1.strip(), a2.strip()))
    result = report(constraints, output, truth, pairs, demos)
    for note in result.notes:
        _say(f"report: note: {note}")
    if result.score is not None:
        score = result.score
        _say(
            f"report: precision {score.precision:.3f}, recall {score.recall:.3f} "
            f"(TP {score.tp}, FP {score.fp}, FN {score.fn}), "
            f"subtasks {'right' if score.subtasks_correct else 'wrong'}, "
            f"precedences {'right' if score.precedences_correct else 'wrong'}"
        )
    _say(f"report: {result.html}, {result.metrics}")


@app.command("plan")
@_handle_errors
def plan_command(
    constraints: Annotated[
        Path, typer.Argument(help="Constraints file (constraints.json).", show_default=False)
    ],
    output: Annotated[Path, _output("Plan file to write (.json).")],
    actions: Annotated[
        str | None,
        typer.Option(help='Actions to plan, "a,b,..." (default: all).', show_default=False),
    ] = None,
    order: Annotated[
        OrderKey,
        typer.Option(
            help="Order of a hand's actions where no constraint gives it: best (try every "
            "order of the subtasks), observed (subtasks by mean start), id."
        ),
    ] = "best",
    duration: Annotated[
        list[str] | None,
        typer.Option(
            help='Duration of an action, "ACTION=SECONDS" or "ACTION=LEAST:GREATEST" '
            "(repeatable; default: the observed range).",
            show_default=False,
        ),
    ] = None,
    hand: Annotated[
        list[str] | None,
        typer.Option(help='Hand of an action, "ACTION=left" (repeatable).', show_default=False),
    ] = None,
    margin: Annotated[
        float, typer.Option(help="Seconds by which strict relations clear the margin.")
    ] = DEFAULT_MARGIN,
    min_std: Annotated[
        float, typer.Option(help="Least std (s) of a target.")
    ] = DEFAULT_TARGET_MIN_STD,
    mcap: Annotated[
        Path | None,
        typer.Option(
            help="Also write the plan as ActionSegment messages (.mcap).", show_default=False
        ),
    ] = None,
    timeline: Annotated[
        Path | None,
        typer.Option(
            help="Also draw the plan, one row per hand (.png or .svg).", show_default=False
        ),
    ] = None,
    origin: Annotated[
        float, typer.Option(help="Start of the plan in the MCAP file, s since the epoch.")
    ] = 0.0,
) -> None:
    """Plan start and duration of each action on its hand, meeting the learned constraints."""
    _exist(constraints)
    from pipeline.model.plan import ssttcs_within_one_std
    from pipeline.stages.plan import PlanOptions, parse_actions, parse_durations, parse_hands, plan

    options = PlanOptions(
        actions=parse_actions(actions),
        order=order,
        margin=margin,
        min_std=min_std,
        durations=parse_durations(duration or ()),
        hands=parse_hands(hand or ()),
        origin=origin,
    )
    result = plan(constraints, output, options, mcap=mcap, timeline=timeline)
    p = result.plan
    within, ssttcs = ssttcs_within_one_std(p)
    written = ", ".join(str(f) for f in (result.output, result.mcap, result.timeline) if f)
    _say(
        f"plan: {_count(len(p.actions), 'action')} in {p.makespan:.2f} s, "
        f"{_count(len(p.sttcs), 'STTC')} held, {within} of {ssttcs} SSTTCs "
        f"within 1 std -> {written}"
    )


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

    chosen = [m.strip() for m in methods.split(",") if m.strip()]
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
        methods=cast(
            "tuple[Method, ...]", tuple(m.strip() for m in methods.split(",") if m.strip())
        ),
        seed=seed,
        tau=DEFAULT_TAU if tau is None else tau,
        epsilon=DEFAULT_EPSILON if epsilon is None else epsilon,
        min_std=DEFAULT_MIN_STD if min_std is None else min_std,
        ignore=tuple(x.strip() for x in ignore.split(",") if x.strip()),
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


def _say_evaluation(prefix: str, result: EvaluateResult, *, all_demos: bool) -> None:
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

    labels = tuple(x.strip() for x in ignore.split(",") if x.strip())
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


@app.command("synth")
@_handle_errors
def synth_command(
    spec: Annotated[Path, typer.Argument(help="Task spec (TOML).", show_default=False)],
    output: Annotated[Path, _output("Folder for recordings, spec and truth.json.")],
    demos: Annotated[
        int | None,
        typer.Option(help="Number of demonstrations [default: the spec's].", show_default=False),
    ] = None,
    seed: Annotated[int, typer.Option(help="Seed of every random draw.")] = 0,
    fmt: Annotated[
        RecordingFormat, typer.Option("--format", help="Recording format to write.")
    ] = "mcap",
    topic: Topic = DEFAULT_TOPIC,
) -> None:
    """Generate demonstrations of a task spec, with their ground truth (truth.json)."""
    _exist(spec)
    from pipeline.stages.synth import SynthOptions, synth

    result = synth(spec, output, SynthOptions(demos=demos, seed=seed, format=fmt, topic=topic))
    truth = result.truth_model
    _say(
        f"synth: {_count(result.demos, 'demonstration')} of {truth.task} "
        f"({_count(result.executions, 'valid execution')}) -> {result.recordings}"
    )
    specified = sum(c.kind == "specified" for c in truth.sttcs)
    hidden = sum(a.kind == "hidden" for a in truth.ambiguous)
    _say(
        f"synth: truth with {specified} specified and {len(truth.sttcs) - specified} entailed "
        f"STTCs, {_count(len(truth.ambiguous), 'ambiguous pair')}"
        f"{f' ({hidden} true ones the label noise hides)' if hidden else ''}, "
        f"{_count(len(truth.subtasks), 'subtask')}, "
        f"{_count(len(truth.subtask_precedences), 'subtask precedence')} -> {result.truth}"
    )


@app.command("timeline")
@_handle_errors
def timeline_command(
    keypoints: Annotated[Path, typer.Argument(help="Keypoint table.", show_default=False)],
    output: Annotated[Path, _output("Picture to write (.png, .svg or .pdf).")],
    demo: Annotated[
        list[str] | None,
        typer.Option("--demo", help="Demonstration to draw (repeatable).", show_default=False),
    ] = None,
    count: Annotated[
        int, typer.Option("--count", "-n", help="Without --demo: the first N demonstrations.")
    ] = 3,
    title: Annotated[str, typer.Option(help="Title of the figure.")] = "",
) -> None:
    """Draw a few demonstrations as timelines, one row per hand."""
    _exist(keypoints)
    from pipeline.stages.timeline import timeline

    drawn = timeline(keypoints, output, demo or (), count, title)
    _say(f"timeline: {_count(len(drawn), 'demonstration')} -> {output}")


@app.command("validate")
@_handle_errors
def validate_command(
    keypoints: Annotated[Path, typer.Argument(help="Keypoint table.", show_default=False)],
    output: Annotated[
        Path,
        typer.Option(
            "--output", "-o", help="Folder for validation.json, validation.png and report.html."
        ),
    ],
    folds: Annotated[int, typer.Option(help="Number of folds.")] = DEFAULT_FOLDS,
    group_by: Annotated[
        str | None,
        typer.Option(
            help="Regular expression on the demonstration id whose group 'group' (or first "
            "group) names its group, e.g. the subject: folds are whole groups.",
            show_default="each demonstration its own",
        ),
    ] = None,
    fractions: Annotated[
        str,
        typer.Option(
            help="Learning curve: shares of each fold's training demonstrations, "
            "comma-separated (1 is always among them)."
        ),
    ] = "0.25,0.5,0.75,1",
    method: MethodOption = "apkm",
    epsilon: Epsilon = DEFAULT_EPSILON,
    tau: Tau = DEFAULT_TAU,
    ignore: Ignore = ",".join(DEFAULT_IGNORE),
    min_std: MinStd = DEFAULT_MIN_STD,
    seed: GmmSeed = 0,
    fitter: Annotated[
        Fitter,
        typer.Option(help="batched: numpy EM over all sets at once; sklearn: the reference."),
    ] = "batched",
    occurrences: Annotated[bool, _occurrences()] = False,
) -> None:
    """Cross-validate the learned model on held-out demonstrations (no truth needed)."""
    _exist(keypoints)
    from pipeline.stages.validate import ValidateOptions, parse_fractions, validate

    options = ValidateOptions(
        folds=folds,
        group_by=group_by,
        fractions=parse_fractions(fractions),
        method=method,
        epsilon=epsilon,
        tau=tau,
        ignore=tuple(x.strip() for x in ignore.split(",") if x.strip()),
        min_std=min_std,
        seed=seed,
        fitter=fitter,
        occurrences=occurrences,
    )
    result = validate(keypoints, output, options)
    for line in result.lines():
        _say(line)


def main() -> None:
    """Entry point of the ``ttm-pipe`` console script."""
    app()
