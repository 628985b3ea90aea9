"""The commands that make and draw demonstrations: synth, timeline.

Each parses its options and calls its stage, imported when the command runs.
"""

from pathlib import Path
from typing import Annotated

import typer

from pipeline.cli.common import (
    KeypointsArgument,
    Topic,
    _count,
    _exist,
    _handle_errors,
    _output,
    _say,
    app,
)
from pipeline.defaults import (
    DEFAULT_TOPIC,
    RecordingFormat,
)

__all__: list[str] = []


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
    keypoints: KeypointsArgument,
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
