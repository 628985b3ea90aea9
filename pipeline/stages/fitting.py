"""Fitting an APKM in memory: the fit stage's step, which validate and the API share.

:func:`fit_table` fits the APKM of a keypoint DataFrame (the Python API's
:func:`pipeline.learn`, each fold of ``ttm-pipe validate``); the fit stage
(:mod:`pipeline.stages.fit`) reads its table as
:class:`~pipeline.io.observations.Observations` instead, without pandas, and both end
in :func:`fit_columns`. :class:`FitOptions` are the fit's parameters and
:data:`FITTERS` the GMM fitters it may use.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

from pipeline.defaults import DEFAULT_IGNORE, Fitter
from pipeline.errors import InputError
from pipeline.io.observations import Observations
from pipeline.model.apkm import APKM, FitParameters, Mapper, fit_apkm
from pipeline.model.mixture import DEFAULT_MIN_STD, BatchFitter, MixtureConfig, fit_each
from pipeline.model.mixture.batched import fit_mixtures
from pipeline.stages.checks import learning_checks, raise_first
from pipeline.stages.observations import (
    check_column_limits,
    column_resolution,
    column_seconds,
    kept_columns,
    numbered_columns,
)
from pipeline.stages.parallel import default_jobs, parallel_map

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "DEFAULT_IGNORE",
    "FITTERS",
    "FitOptions",
    "Fitter",
    "default_fit_jobs",
    "fit_columns",
    "fit_parameters",
    "fit_table",
]

FITTERS: Final[dict[str, BatchFitter]] = {"sklearn": fit_each, "batched": fit_mixtures}


@dataclass(frozen=True, slots=True, kw_only=True)
class FitOptions:
    """Parameters of the fit stage, keyword-only.

    The options of a stage that fits as part of its work extend these (the validate
    stage's, :class:`~pipeline.stages.validate.options.ValidateOptions`), so that the
    fit's parameters and their defaults are declared once, here.

    Attributes:
        ignore: Labels left out: an observation is dropped when its verb or its action
            id is listed.
        min_std: Variance floor of the GMMs as a standard deviation, seconds.
        max_components: Largest number of GMM components tried.
        seed: Seed of the GMM initialisation (scikit-learn's k-means).
        fitter: ``batched`` (numpy EM over all sets at once,
            :mod:`pipeline.model.mixture.batched`, the default) or ``sklearn`` (the
            reference).
        occurrences: Learn an action that occurs more than once on a hand of a
            demonstration as its occurrences, ``action #1``, ``action #2``, ...
            (:mod:`pipeline.model.occurrences`).

    How the fit is run (``jobs``, ``scheduler``) is no parameter of the model: it is an
    argument of :func:`~pipeline.stages.fit.fit` and :func:`fit_table`, and is not
    recorded in ``apkm.json``.
    """

    ignore: tuple[str, ...] = DEFAULT_IGNORE
    min_std: float = DEFAULT_MIN_STD
    max_components: int = 10
    seed: int = 0
    fitter: Fitter = "batched"
    occurrences: bool = False

    def mixture_config(self) -> MixtureConfig:
        """The GMM parameters these options give."""
        return MixtureConfig(
            max_components=self.max_components, min_std=self.min_std, seed=self.seed
        )

    def check(self) -> None:
        """Raise :class:`UsageError` for an option out of range."""
        raise_first(
            learning_checks(
                min_std=self.min_std,
                seed=self.seed,
                fitter=self.fitter,
                fitters=FITTERS,
                max_components=self.max_components,
            )
        )


def fit_parameters(options: FitOptions) -> dict[str, Any]:
    """The fit's parameters of ``options``, by name: the fields of :class:`FitOptions`.

    What options that extend :class:`FitOptions` give the fit they run, and what they
    take from the options of a fit: one list of the fit's parameters, not one for each.
    """
    return {f.name: getattr(options, f.name) for f in fields(FitOptions)}


def fit_table(  # noqa: PLR0913 - keyword-only execution settings
    table: pd.DataFrame,
    options: FitOptions | None = None,
    on_pair: Callable[[], None] | None = None,
    source: Path | str = "<DataFrame>",
    *,
    jobs: int | None = None,
    scheduler: str | None = None,
) -> APKM:
    """Fit the APKM of a keypoint table (columns of ``schemas/keypoints.schema.json``).

    Times are taken from each demonstration's first start
    (:func:`~pipeline.stages.observations.observation_columns`). The pairs are fitted in
    ``jobs`` worker processes (default: see :func:`default_fit_jobs`), or on the Dask
    scheduler at ``scheduler``; the result is the same either way.

    With ``options.occurrences`` the table's repeated actions are learned as their
    occurrences (:func:`~pipeline.stages.observations.learning_observations`), and the
    APKM's parameters say so.

    Raises:
        InputError: Fewer than two actions are left to pair, or an occurrence's id is
            already the label of another action (naming ``source``).
        UsageError: An option is out of range, or the scheduler cannot be reached.
    """
    options = options or FitOptions()
    options.check()
    mapper = parallel_map(default_fit_jobs(options) if jobs is None else jobs, scheduler)
    kept = kept_columns(Observations.of_frame(table), options.ignore)
    if options.occurrences:
        kept = numbered_columns(kept, source)
    return fit_columns(kept, options, on_pair, source, mapper)


def default_fit_jobs(options: FitOptions) -> int:
    """Worker processes a fit uses unless told: every core for scikit-learn, else 1.

    The batched fitter's EM takes under a second for the motor benchmark's 190 pairs,
    less than a spawned worker takes to import the package (about 2 s), so more
    processes only slow it down; scikit-learn's loop takes tens of seconds.
    """
    return default_jobs() if options.fitter == "sklearn" else 1


def fit_columns(
    kept: Observations,
    options: FitOptions,
    on_pair: Callable[[], None] | None,
    source: Path | str,
    mapper: Mapper,
) -> APKM:
    """Fit the APKM of observations kept (and numbered) already: the fit's own step.

    :func:`fit_table` and the fit stage (:func:`~pipeline.stages.fit.fit`) both end
    here; ``mapper`` runs the fits of the pairs
    (:func:`~pipeline.stages.parallel.parallel_map`).

    Raises:
        InputError: Too many actions or observation pairs, or fewer than two actions
            left to pair (naming ``source``).
        UsageError: An option is out of range.
    """
    options.check()
    check_column_limits(kept.demo, kept.action, source)
    actions = len(kept.action.names)
    if actions < 2:  # noqa: PLR2004 - a pair needs two actions
        msg = (
            f"{actions} action(s) left after ignoring {', '.join(options.ignore) or 'none'}; "
            "the APKM needs at least two"
        )
        raise InputError(source, msg)
    apkm = fit_apkm(
        kept.demo.strings(),
        kept.action.strings(),
        *column_seconds(kept.demo, kept.start_ns, kept.end_ns),
        config=options.mixture_config(),
        fitter=FITTERS[options.fitter],
        on_pair=on_pair,
        map=mapper,
        hand=kept.hand.strings(),
    )
    parameters = FitParameters(
        mixture=options.mixture_config(),
        ignore=tuple(options.ignore),
        fitter=options.fitter,
        resolution=column_resolution(kept.demo, kept.start_ns, kept.end_ns),
        occurrences=options.occurrences,
    )
    return APKM(apkm.actions, apkm.pairs, apkm.durations, parameters)
