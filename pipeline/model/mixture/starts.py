"""Deterministic starts for EM: the best partitions of a sorted set into runs.

scikit-learn starts EM from a seeded k-means. In one dimension the clusters of an
optimal partition are runs of the sorted values, and the best partition into runs can
be found by dynamic programming (:func:`_dp_partitions`), so no seed is needed; Lloyd's
iterations (:func:`_lloyd`) polish the k-means one at full resolution, and
:func:`_hard_start` turns a partition into the parameters EM starts from.
"""

from __future__ import annotations

from typing import Final

import numpy as np

from pipeline.model.mixture import kernel as em_kernel
from pipeline.model.mixture.groups import BoolArray, FloatArray, IntArray, Params, _Group

_DP_CELLS: Final = 1 << 16  # of one chunk of the dynamic programme's table


# The dynamic programme runs over at most this many runs of a set's values ("atoms",
# each a distinct value for smaller sets): its table grows with the square. Lloyd's
# iterations then polish the k-means partition at full resolution.
_MAX_ATOMS: Final = 64


_LLOYD_ITER: Final = 100


def _boundaries(cuts: IntArray, distinct: IntArray) -> IntArray:
    """(M, k + 1) run boundaries 0, cuts, L_s; no run empty.

    The (M, k - 1) inner ``cuts`` are moved to be strictly increasing within
    1 .. L_s - 1. Run r holds the distinct values b_r .. b_{r+1} - 1: tied samples stay together.
    """
    step = np.arange(cuts.shape[1])[None, :]
    cuts = np.clip(cuts, step + 1, distinct[:, None] - cuts.shape[1] + step)
    cuts = np.maximum.accumulate(cuts - step, axis=1) + step
    edge = np.zeros((len(cuts), 1), dtype=np.intp)
    return np.concatenate([edge, cuts, distinct[:, None]], axis=1)


def _equal_count_partitions(group: _Group, k: int) -> IntArray:
    """(S, k + 1) boundaries of k runs of about n / k samples each (needs L_s >= k)."""
    cum = group.prefix[0][:, 1:]
    targets = group.n[:, None] * np.arange(1, k)[None, :] / k
    # The first value whose cumulative count reaches each target (a batched searchsorted;
    # the padding repeats the total, which no target reaches).
    cuts = np.sum(cum[:, :, None] < targets[:, None, :], axis=1) + 1
    return _boundaries(cuts, group.distinct)


def _run_sums(
    prefix: tuple[FloatArray, FloatArray, FloatArray], bounds: IntArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(M, k) count, sum and sum of squares of each run from (M, L + 1) prefix sums."""
    # Plain fancy indexing: take_along_axis builds the same index anew for each call.
    rows = np.arange(len(bounds))[:, None]
    lo, hi = bounds[:, :-1], bounds[:, 1:]
    p0, p1, p2 = (p[rows, hi] - p[rows, lo] for p in prefix)
    return p0, p1, p2


def _lloyd(group: _Group, bounds: IntArray, *, compiled: bool = False) -> IntArray:
    """Lloyd's k-means iterations on run partitions (S, k + 1) until no boundary moves.

    In one dimension a point's nearest centre changes at the midpoints of adjacent
    centres, so an iteration is: run means from prefix sums, then each boundary at the
    first value above its midpoint (a value at a midpoint goes to the lower run). The
    k-means objective never grows, and the partition ends at a fixed point.
    """
    if compiled:
        prefix = (group.prefix[0], group.prefix[1])
        return em_kernel.lloyd(group.values, group.distinct, prefix, bounds, _LLOYD_ITER)
    above = np.where(group.counts > 0, group.values, np.inf)
    bounds = bounds.copy()
    active = np.arange(len(bounds))  # the partitions still moving
    for _ in range(_LLOYD_ITER):
        p0, p1, _ = (p[active] for p in group.prefix)
        nk, s1, _ = _run_sums((p0, p1, p1), bounds[active])
        means = s1 / nk
        middle = 0.5 * (means[:, 1:] + means[:, :-1])
        cuts = np.sum(above[active, None, :] <= middle[:, :, None], axis=2)
        moved = _boundaries(cuts, group.distinct[active])
        changed = np.any(moved != bounds[active], axis=1)
        bounds[active[changed]] = moved[changed]
        active = active[changed]
        if active.size == 0:
            break
    return bounds


def _run_costs(
    w: FloatArray, s1: FloatArray, s2: FloatArray, valid: BoolArray, floor: float
) -> FloatArray:
    """(2, ...) costs of runs from their count w, sum s1 and sum of squares s2.

    Element 0, k-means: the within-run sum of squares SSE = s2 - s1**2 / w.
    Element 1, classification likelihood: minus the log-likelihood of the run's samples
    under its own Gaussian (mean s1 / w, variance v = SSE / w + floor) weighted by its
    share w / n, up to terms that sum to a constant over a partition:
    w ln(v) / 2 + SSE / (2 v) - w ln(w).
    Invalid cells (empty or reversed runs) cost +inf.
    """
    cost = np.full((2, *w.shape), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        # Rounding can take a sum of squares a hair below 0.
        sse = np.maximum(s2 - s1 * s1 / w, 0.0)
        variance = sse / w + floor
        likelihood = 0.5 * np.log(variance) + 0.5 * sse / (variance * w) - np.log(w)
    np.copyto(cost[0], sse, where=valid)
    np.multiply(likelihood, w, out=cost[1], where=valid)
    return cost


def _dp_partitions(
    group: _Group, max_k: int, floor: float, compiled: bool = False
) -> tuple[list[IntArray], list[IntArray]]:
    """The best partitions of every set into k runs, k = 1 .. max_k, for both run costs.

    For a cost that adds up over runs, D_k(j), the least cost of the first j atoms in k
    runs, obeys D_k(j) = min_{i < j} D_{k-1}(i) + cost(i, j), with cost(i, j) of the run
    of atoms i .. j-1 from prefix sums (:func:`_run_costs`). The tables of all sets and
    both costs are filled at once, O(k A**2) per set for A atoms: each distinct value,
    or for sets with more than :data:`_MAX_ATOMS` of them, equal-count runs of them
    (then the partition is the best over those boundaries only). For the likelihood cost
    the best partition into runs is a start, not the classification optimum: with
    unequal variances that need not be a partition into runs.

    Returns:
        The k-means and the likelihood partitions; element k - 1 of each is (S, k + 1)
        boundaries (see :func:`_boundaries`), meaningless for sets with fewer than k
        distinct values.
    """
    s_count, length = group.values.shape
    atoms = np.minimum(np.arange(min(length, _MAX_ATOMS) + 1)[None, :], group.distinct[:, None])
    large = np.flatnonzero(group.distinct > _MAX_ATOMS)
    if large.size:
        atoms[large] = _equal_count_partitions(group.rows(large), _MAX_ATOMS)
    p0, p1, p2 = (np.take_along_axis(p, atoms, axis=1) for p in group.prefix)
    size = atoms.shape[1]
    last = np.count_nonzero(np.diff(atoms, axis=1), axis=1)
    if compiled:
        table = em_kernel.partitions(atoms, (p0, p1, p2), last, max_k, floor)
        return (
            [table[0, k - 1, :, : k + 1] for k in range(1, max_k + 1)],
            [table[1, k - 1, :, : k + 1] for k in range(1, max_k + 1)],
        )
    later = np.tri(size, k=-1, dtype=bool)  # [j, i]: i < j
    choice = np.zeros((max_k, 2, s_count, size), dtype=np.intp)
    rows = max(1, _DP_CELLS // (2 * size**2))
    for first in range(0, s_count, rows):
        part = slice(first, first + rows)
        # cost[c, s, j, i]: cost c of the run of atoms i .. j-1 of set s.
        w = p0[part, :, None] - p0[part, None, :]
        cost = _run_costs(
            w,
            p1[part, :, None] - p1[part, None, :],
            p2[part, :, None] - p2[part, None, :],
            later & (w > 0),
            floor,
        )
        best = np.full(cost.shape[:3], np.inf)
        best[:, :, 0] = 0.0
        total = np.empty_like(cost)
        for k in range(max_k):
            np.add(best[:, :, None, :], cost, out=total)
            arg = np.argmin(total, axis=3)
            choice[k, :, part] = arg
            best = np.take_along_axis(total, arg[..., None], axis=3)[..., 0]
    every = np.arange(s_count)
    partitions: tuple[list[IntArray], list[IntArray]] = ([], [])
    for c, found in enumerate(partitions):
        for k in range(1, max_k + 1):
            bounds = np.zeros((s_count, k + 1), dtype=np.intp)
            bounds[:, k] = last
            for level in range(k, 0, -1):
                bounds[:, level - 1] = choice[level - 1, c, every, bounds[:, level]]
            found.append(np.take_along_axis(atoms, bounds, axis=1))
    return partitions


def _hard_start(
    prefix: tuple[FloatArray, FloatArray, FloatArray], bounds: IntArray, floor: float
) -> Params:
    """Each run's share, mean and floored variance: the M-step of a hard partition.

    Args:
        prefix: (M, L + 1) prefix sums of the models' sets.
        bounds: (M, k + 1) run boundaries.
        floor: ``min_std**2``.
    """
    nk, s1, s2 = _run_sums(prefix, bounds)
    means = s1 / nk
    variances = np.maximum(s2 / nk - means * means, 0.0) + floor
    return nk / nk.sum(axis=1, keepdims=True), means, variances
