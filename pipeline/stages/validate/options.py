"""The options of the validate stage: folds, groups, the learning curve, the learning.

:class:`ValidateOptions` holds every parameter ``validation.json`` records: how the
demonstrations are split (``folds``, ``group_by``), the shares of the learning curve
(``fractions``; :func:`parse_fractions` reads ``--fractions``), and how each fold's
model is learned, as ``ttm-pipe fit`` and ``ttm-pipe infer`` take the parameters.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from pipeline.errors import UsageError
from pipeline.model.constraints.inference import DEFAULT_TAU
from pipeline.model.constraints.task import Method
from pipeline.model.evaluation.validation import DEFAULT_FOLDS, DEFAULT_FRACTIONS
from pipeline.model.relations.fuzzy import DEFAULT_EPSILON
from pipeline.stages.checks import Check, learning_checks, raise_first
from pipeline.stages.fitting import FITTERS, FitOptions, fit_parameters

__all__ = ["ValidateOptions", "parse_fractions"]


@dataclass(frozen=True, slots=True)
class ValidateOptions(FitOptions):
    """Parameters of the validate stage (all recorded in ``validation.json``).

    The fit's parameters are those of :class:`~pipeline.stages.fitting.FitOptions`,
    keyword-only, after the validation's own.

    Attributes:
        folds: Number of folds k.
        group_by: Regular expression on the demonstration id giving its group
            (:func:`~pipeline.model.evaluation.validation.groups_of`); ``None``: one group per
            demonstration.
        fractions: Shares of each fold's training demonstrations the learning curve
            learns from; all of them (1) is always among them.
        method: ``apkm`` or ``symbolic``, as ``ttm-pipe infer --method``.
        epsilon, tau: As ``ttm-pipe infer`` takes them.
        ignore, min_std, max_components, seed, fitter: As ``ttm-pipe fit`` takes them.
        occurrences: Learn and check repeated actions as their occurrences, as
            ``ttm-pipe fit --occurrences``: numbered once over the whole table, so that
            the held-out demonstrations name them as the training ones do.
    """

    folds: int = DEFAULT_FOLDS
    group_by: str | None = None
    fractions: tuple[float, ...] = DEFAULT_FRACTIONS
    method: Method = "apkm"
    epsilon: float = DEFAULT_EPSILON
    tau: float = DEFAULT_TAU

    def check(self) -> None:
        """Raise :class:`UsageError` for an option out of range."""
        raise_first(
            [
                Check(self.folds < 2, "folds", f"must be at least 2, got {self.folds}"),  # noqa: PLR2004
                *learning_checks(
                    tau=self.tau,
                    epsilon=self.epsilon,
                    min_std=self.min_std,
                    max_components=self.max_components,
                    seed=self.seed,
                    method=self.method,
                    fitter=self.fitter,
                    fitters=FITTERS,
                ),
                Check(
                    not self.fractions or not all(0 < f <= 1 for f in self.fractions),
                    "fractions",
                    f"must lie in (0, 1], got {list(self.fractions)}",
                ),
            ]
        )
        if self.group_by is not None:
            try:
                re.compile(self.group_by)
            except re.error as err:
                msg = f"group_by {self.group_by!r} is not a regular expression: {err}"
                raise UsageError(msg, option="group_by") from err

    def curve(self) -> tuple[float, ...]:
        """The shares of the learning curve, ascending, each once, 1 among them."""
        return tuple(sorted({*self.fractions, 1.0}))

    def fit_options(self) -> FitOptions:
        """The options of the fit of each fold: these, but for ``occurrences``.

        The occurrences are numbered once over the whole table, before the folds are
        fitted (:func:`~pipeline.stages.validate.folds.validate_table`).
        """
        return FitOptions(**(fit_parameters(self) | {"occurrences": False}))

    def parameters(self) -> dict[str, Any]:
        """The parameters as ``validation.json`` records them."""
        return {
            "folds": self.folds,
            "group_by": self.group_by,
            "fractions": list(self.curve()),
            "method": self.method,
            "epsilon": self.epsilon,
            "tau": self.tau,
            "min_std": self.min_std,
            "max_components": self.max_components,
            "seed": self.seed,
            "fitter": self.fitter,
            "ignore": sorted(set(self.ignore)),
            "occurrences": self.occurrences,
        }


def parse_fractions(text: str) -> tuple[float, ...]:
    """Parse ``--fractions``: shares in (0, 1], comma-separated.

    >>> parse_fractions("0.25, 0.5,1")
    (0.25, 0.5, 1.0)

    Raises:
        UsageError: An item is no number.
    """
    try:
        return tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError as err:
        msg = f"--fractions takes numbers in (0, 1], comma-separated, got {text!r}"
        raise UsageError(msg) from err
