"""The checks of the options several stages take, written once.

A stage checks its options when it runs, whoever calls it, and names a parameter as the
Python API has it: ``pipeline.learn(keypoints, tau=1.5)`` says ``tau must lie in
[0, 1], got 1.5``. The error records the parameter (:class:`~pipeline.errors.UsageError`
``option``), and the command line shows the same message with its flag, ``--tau must
lie in [0, 1], got 1.5``.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple

from pipeline.defaults import METHODS
from pipeline.errors import UsageError

__all__ = ["Check", "learning_checks", "raise_first"]


class Check(NamedTuple):
    """One check of one parameter."""

    wrong: bool
    parameter: str
    text: str
    """What is wrong, after the parameter's name."""
    flag: bool = True
    """Whether the command line has the parameter as a flag (to name it by)."""


def raise_first(checks: Iterable[Check]) -> None:
    """Raise the :class:`UsageError` of the first check that is wrong, if any.

    >>> raise_first([Check(False, "tau", "is fine"), Check(True, "seed", "must be >= 0")])
    Traceback (most recent call last):
    pipeline.errors.UsageError: seed must be >= 0
    """
    for wrong, parameter, text, flag in checks:
        if wrong:
            msg = f"{parameter} {text}"
            raise UsageError(msg, option=parameter if flag else None)


def learning_checks(  # noqa: PLR0913 - each a parameter a stage may take, all optional
    *,
    tau: float | None = None,
    epsilon: float | None = None,
    min_std: float | None = None,
    seed: int | None = None,
    method: str | None = None,
    fitter: str | None = None,
    fitters: Iterable[str] = (),
    max_components: int | None = None,
) -> list[Check]:
    """The checks of those of the shared parameters given (``None``: not taken).

    ``fitters`` are the names ``fitter`` may take.
    """
    checks: list[Check] = []
    if tau is not None:
        checks.append(Check(not 0 <= tau <= 1, "tau", f"must lie in [0, 1], got {tau}"))
    if epsilon is not None:
        checks.append(Check(not epsilon >= 0, "epsilon", f"must be >= 0, got {epsilon}"))
    if min_std is not None:
        checks.append(Check(not min_std > 0, "min_std", f"must be positive, got {min_std}"))
    if max_components is not None:  # the API's only: no flag sets it
        text = f"must be at least 1, got {max_components}"
        checks.append(Check(max_components < 1, "max_components", text, flag=False))
    if seed is not None:
        checks.append(Check(seed < 0, "seed", f"must be >= 0, got {seed}"))
    if method is not None:
        choices = " or ".join(METHODS)
        text = f"must be {choices}, got {method!r}"
        checks.append(Check(method not in METHODS, "method", text))
    if fitter is not None:
        known = tuple(fitters)
        text = f"must be one of {', '.join(known)}, got {fitter!r}"
        checks.append(Check(fitter not in known, "fitter", text))
    return checks
