"""The fold loop of the validate stage: each fold's model, checked on its held-out demos.

:func:`validate_table` splits the demonstrations of a keypoint table into folds (by
demonstration or by group), learns each fold's model on the other folds with the fit
and infer stages' own code (:func:`~pipeline.stages.fitting.fit_table`,
:func:`~pipeline.model.constraints.inference.infer_constraints`), at each share of the
learning curve, and checks its STTCs and SSTTCs on each held-out demonstration
(:mod:`pipeline.model.evaluation.validation`). Nothing is read or written here.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pandas as pd

from pipeline.errors import InputError
from pipeline.model.constraints.inference import infer_constraints
from pipeline.model.evaluation.learning import prepare
from pipeline.model.evaluation.validation import (
    CurvePoint,
    FoldResult,
    Validation,
    assign_folds,
    check_model,
    groups_of,
    summarise,
    training_subset,
)
from pipeline.stages.fitting import fit_table
from pipeline.stages.observations import (
    check_fit_limits,
    learning_observations,
    observation_columns,
)
from pipeline.stages.validate.options import ValidateOptions

__all__ = ["validate_table"]


def _groups(demos: list[str], options: ValidateOptions, source: Path | str) -> dict[str, str]:
    try:
        groups = groups_of(demos, options.group_by)
    except ValueError as err:
        msg = f"--group-by {options.group_by!r}: {err}"
        raise InputError(source, msg) from err
    found = len(set(groups.values()))
    if found < options.folds:
        what = "group" if options.group_by is not None else "demonstration"
        what = f"{what}{'' if found == 1 else 's'}"
        what += " (--group-by)" if options.group_by is not None else ""
        ignored = ", ".join(options.ignore) or "none"
        msg = (
            f"{found} {what} (ignoring {ignored}), fewer than the {options.folds} folds: "
            "pass a smaller --folds"
        )
        raise InputError(source, msg)
    return groups


def validate_table(
    table: pd.DataFrame,
    options: ValidateOptions | None = None,
    source: Path | str = "<DataFrame>",
    *,
    on_fit: Callable[[], None] | None = None,
    jobs: int | None = None,
) -> Validation:
    """Cross-validate the model of a keypoint table (columns of the keypoint schema).

    Each fold's model is learned by :func:`~pipeline.stages.fitting.fit_table` (``jobs`` as
    there) and :func:`~pipeline.model.constraints.inference.infer_constraints`, at each share of
    :meth:`ValidateOptions.curve`; ``on_fit`` is called after each.

    Raises:
        InputError: Fewer demonstrations (or groups) than folds, a demonstration that
            ``group_by`` does not match, or a training set with fewer than two actions
            (naming ``source``).
        UsageError: An option is out of range.
    """
    options = options or ValidateOptions()
    options.check()
    # Numbered over the whole table (fit_table below then finds no repeat to number).
    kept = learning_observations(
        table, options.ignore, occurrences=options.occurrences, source=source
    )
    check_fit_limits(kept, source)
    prepared = prepare(*observation_columns(kept))
    groups = _groups(list(prepared.demos), options, source)
    try:
        folds = assign_folds(groups, options.folds)
    except ValueError as err:  # not reached: _groups checked the count
        raise InputError(source, str(err)) from err
    index = {d: i for i, d in enumerate(prepared.demos)}
    demo_ids = kept["demo_id"].astype(str)
    curve = []
    for fraction in options.curve():
        results = []
        for f, held_out in enumerate(folds):
            others = [d for d in prepared.demos if d not in held_out]  # whole groups
            training = training_subset(others, fraction, f)
            apkm = fit_table(
                kept[demo_ids.isin(training)], options.fit_options(), source=source, jobs=jobs
            )
            model = infer_constraints(
                apkm, epsilon=options.epsilon, tau=options.tau, method=options.method
            )
            checks = {d: check_model(model, apkm, prepared.blocks[index[d]], d) for d in held_out}
            results.append(FoldResult.of(f, len(training), model, checks))
            if on_fit is not None:
                on_fit()
        curve.append(CurvePoint(fraction, summarise(results)))
    return Validation(folds, groups, tuple(curve))
