"""Keypoint differences: what the APKM aggregates, one sample per observation pair.

For two actions a1 < a2 (by id) and every pair (o_j, o_k) of an observation of a1 and
one of a2 in the same demonstration, from either hand: ss = s_j - s_k, se = s_j - e_k,
es = e_j - s_k, ee = e_j - e_k, in seconds. The differences of (a2, a1) are those of
(a1, a2) mirrored (:func:`mirror_samples`). The APKM fits them
(:func:`~pipeline.model.apkm.fit_apkm`); the truth, the learning scenarios and the
validation count them crisply.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from itertools import combinations

import numpy as np
from numpy.typing import NDArray

from pipeline.model.relations.allen import KEYPOINTS, Keypoints, mirror
from pipeline.model.timebase import NS_DECIMALS

__all__ = ["keypoint_differences", "mirror_samples"]


def keypoint_differences(
    demo: Sequence[str],
    action: Sequence[str],
    start: NDArray[np.float64],
    end: NDArray[np.float64],
) -> dict[tuple[str, str], dict[Keypoints, NDArray[np.float64]]]:
    """Collect the four keypoint differences of every action pair.

    Args:
        demo: (n,) demo id of each observation.
        action: (n,) action id of each observation.
        start: (n,) start times, seconds (any origin per demo).
        end: (n,) end times, seconds.

    Returns:
        (a1, a2) with a1 < a2 -> {ss, se, es, ee} -> (m,) differences, m the number of
        observation pairs over all demonstrations, in demo order then observation order.

    >>> d = keypoint_differences(
    ...     ["d", "d"], ["b", "a"], np.array([1.0, 0.0]), np.array([2.0, 0.5])
    ... )
    >>> {k: v.tolist() for k, v in d[("a", "b")].items()}
    {'ss': [-1.0], 'se': [-2.0], 'es': [-0.5], 'ee': [-1.5]}
    """
    # One vectorised pass per pair instead of a Python loop over demonstrations (10,000
    # demonstrations of 20 actions were 1.9 million small numpy calls).
    demos, demo_of = np.unique(np.asarray(demo, dtype=str), return_inverse=True)
    names, action_of = np.unique(np.asarray(action, dtype=str), return_inverse=True)
    order = np.lexsort((np.arange(len(action_of)), demo_of, action_of))
    bounds = np.searchsorted(action_of[order], np.arange(len(names) + 1))
    rows = [order[bounds[a] : bounds[a + 1]] for a in range(len(names))]  # by demo, then input
    counts = [np.bincount(demo_of[r], minlength=len(demos)) for r in rows]
    result: dict[tuple[str, str], dict[Keypoints, NDArray[np.float64]]] = {}
    for a1, a2 in combinations(range(len(names)), 2):
        j, k = _pairs_within_demos(rows[a1], demo_of[rows[a1]], rows[a2], counts[a2])
        if not len(j):
            continue
        diffs = {
            "ss": start[j] - start[k],
            "se": start[j] - end[k],
            "es": end[j] - start[k],
            "ee": end[j] - end[k],
        }
        # Labels are nanosecond times: a difference holds no more digits than that,
        # and rounding to them keeps 1.1 - 1.0 at 0.1 s, in memory as in apkm.json.
        result[(str(names[a1]), str(names[a2]))] = {
            key: np.round(diffs[key], NS_DECIMALS) for key in KEYPOINTS
        }
    return result


def _pairs_within_demos(
    first: NDArray[np.intp],
    first_demo: NDArray[np.intp],
    second: NDArray[np.intp],
    second_counts: NDArray[np.intp],
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Row pairs (j, k), j of ``first`` and k of ``second`` in the same demonstration.

    Both are sorted by demonstration; each j meets every k of its demonstration, in
    the order of ``second``: demonstration by demonstration, the rows of their outer
    product.
    """
    repeats = second_counts[first_demo]
    j = np.repeat(first, repeats)
    offsets = np.concatenate([[0], np.cumsum(second_counts)[:-1]])
    # For the r-th copy of a row j: the r-th row of ``second`` in j's demonstration.
    copy = np.arange(len(j)) - np.repeat(np.cumsum(repeats) - repeats, repeats)
    k = second[np.repeat(offsets[first_demo], repeats) + copy]
    return j, k


def mirror_samples(
    samples: Mapping[Keypoints, NDArray[np.float64]],
) -> dict[Keypoints, NDArray[np.float64]]:
    """The samples of (a2, a1) from those of (a1, a2)."""
    return {k: -samples[mirror(k)] for k in KEYPOINTS}
