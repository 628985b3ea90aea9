"""The commands of the learning pipeline: extract, fit, infer, report, plan.

Each parses its options and calls its stage, imported when the command runs.
"""

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from pipeline.cli.common import (
    ConstraintsArgument,
    Epsilon,
    FitterOption,
    Fps,
    GmmSeed,
    Ignore,
    KeypointsArgument,
    MethodOption,
    MinStd,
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
    DEFAULT_EPSILON,
    DEFAULT_IGNORE,
    DEFAULT_MARGIN,
    DEFAULT_MIN_STD,
    DEFAULT_TARGET_MIN_STD,
    DEFAULT_TAU,
    DEFAULT_TOPIC,
    OrderKey,
)
from pipeline.errors import UsageError

if TYPE_CHECKING:
    from pipeline.model.occurrences import Repeat

__all__: list[str] = []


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
    keypoints: KeypointsArgument,
    output: Annotated[Path, _output("APKM file to write (.json).")],
    ignore: Ignore = ",".join(DEFAULT_IGNORE),
    min_std: MinStd = DEFAULT_MIN_STD,
    seed: GmmSeed = 0,
    fitter: FitterOption = "batched",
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

    labels = _items(ignore)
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


def _say_repeats(found: "tuple[Repeat, ...]", *, learned: bool) -> None:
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
    constraints: ConstraintsArgument,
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
    constraints: ConstraintsArgument,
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
    from pipeline.model.planning.plan import ssttcs_within_one_std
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
