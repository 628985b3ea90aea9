"""The fit stage: ``keypoints.parquet`` in, ``apkm.json`` out.

:func:`fit_table` is the in-memory step (a keypoint DataFrame in, an APKM out) of the
Python API (:func:`pipeline.learn`); :func:`fit` reads the table as
:class:`~pipeline.io.observations.Observations` instead, without pandas, and both learn
on those. :func:`learning_observations` is the table a model learns from (the kept
rows, with repeated actions numbered by occurrence when asked), for every other stage
that learns, as a DataFrame.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Final

import numpy as np
from numpy.typing import NDArray

from pipeline.defaults import DEFAULT_IGNORE, Fitter
from pipeline.errors import InputError
from pipeline.io.apkm import write_apkm
from pipeline.io.inputs import input_ref
from pipeline.io.keypoints import INT64_MAX, read_observations
from pipeline.io.observations import Coded, Observations
from pipeline.limits import MAX_ACTIONS, MAX_SAMPLES_PER_PAIR, MAX_TOTAL_SAMPLES
from pipeline.model.apkm import APKM, Mapper, fit_apkm, pair_count
from pipeline.model.mixture import DEFAULT_MIN_STD, BatchFitter, MixtureConfig, fit_each
from pipeline.model.mixture.batched import fit_mixtures
from pipeline.model.occurrences import NameClashError, Repeat, occurrence_ids, repeats
from pipeline.model.timebase import NS_PER_S, label_resolution
from pipeline.stages.checks import learning_checks, raise_first
from pipeline.stages.parallel import default_jobs, parallel_map
from pipeline.stages.progress import progress_bar

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "DEFAULT_IGNORE",
    "FITTERS",
    "FitOptions",
    "FitResult",
    "Fitter",
    "apply_occurrences",
    "default_fit_jobs",
    "fit",
    "fit_table",
    "kept_observations",
    "learning_observations",
    "observation_columns",
    "table_repeats",
]

FITTERS: Final[dict[str, BatchFitter]] = {"sklearn": fit_each, "batched": fit_mixtures}


@dataclass(frozen=True, slots=True)
class FitOptions:
    """Parameters of the fit stage.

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
    argument of :func:`fit` and :func:`fit_table`, and is not recorded in ``apkm.json``.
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


@dataclass(frozen=True, slots=True)
class FitResult:
    """What a fit run wrote.

    ``repeats`` are the actions (as labelled, the ignored ones left out) that occur more
    than once on a hand of a demonstration, with or without ``occurrences``.
    """

    output: Path
    actions: int
    pairs: int
    demos: int
    repeats: tuple[Repeat, ...] = ()


def _check(options: FitOptions) -> None:
    raise_first(
        learning_checks(
            min_std=options.min_std,
            fitter=options.fitter,
            fitters=FITTERS,
            max_components=options.max_components,
        )
    )


def kept_observations(table: pd.DataFrame, ignore: Sequence[str]) -> pd.DataFrame:
    """The rows of a keypoint table whose verb and action id are both outside ``ignore``."""
    ignored = set(ignore)
    return table[~(table["verb"].isin(ignored) | table["action"].isin(ignored))]


def table_repeats(table: pd.DataFrame) -> tuple[Repeat, ...]:
    """The actions of a keypoint table that occur more than once on a hand of a demo."""
    return repeats(*(table[c].astype(str).tolist() for c in ("demo_id", "hand", "action")))


def apply_occurrences(
    table: pd.DataFrame,
    source: Path | str = "<DataFrame>",
    repeated: Collection[str] | None = None,
) -> pd.DataFrame:
    """A copy of a keypoint table whose repeated actions are numbered by occurrence.

    The ``action`` of every observation of an action that occurs more than once on a
    hand of some demonstration (or of each action of ``repeated``) becomes
    ``action #k``, its rank by start time among that action's observations on its hand
    in its demonstration (:func:`~pipeline.model.occurrences.occurrence_ids`); every
    other column and row stays as it is. The copy no longer has ``action == verb
    object``, so it is a table to learn from, not one to write as ``keypoints.parquet``.

    Raises:
        InputError: An occurrence's id is already the label of another action (naming
            ``source``).
    """
    demo, hand, action = (table[c].astype(str).tolist() for c in ("demo_id", "hand", "action"))
    try:
        ids = occurrence_ids(
            demo,
            hand,
            action,
            table["start_ns"].to_numpy(np.int64).tolist(),
            table["end_ns"].to_numpy(np.int64).tolist(),
            repeated=repeated,
        )
    except NameClashError as err:
        raise InputError(source, str(err)) from err
    import pandas as pd  # noqa: PLC0415 - loaded with the table; fit runs without it

    numbered = table.copy()
    numbered["action"] = pd.Series(ids, index=table.index, dtype=object)
    return numbered


def learning_observations(
    table: pd.DataFrame,
    ignore: Sequence[str],
    *,
    occurrences: bool = False,
    source: Path | str = "<DataFrame>",
) -> pd.DataFrame:
    """The rows and action ids a model learns from: the kept rows, numbered if asked.

    :func:`kept_observations`, then with ``occurrences`` :func:`apply_occurrences`: what
    ``fit`` and ``evaluate`` learn from.

    Raises:
        InputError: An occurrence's id is already the label of another action.
    """
    kept = kept_observations(table, ignore)
    return apply_occurrences(kept, source) if occurrences else kept


def check_fit_limits(table: pd.DataFrame, source: Path | str) -> None:
    """Refuse a table whose APKM would exceed :mod:`pipeline.limits`, before fitting it.

    The observation pairs of (a1, a2) number sum over demonstrations of n1 * n2, the
    (a1, a2) entry of C^T C for the demonstrations-by-actions count matrix C: counted
    without forming a single difference.

    Raises:
        InputError: Too many actions, or too many observation pairs (naming ``source``).
    """
    _check_limits(Coded.of_series(table["demo_id"]), Coded.of_series(table["action"]), source)


def _check_limits(demo: Coded, action: Coded, source: Path | str) -> None:
    """:func:`check_fit_limits` of the demo and action columns."""
    if len(action.names) > MAX_ACTIONS:
        msg = f"{len(action.names)} actions to pair; the fit takes at most {MAX_ACTIONS}"
        raise InputError(source, msg)
    cells = demo.codes.astype(np.int64) * len(action.names) + action.codes
    c = np.bincount(cells, minlength=len(demo.names) * len(action.names))
    c = c.reshape(len(demo.names), len(action.names)).astype(np.int64)
    pairs = np.triu(c.T @ c, k=1)
    if pairs.size and (most := int(pairs.max())) > MAX_SAMPLES_PER_PAIR:
        i, j = np.unravel_index(int(pairs.argmax()), pairs.shape)
        a1, a2 = action.names[int(i)], action.names[int(j)]
        msg = (
            f"({a1!r}, {a2!r}) have {most} observation pairs; the fit takes at most "
            f"{MAX_SAMPLES_PER_PAIR} per action pair (an action labelled very often?)"
        )
        raise InputError(source, msg)
    if (total := int(pairs.sum())) > MAX_TOTAL_SAMPLES:
        msg = f"{total} observation pairs in all; the fit takes at most {MAX_TOTAL_SAMPLES}"
        raise InputError(source, msg)


def resolution_of(table: pd.DataFrame) -> float:
    """The frame period (s) of the labels of a keypoint table, 0 when on no frame grid.

    Times are taken from each demonstration's first start, as the model sees them
    (:func:`~pipeline.model.timebase.label_resolution`).
    """
    demo, start, end = _times_of(table)
    return _resolution(demo, start, end)


def _resolution(demo: Coded, start_ns: NDArray[np.int64], end_ns: NDArray[np.int64]) -> float:
    """:func:`resolution_of` of the demo, start and end columns."""
    origin = _demo_origins(demo, start_ns)
    return label_resolution(np.concatenate([start_ns - origin, end_ns - origin]))


def _times_of(table: pd.DataFrame) -> tuple[Coded, NDArray[np.int64], NDArray[np.int64]]:
    """The demo column of a keypoint DataFrame, coded, and its start and end (ns)."""
    start, end = (table[c].to_numpy(np.int64) for c in ("start_ns", "end_ns"))
    return Coded.of_series(table["demo_id"]), start, end


def _demo_origins(demo: Coded, start_ns: NDArray[np.int64]) -> NDArray[np.int64]:
    """The first start (ns) of each row's demonstration."""
    first = np.full(len(demo.names), INT64_MAX, dtype=np.int64)
    np.minimum.at(first, demo.codes, start_ns)
    return first[demo.codes]


def _seconds(
    demo: Coded, start_ns: NDArray[np.int64], end_ns: NDArray[np.int64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Starts and ends (s) from each demonstration's first start, exact to the ns first."""
    origin = _demo_origins(demo, start_ns)
    start = ((start_ns - origin) / NS_PER_S).astype(np.float64)
    end = ((end_ns - origin) / NS_PER_S).astype(np.float64)
    return start, end


def observation_columns(
    table: pd.DataFrame,
) -> tuple[list[str], list[str], NDArray[np.float64], NDArray[np.float64]]:
    """Demo ids, action ids, starts and ends (s) of a keypoint table's rows, for the model.

    Times are taken from each demonstration's first start, in integer nanoseconds,
    before they become float seconds: epoch nanoseconds (about 1.8e18) do not fit a
    float exactly, their differences within a demonstration do.

    Returns:
        The columns of :func:`~pipeline.model.differences.keypoint_differences`: ``(n,)`` each,
        times in seconds.
    """
    demo, start_ns, end_ns = _times_of(table)
    start, end = _seconds(demo, start_ns, end_ns)
    return table["demo_id"].astype(str).tolist(), table["action"].astype(str).tolist(), start, end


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

    Times are taken from each demonstration's first start (:func:`observation_columns`).
    The pairs are fitted in ``jobs`` worker processes (default: see :func:`default_fit_jobs`),
    or on the Dask scheduler at ``scheduler``; the result is the same either way.

    With ``options.occurrences`` the table's repeated actions are learned as their
    occurrences (:func:`learning_observations`), and the APKM's parameters say so.

    Raises:
        InputError: Fewer than two actions are left to pair, or an occurrence's id is
            already the label of another action (naming ``source``).
        UsageError: An option is out of range, or the scheduler cannot be reached.
    """
    options = options or FitOptions()
    _check(options)
    mapper = parallel_map(default_fit_jobs(options) if jobs is None else jobs, scheduler)
    kept = _kept(Observations.of_frame(table), options.ignore)
    if options.occurrences:
        kept = _numbered(kept, source)
    return _fit_table(kept, options, on_pair, source, mapper)


def default_fit_jobs(options: FitOptions) -> int:
    """Worker processes a fit uses unless told: every core for scikit-learn, else 1.

    The batched fitter's EM takes under a second for the motor benchmark's 190 pairs,
    less than a spawned worker takes to import the package (about 2 s), so more
    processes only slow it down; scikit-learn's loop takes tens of seconds.
    """
    return default_jobs() if options.fitter == "sklearn" else 1


def _kept(table: Observations, ignore: Sequence[str]) -> Observations:
    """:func:`kept_observations` of observations."""
    ignored = set(ignore)
    verb = np.isin(table.verb.codes, [i for i, v in enumerate(table.verb.names) if v in ignored])
    action = [i for i, a in enumerate(table.action.names) if a in ignored]
    return table.take(~(verb | np.isin(table.action.codes, action)))


def _repeats(table: Observations) -> tuple[Repeat, ...]:
    """:func:`table_repeats` of observations."""
    return repeats(table.demo.strings(), table.hand.strings(), table.action.strings())


def _numbered(
    table: Observations, source: Path | str, repeated: Collection[str] | None = None
) -> Observations:
    """:func:`apply_occurrences` of observations.

    Raises:
        InputError: An occurrence's id is already the label of another action.
    """
    try:
        ids = occurrence_ids(
            table.demo.strings(),
            table.hand.strings(),
            table.action.strings(),
            table.start_ns.tolist(),
            table.end_ns.tolist(),
            repeated=repeated,
        )
    except NameClashError as err:
        raise InputError(source, str(err)) from err
    return table.with_actions(Coded.of_strings(ids))


def _fit_table(
    kept: Observations,
    options: FitOptions,
    on_pair: Callable[[], None] | None,
    source: Path | str,
    mapper: Mapper,
) -> APKM:
    _check(options)
    _check_limits(kept.demo, kept.action, source)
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
        *_seconds(kept.demo, kept.start_ns, kept.end_ns),
        config=options.mixture_config(),
        fitter=FITTERS[options.fitter],
        on_pair=on_pair,
        map=mapper,
        hand=kept.hand.strings(),
    )
    parameters = {
        "mixture": options.mixture_config(),
        "ignore": list(options.ignore),
        "fitter": options.fitter,
        "resolution": _resolution(kept.demo, kept.start_ns, kept.end_ns),
    }
    if options.occurrences:  # absent otherwise, as in files written before the option
        parameters["occurrences"] = True
    return APKM(apkm.actions, apkm.pairs, apkm.durations, parameters)


def fit(  # noqa: PLR0913 - keyword-only execution settings
    keypoints: Path | str,
    output: Path | str,
    options: FitOptions | None = None,
    *,
    show_progress: bool = True,
    jobs: int | None = None,
    scheduler: str | None = None,
) -> FitResult:
    """Fit the APKM of the keypoint table in ``keypoints`` and write it to ``output``.

    ``jobs`` worker processes fit the pairs (default: :func:`default_fit_jobs`), or the
    workers of the Dask scheduler at ``scheduler`` (``tcp://host:port``); ``apkm.json``
    is the same.

    Raises:
        InputError: The table cannot be read, has no two actions left to pair, or (with
            ``occurrences``) an occurrence's id is already the label of another action.
        UsageError: An option is out of range, or the scheduler cannot be reached.
        OutputError: The output cannot be written.
    """
    options = options or FitOptions()
    _check(options)
    mapper = parallel_map(default_fit_jobs(options) if jobs is None else jobs, scheduler)
    keypoints, output = Path(keypoints), Path(output)
    table = read_observations(keypoints)
    demos = len(table.demo.names)
    kept = _kept(table, options.ignore)
    del table  # the whole table is not needed while the fit holds its samples
    found = _repeats(kept)
    if options.occurrences:
        kept = _numbered(kept, keypoints, {r.action for r in found})
    with progress_bar() as progress:
        total = pair_count(kept.action.names)
        task = progress.add_task("fit", total=total, visible=show_progress)
        apkm = _fit_table(kept, options, lambda: progress.advance(task), keypoints, mapper)
    write_apkm(apkm, output, input_ref(keypoints, output))
    return FitResult(output, len(apkm.actions), len(apkm.pairs), demos, found)
