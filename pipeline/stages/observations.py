"""The observations a model learns from: a keypoint table's kept rows, in seconds.

Every stage that learns (fit, validate, evaluate), and the report, which draws the
demonstrations under the names the model learned, select and convert the rows of a
keypoint table with these helpers, so that they all learn from the same observations:
the rows whose labels are not ignored (:func:`kept_observations`), their repeated
actions numbered by occurrence when asked (:func:`apply_occurrences`), refused when the
APKM would exceed :mod:`pipeline.limits` (:func:`check_fit_limits`), their times taken
from each demonstration's first start (:func:`observation_columns`).

Each works on a keypoint DataFrame and, under a ``column`` name, on the
:class:`~pipeline.io.observations.Observations` columns that the fit stage reads its
table into without pandas (:func:`pipeline.io.keypoints.read_observations`).
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from pipeline.errors import InputError
from pipeline.io.keypoints import INT64_MAX
from pipeline.io.observations import Coded, Observations
from pipeline.limits import MAX_ACTIONS, MAX_SAMPLES_PER_PAIR, MAX_TOTAL_SAMPLES
from pipeline.model.occurrences import NameClashError, Repeat, occurrence_ids, repeats
from pipeline.model.timebase import NS_PER_S, label_resolution

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "apply_occurrences",
    "check_column_limits",
    "check_fit_limits",
    "column_repeats",
    "column_resolution",
    "column_seconds",
    "kept_columns",
    "kept_observations",
    "learning_observations",
    "numbered_columns",
    "observation_columns",
    "resolution_of",
    "table_repeats",
]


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
    check_column_limits(
        Coded.of_series(table["demo_id"]), Coded.of_series(table["action"]), source
    )


def check_column_limits(demo: Coded, action: Coded, source: Path | str) -> None:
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
    return column_resolution(demo, start, end)


def column_resolution(
    demo: Coded, start_ns: NDArray[np.int64], end_ns: NDArray[np.int64]
) -> float:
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


def column_seconds(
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
    start, end = column_seconds(demo, start_ns, end_ns)
    return table["demo_id"].astype(str).tolist(), table["action"].astype(str).tolist(), start, end


def kept_columns(table: Observations, ignore: Sequence[str]) -> Observations:
    """:func:`kept_observations` of observations."""
    ignored = set(ignore)
    verb = np.isin(table.verb.codes, [i for i, v in enumerate(table.verb.names) if v in ignored])
    action = [i for i, a in enumerate(table.action.names) if a in ignored]
    return table.take(~(verb | np.isin(table.action.codes, action)))


def column_repeats(table: Observations) -> tuple[Repeat, ...]:
    """:func:`table_repeats` of observations."""
    return repeats(table.demo.strings(), table.hand.strings(), table.action.strings())


def numbered_columns(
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
