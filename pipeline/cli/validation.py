"""The command that cross-validates a model without a truth: validate.

It parses its options and calls its stage, imported when the command runs.
"""

from pathlib import Path
from typing import Annotated

import typer

from pipeline.cli.common import (
    Epsilon,
    FitterOption,
    GmmSeed,
    Ignore,
    KeypointsArgument,
    MethodOption,
    MinStd,
    Tau,
    _exist,
    _handle_errors,
    _items,
    _occurrences,
    _say,
    app,
)
from pipeline.defaults import (
    DEFAULT_EPSILON,
    DEFAULT_FOLDS,
    DEFAULT_IGNORE,
    DEFAULT_MIN_STD,
    DEFAULT_TAU,
)

__all__: list[str] = []


@app.command("validate")
@_handle_errors
def validate_command(
    keypoints: KeypointsArgument,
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
    fitter: FitterOption = "batched",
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
        ignore=_items(ignore),
        min_std=min_std,
        seed=seed,
        fitter=fitter,
        occurrences=occurrences,
    )
    result = validate(keypoints, output, options)
    for line in result.lines():
        _say(line)
