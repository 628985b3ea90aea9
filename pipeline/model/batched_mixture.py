"""Many 1-D Gaussian mixtures at once: batched EM for the APKM's BIC sweeps.

The APKM (:mod:`pipeline.model.apkm`) has four sample sets per action pair, and each set
gets a mixture for every N = 1 .. min(10, distinct values), of which the one of least
BIC = -2 ln L + (3N - 1) ln n is kept (:mod:`pipeline.model.mixture`; the paper's
"Aggregating Demonstration Data"). Fitting them one at a time with scikit-learn spends
nearly all its time in per-call overhead; here every set and every N of its sweep goes
through one numpy EM, vectorised over models x components x samples, with the
reference's semantics:

- **Variance floor.** Every variance is the weighted variance plus ``min_std**2``, at
  the start and in every M-step, as sklearn's ``reg_covar`` does, so the BICs of the two
  fitters compare like for like. Without a floor the likelihood of a component
  shrinking onto one sample grows without bound and BIC would reward it.
- **Convergence.** EM stops when the mean log-likelihood per sample changes by less
  than ``tol`` from one iteration to the next, or after ``max_iter`` iterations (then
  ``converged`` is false). As in sklearn, the parameters returned are those of the
  M-step that follows the last E-step.
- **Deterministic starts.** sklearn starts EM from a seeded k-means (k-means++, then
  Lloyd's iterations). In one dimension the clusters of an optimal partition are runs of
  the sorted values, and the best partition into runs can be found by dynamic
  programming (:func:`_dp_partitions`; exactly up to 64 distinct values, over 64
  equal-count runs of them beyond), so no seed is needed. Two starts come from it:
  the k-means partition, polished by Lloyd's iterations (:func:`_lloyd`), which is where
  sklearn's k-means mostly ends too, so that the two fitters agree on most sets; and the
  partition of best classification likelihood, which, unlike k-means, weighs a tight
  cluster against a wide one as a mixture does and finds the better optimum on most of
  the others. Both run :data:`_RACE` EM iteration (one start where they coincide),
  then the one of higher log-likelihood goes on alone: the race costs one E-step, and
  on the bundled benchmarks its leader is the start that would end higher in 93% of
  the fits where the two differ.

- **Polish.** EM stops short of the optimum by up to about ``tol`` per sample, in each
  fitter's own way; on small frame-rounded sets two fitters in the same optimum then
  differ by 1e-4 in BIC. The best N of each cold fit goes on to ``tol`` x
  :data:`_POLISH` (:func:`_polish`), which can only lower its BIC.

Labels sit on a frame grid, so ties are frequent: a set is reduced to its distinct
values and their counts, and every sum over samples is a count-weighted sum over
distinct values. Each set is centred on its mean (a translation changes no likelihood),
which keeps the moment formulas below well conditioned; sets with similar numbers of
distinct values are fitted together, padded to a common length with zero counts.

Fits are deterministic, but a set's result can differ in the last bits from the one it
gets in another batch (the padding changes the order of floating-point sums).

With ``compiled`` (:func:`fit_sweeps`; the learner's choice when numba is installed),
EM, the dynamic programme and Lloyd's iterations run as the loops of
:mod:`pipeline.model.em_kernel` instead: the same partitions, EM to the last bits of
its sums. numba's import and cached kernels cost a few tenths of a second a process,
which a single ``fit`` does not win back, so only the learning scenarios use them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final, Literal

import numpy as np
from numpy.typing import NDArray

from pipeline.model import em_kernel
from pipeline.model.mixture import Mixture, MixtureConfig, bic

__all__ = ["SweepFits", "fit_mixture_batched", "fit_mixtures", "fit_sweeps"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]
Params = tuple[FloatArray, FloatArray, FloatArray]
"""Weights, means (s, centred) and variances (s^2) of M models, each (M, k)."""

_HALF_LOG_2PI: Final = 0.5 * math.log(2.0 * math.pi)
# Sizes of the batches (in array cells), chosen for the 2 MB caches of common CPUs:
# numpy's passes over arrays that stay in cache are several times faster.
_GROUP_CELLS: Final = 1 << 14  # sets x distinct values of one group
_DP_CELLS: Final = 1 << 16  # of one chunk of the dynamic programme's table
_EM_CELLS: Final = 1 << 17  # models x components x values of one EM batch
# The dynamic programme runs over at most this many runs of a set's values ("atoms",
# each a distinct value for smaller sets): its table grows with the square. Lloyd's
# iterations then polish the k-means partition at full resolution.
_MAX_ATOMS: Final = 64
_LLOYD_ITER: Final = 100
# EM iterations after which only the leading start of a fit goes on (the first E-step
# compares the starts themselves).
_RACE: Final = 1
# Warm starts (fit_sweeps): a set is also fitted cold while it has fewer samples than
# this (small sets are cheap, and their optimum still moves a lot), and again each time
# it has grown by this factor since its last cold fit; the better fit of each N is
# kept. Warm starts alone stay in the optimum they first found and fall short of the
# quality bar; with these refits `make bench` measures 98.6% of BICs no worse than
# scikit-learn's. 10 and 1.5 cost a fifth less, but a step of the pouring scenario of
# tests/model/test_learning.py then falls to 91%.
_COLD_BELOW: Final = 20
_REFIT_GROWTH: Final = 1.25
# The best N of a cold fit goes on until EM gains less than this times tol (see _polish).
_POLISH: Final = 1e-3
# In a warm fit, an N whose BIC was this far above the set's best is only rescored. A
# few new samples move a BIC by a few units; 10 is "very strong" evidence against a
# model on Kass and Raftery's scale, so such an N does not become the best in one step.
_HOPELESS: Final = 10.0
# sklearn adds 10 machine epsilons to every component's responsibility sum, so that a
# component that lost all its samples keeps a finite mean; so do we.
_TINY: Final = 10.0 * float(np.finfo(np.float64).eps)
# Log densities are clipped here before exponentiating: e^-600 = 2.6e-261 is a normal
# double, and so are its products with the data, whereas numpy's exp is tens of times
# slower where its result underflows. A sample whose summed density is below
# _UNDERFLOW = e^-550 is redone in log space; beside a term above that, a clipped one
# weighs less than e^-50.
_LOG_FLOOR: Final = -600.0
_UNDERFLOW: Final = math.exp(-550.0)


@dataclass(frozen=True, slots=True)
class _Group:
    """Sets of similar size, reduced to distinct values and padded to a common length L.

    Attributes:
        index: (S,) position of each set in the caller's sequence.
        values: (S, L) distinct values minus the set's mean (s), ascending; 0 on padding.
        counts: (S, L) multiplicity of each value; 0 on padding.
        distinct: (S,) number of distinct values L_s <= L, ascending.
        n: (S,) number of samples.
        shift: (S,) the mean subtracted (s).
        prefix: (S, L + 1) each, prefix sums of counts, counts x and counts x**2 from 0.
    """

    index: IntArray
    values: FloatArray
    counts: FloatArray
    distinct: IntArray
    n: FloatArray
    shift: FloatArray
    prefix: tuple[FloatArray, FloatArray, FloatArray]

    @classmethod
    def of(cls, index: IntArray, values: FloatArray, counts: FloatArray) -> _Group:
        """The group of ``values`` with ``counts`` (each (S, L), not centred yet)."""
        n = counts.sum(axis=1)
        shift = np.einsum("sl,sl->s", values, counts) / n
        x = np.where(counts > 0, values - shift[:, None], 0.0)
        pad = ((0, 0), (1, 0))
        prefix = (
            np.pad(np.cumsum(counts, axis=1), pad),
            np.pad(np.cumsum(counts * x, axis=1), pad),
            np.pad(np.cumsum(counts * x * x, axis=1), pad),
        )
        distinct = np.count_nonzero(counts, axis=1).astype(np.intp)
        return cls(index, x, counts, distinct, n, shift, prefix)

    def powers(self, rows: IntArray) -> FloatArray:
        """(R, 3, L) x**2, x and 1 of the sets ``rows``: what numpy's E-step multiplies.

        Made per batch, not kept: the compiled EM never needs them.
        """
        x = self.values[rows]
        return np.stack([x * x, x, np.ones_like(x)], axis=1)

    def rows(self, which: IntArray | BoolArray) -> _Group:
        """The sets ``which`` selects."""
        p0, p1, p2 = self.prefix
        return _Group(
            self.index[which],
            self.values[which],
            self.counts[which],
            self.distinct[which],
            self.n[which],
            self.shift[which],
            (p0[which], p1[which], p2[which]),
        )


@dataclass(frozen=True, slots=True)
class _Reduced:
    """All sets reduced to their distinct values at once (one sort, no loop over sets).

    Attributes:
        values: Every set's distinct values, ascending, set after set.
        counts: The multiplicity of each.
        offsets: (S + 1,) set s holds ``values[offsets[s] : offsets[s + 1]]``.
        distinct: (S,) number of distinct values of each set.
        n: (S,) number of samples of each set.
    """

    values: FloatArray
    counts: FloatArray
    offsets: IntArray
    distinct: IntArray
    n: IntArray

    @classmethod
    def of(cls, sets: Sequence[NDArray[np.float64]]) -> _Reduced:
        """The distinct values and counts of each set (as ``np.unique`` of each).

        Raises:
            ValueError: A set is empty or holds a non-finite value.
        """
        # Sorting each small set is faster than one lexsort of all (set, value) pairs.
        flat = [np.sort(np.asarray(x, dtype=np.float64).ravel()) for x in sets]
        n = np.array([x.size for x in flat], dtype=np.intp)
        x = np.concatenate(flat) if flat else np.zeros(0)
        if (n == 0).any() or not np.all(np.isfinite(x)):
            msg = "a mixture needs at least one sample, all finite"
            raise ValueError(msg)
        owner = np.repeat(np.arange(len(flat)), n)
        first = np.ones(len(x), dtype=bool)
        first[1:] = (x[1:] != x[:-1]) | (owner[1:] != owner[:-1])
        starts = np.flatnonzero(first)
        counts = np.diff(np.append(starts, len(x))).astype(np.float64)
        distinct = np.bincount(owner[starts], minlength=len(flat)).astype(np.intp)
        offsets = np.concatenate([[0], np.cumsum(distinct)]).astype(np.intp)
        return cls(x[starts], counts, offsets, distinct, n)

    def groups(self, index: IntArray) -> list[_Group]:
        """The sets ``index``, grouped by size, each group padded and centred."""
        ordered = index[np.lexsort((index, self.distinct[index]))]
        sizes = self.distinct[ordered].tolist()
        groups: list[_Group] = []
        first = 0
        while first < len(ordered):
            last = first + 1
            while last < len(ordered) and (last + 1 - first) * sizes[last] <= _GROUP_CELLS:
                last += 1
            chunk = ordered[first:last]
            lengths = self.distinct[chunk]
            row = np.repeat(np.arange(len(chunk)), lengths)
            column = np.arange(len(row)) - np.repeat(np.cumsum(lengths) - lengths, lengths)
            where = self.offsets[chunk][row] + column
            values = np.zeros((len(chunk), sizes[last - 1]))
            counts = np.zeros_like(values)
            values[row, column] = self.values[where]
            counts[row, column] = self.counts[where]
            groups.append(_Group.of(chunk, values, counts))
            first = last
        return groups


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
    lo, hi = bounds[:, :-1], bounds[:, 1:]
    p0, p1, p2 = (np.take_along_axis(p, hi, 1) - np.take_along_axis(p, lo, 1) for p in prefix)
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


def _log_density(powers: FloatArray, params: Params) -> FloatArray:
    """(M, k, L) ln(w_j N(x_l; mu_j, var_j)) + ln(2 pi) / 2 for every model.

    ``powers`` (M, 3, L) holds x**2, x and 1, so the quadratic in x is one batched matrix
    product. Its terms cancel where x is near mu; on centred data each is at most about
    max|x|**2 / var, so the error is a few 1e-16 max|x|**2 / min_std**2 (about 1e-8 for
    a set a minute wide at the default floor), far below what moves EM.
    """
    weights, means, variances = params
    a = -0.5 / variances
    b = means / variances
    c = -0.5 * means * b - 0.5 * np.log(variances) + np.log(weights)
    return np.stack([a, b, c], axis=2) @ powers


def _e_step(
    powers: FloatArray, counts: FloatArray, params: Params
) -> tuple[FloatArray, FloatArray]:
    """Log-likelihoods (M,) and count-weighted responsibilities (M, k, L) of M models.

    r_jl = w_j N(x_l | j) / sum_i w_i N(x_l | i). With the variance floor no density
    overflows (ln N <= -ln(min_std) < 355), but a sample many standard deviations from
    every component underflows to 0 / 0. Those samples' models are redone in log space:
    the largest term of each sample is subtracted before exponentiating (log-sum-exp),
    which makes it exp(0) = 1, so every sum is >= 1. Elsewhere linear space is exact
    enough and saves two passes.
    """
    log_p = _log_density(powers, params)
    density = np.exp(np.maximum(log_p, _LOG_FLOOR, out=log_p), out=log_p)
    total = density.sum(axis=1)
    log_l = np.zeros(len(total))
    if total.min() < _UNDERFLOW:
        lost = np.flatnonzero(np.any((total < _UNDERFLOW) & (counts > 0), axis=1))
        if lost.size:
            redo = _log_density(powers[lost], (params[0][lost], params[1][lost], params[2][lost]))
            top = redo.max(axis=1)
            density[lost] = np.exp(np.maximum(redo - top[:, None, :], _LOG_FLOOR))
            total[lost] = density[lost].sum(axis=1)
            log_l[lost] = np.einsum("ml,ml->m", counts[lost], top)
        # Padding (count 0) may still underflow: keep its 0 / total at 0.
        np.maximum(total, _UNDERFLOW, out=total)
    log_l += np.einsum("ml,ml->m", counts, np.log(total)) - _HALF_LOG_2PI * counts.sum(axis=1)
    density *= (counts / total)[:, None, :]
    return log_l, density


def _m_step(powers: FloatArray, resp: FloatArray, floor: float) -> Params:
    """The parameters that maximise the expected log-likelihood under ``resp`` (M, k, L).

    The count-weighted sums of r x**2, r x and r per component are one batched product;
    the variance is E[x**2] - mu**2 (clipped at 0 against rounding) plus the floor. On
    centred data the cancellation costs about 1e-16 max|x|**2, a few 1e-13 s^2 for a
    minute-wide set, against a floor of 1.9e-4 s^2 by default.
    """
    moments = resp @ powers.transpose(0, 2, 1)
    nk = moments[:, :, 2] + _TINY
    means = moments[:, :, 1] / nk
    variances = np.maximum(moments[:, :, 0] / nk - means * means, 0.0) + floor
    return nk / nk.sum(axis=1, keepdims=True), means, variances


def _race(owner: IntArray, log_l: FloatArray) -> BoolArray:
    """(M,) true for the models that lose: all but the best of each ``owner``.

    The best has the highest ``log_l``; on a tie, the first.
    """
    order = np.lexsort((np.arange(len(owner)), -log_l, owner))
    leads = np.r_[True, owner[order][1:] != owner[order][:-1]]
    lost = np.ones(len(owner), dtype=bool)
    lost[order[leads]] = False
    return lost


def _em(
    powers: FloatArray, counts: FloatArray, start: Params, owner: IntArray, config: MixtureConfig
) -> tuple[Params, FloatArray, BoolArray]:
    """Run EM on M models at once from ``start``; converged models leave the batch.

    Models with the same ``owner`` are starts of one fit: after :data:`_RACE`
    iterations only the one of highest log-likelihood goes on.

    Args:
        powers: (M, 3, L) x**2, x, 1 of each model's (centred, distinct) values.
        counts: (M, L) multiplicities, 0 on padding.
        start: Initial parameters, each (M, k).
        owner: (M,) the fit each model is a start of.
        config: ``tol``, ``max_iter`` and the floor ``min_std``.

    Returns:
        The final parameters (each (M, k)), their log-likelihoods (M,; -inf for the
        starts that lost the race) and whether EM converged (M,).
    """
    floor = config.min_std**2
    n = counts.sum(axis=1)
    final = (start[0].copy(), start[1].copy(), start[2].copy())
    converged = np.zeros(len(n), dtype=bool)
    running = np.ones(len(n), dtype=bool)  # false once a start lost the race
    active = np.arange(len(n))
    x, c, params, previous = powers, counts, start, np.full(len(n), -np.inf)
    for iteration in range(1, config.max_iter + 1):
        log_l, resp = _e_step(x, c, params)
        params = _m_step(x, resp, floor)
        mean_log_l = log_l / n[active]
        done = np.abs(mean_log_l - previous) < config.tol
        previous = mean_log_l
        if iteration == _RACE:
            lost = _race(owner[active], log_l)
            running[active[lost]] = False
            done |= lost
        if done.any():
            for out, p in zip(final, params, strict=True):
                out[active[done]] = p[done]
            converged[active[done]] = running[active[done]]
            keep = ~done
            active, x, c, previous = active[keep], x[keep], c[keep], previous[keep]
            params = (params[0][keep], params[1][keep], params[2][keep])
            if active.size == 0:
                break
    for out, p in zip(final, params, strict=True):
        out[active] = p
    log_l = np.full(len(n), -np.inf)
    kept = (final[0][running], final[1][running], final[2][running])
    log_l[running] = _e_step(powers[running], counts[running], kept)[0]
    return final, log_l, converged


@dataclass(frozen=True, slots=True)
class _Sweep:
    """The fits of one N for the sets ``first ..`` of a group (those with >= N values).

    Attributes:
        first: The first set of the group with at least N distinct values.
        params: The chosen start's fit, each (S - first, N).
        converged: (S - first,) whether its EM converged.
        bic: (S - first,) its BIC.
    """

    first: int
    params: Params
    converged: BoolArray
    bic: FloatArray


def _batched_em(  # noqa: PLR0913, PLR0917 - a batch's arrays, and how to run EM on them
    group: _Group,
    rows: IntArray,
    start: Params,
    owner: IntArray,
    config: MixtureConfig,
    compiled: bool = False,
) -> tuple[Params, FloatArray, BoolArray]:
    """:func:`_em` on the models ``rows`` of ``group`` from ``start``, in cache-sized batches.

    ``owner`` (ascending) groups the models that are starts of one fit; a batch never
    splits a fit. With ``compiled``, :func:`pipeline.model.em_kernel.em` runs the same EM
    on all of them in one call.
    """
    if compiled:
        return em_kernel.em(
            group.values,
            group.counts,
            group.distinct,
            rows,
            owner,
            start,
            config.tol,
            config.max_iter,
            config.min_std**2,
            _RACE,
        )
    k = start[0].shape[1]
    starts_per_fit = max(1, len(owner) // max(1, len(np.unique(owner))))
    per_batch = max(1, _EM_CELLS // (k * group.values.shape[1] * starts_per_fit))
    fits = []
    for lo in range(int(owner[0]), int(owner[-1]) + 1, per_batch):
        batch = slice(*np.searchsorted(owner, [lo, lo + per_batch]))
        r = rows[batch]
        part = (start[0][batch], start[1][batch], start[2][batch])
        fits.append(_em(group.powers(r), group.counts[r], part, owner[batch], config))
    weights, means, variances = (np.concatenate([f[0][i] for f in fits]) for i in range(3))
    log_l = np.concatenate([f[1] for f in fits])
    converged = np.concatenate([f[2] for f in fits])
    return (weights, means, variances), log_l, converged


def _sweep(group: _Group, first: int, fit: tuple[Params, FloatArray, BoolArray]) -> _Sweep:
    """The :class:`_Sweep` of one fit per set ``first ..`` of ``group``."""
    (weights, means, variances), log_l, converged = fit
    k = weights.shape[1]
    bic_k = -2.0 * log_l + (3 * k - 1) * np.log(group.n[first:])
    return _Sweep(first, (weights, means, variances), converged, bic_k)


def _fit_k(
    group: _Group,
    first: int,
    candidates: list[IntArray],
    config: MixtureConfig,
    compiled: bool = False,
) -> _Sweep:
    """Fit k components to the sets ``first ..`` of ``group`` from each candidate start.

    ``candidates`` are partitions, each (S - first, k + 1), in order of preference.
    """
    stacked = np.stack(candidates)
    # A start that repeats an earlier one would repeat its EM.
    new = np.ones(stacked.shape[:2], dtype=bool)
    for c in range(1, len(candidates)):
        for earlier in range(c):
            new[c] &= np.any(stacked[c] != stacked[earlier], axis=1)
    owner, which = np.nonzero(new.T)  # the models, by set, then by start
    rows = owner + first
    p0, p1, p2 = (p[rows] for p in group.prefix)
    start = _hard_start((p0, p1, p2), stacked[which, owner], config.min_std**2)
    params, log_l, converged = _batched_em(group, rows, start, owner, config, compiled)
    best = ~_race(owner, log_l)  # one per set, in set order
    chosen = (params[0][best], params[1][best], params[2][best])
    return _sweep(group, first, (chosen, log_l[best], converged[best]))


def _fit_group(group: _Group, config: MixtureConfig, compiled: bool = False) -> list[_Sweep]:
    """Fit every N of every set of ``group``; element N - 1 holds the fits with N."""
    max_k = int(min(config.max_components, group.distinct[-1]))
    kmeans, likelihood = _dp_partitions(group, max_k, config.min_std**2, compiled)
    sweeps = []
    for k in range(1, max_k + 1):
        # Sets are sorted by their number of distinct values: those that allow k
        # components are a suffix.
        first = int(np.searchsorted(group.distinct, k))
        if k == 1:  # one component, one partition
            candidates = [kmeans[0][first:]]
        else:
            tail = group.rows(np.arange(first, len(group.index)))
            candidates = [
                _lloyd(tail, kmeans[k - 1][first:], compiled=compiled),
                likelihood[k - 1][first:],
            ]
        sweeps.append(_fit_k(group, first, candidates, config, compiled))
    return sweeps


def _fit_group_warm(
    group: _Group,
    previous: Sequence[SweepFits],
    added: Sequence[FloatArray],
    config: MixtureConfig,
    compiled: bool = False,
) -> list[_Sweep]:
    """As :func:`_fit_group`, each N's EM started from the set's previous fit with N.

    ``previous[row]`` is the earlier fit of set ``row`` of ``group``, with every N the
    set allows now; ``added[row]`` the samples the set gained since (s). An N whose
    previous BIC was more than :data:`_HOPELESS` above the set's best is not refitted:
    its previous fit is scored on the grown set, which bounds its BIC from above; once
    that comes within reach of the best, it is refitted again. Its parameters are those
    its previous log-likelihood was computed with, so only the added samples need an
    E-step: ln L(grown) = ln L(earlier) + ln L(added).
    """
    max_k = int(min(config.max_components, group.distinct[-1]))
    earlier = _gathered(previous)
    weights, means, variances = earlier.weights, earlier.means, earlier.variances
    bics = earlier.bic
    means -= group.shift[:, None, None]
    hopeful = bics <= bics.min(axis=1, keepdims=True) + _HOPELESS
    # The earlier log-likelihood of each N, back from its BIC, and the added samples
    # as a padded group of their own (ascending, centred as the set).
    earlier_n = np.array([f.n for f in previous], dtype=np.float64)
    penalty = (3 * np.arange(1, bics.shape[1] + 1) - 1)[None, :] * np.log(earlier_n)[:, None]
    earlier_log_l = 0.5 * (penalty - bics)
    lengths = np.array([len(a) for a in added], dtype=np.intp)
    row = np.repeat(np.arange(len(added)), lengths)
    order = np.lexsort((np.concatenate(added), row))
    column = np.arange(len(row)) - np.repeat(np.cumsum(lengths) - lengths, lengths)
    new_values = np.zeros((len(added), max(1, int(lengths.max(initial=0)))))
    new_counts = np.zeros_like(new_values)
    new_values[row, column] = np.concatenate(added)[order] - group.shift[row]
    new_counts[row, column] = 1.0
    new_powers = np.stack([new_values**2, new_values, np.ones_like(new_values)], axis=1)
    sweeps = []
    for k in range(1, max_k + 1):
        first = int(np.searchsorted(group.distinct, k))
        rows = np.arange(first, len(group.index))
        start = (
            weights[first:, k - 1, :k],
            means[first:, k - 1, :k],
            variances[first:, k - 1, :k],
        )
        refit = hopeful[first:, k - 1]
        params = (start[0].copy(), start[1].copy(), start[2].copy())
        log_l = np.empty(len(rows))
        converged = np.ones(len(rows), dtype=bool)
        if refit.any():
            fitted, log_l[refit], converged[refit] = _batched_em(
                group,
                rows[refit],
                (start[0][refit], start[1][refit], start[2][refit]),
                np.arange(int(refit.sum())),
                config,
                compiled,
            )
            for out, p in zip(params, fitted, strict=True):
                out[refit] = p
        kept = ~refit
        if kept.any():
            r = rows[kept]
            old = (start[0][kept], start[1][kept], start[2][kept])
            if compiled:
                gained = em_kernel.log_likelihoods(new_values, new_counts, lengths, r, old)
            else:
                gained = _e_step(new_powers[r], new_counts[r], old)[0]
            log_l[kept] = earlier_log_l[r, k - 1] + gained
        sweeps.append(_sweep(group, first, (params, log_l, converged)))
    return sweeps


@dataclass(frozen=True, slots=True)
class _FitTable:
    """Every N's fit of each set of one group, as :func:`_results` found them.

    Attributes:
        weights, means, variances: (S, K, K) for K = ``max_components``: [s, N - 1]
            holds set s's N components' parameters in its first N columns (means in
            seconds, variances in s^2).
        bic: (S, K) the BIC of each N, +inf beyond the N tried.
    """

    weights: FloatArray
    means: FloatArray
    variances: FloatArray
    bic: FloatArray


@dataclass(frozen=True, slots=True)
class SweepFits:
    """Every N's fit of one sample set: where the next fit of a grown set may start.

    A set's fits are a row of its group's table, so that the next step gathers a
    group's starts with one fancy index per earlier table instead of stacking the
    arrays of every set.

    Attributes:
        n: Number of samples fitted.
        cold_n: Number of samples at the last fit from cold starts.
        tried: The largest N fitted.
        table: The fits of the group the set was fitted in.
        row: The set's row of ``table``.
    """

    n: int
    cold_n: int
    tried: int
    table: _FitTable
    row: int

    @property
    def weights(self) -> FloatArray:
        """(K, K): row N - 1 holds the N components' weights in its first N columns."""
        row: FloatArray = self.table.weights[self.row]
        return row

    @property
    def means(self) -> FloatArray:
        """(K, K) as :attr:`weights`, the means (s)."""
        row: FloatArray = self.table.means[self.row]
        return row

    @property
    def variances(self) -> FloatArray:
        """(K, K) as :attr:`weights`, the variances (s^2)."""
        row: FloatArray = self.table.variances[self.row]
        return row

    @property
    def bic(self) -> FloatArray:
        """(K,) the BIC of each N, +inf beyond :attr:`tried`."""
        row: FloatArray = self.table.bic[self.row]
        return row


def _gathered(fits: Sequence[SweepFits]) -> _FitTable:
    """The tables' rows of ``fits``, in order: one fancy index per table they come from."""
    parts: dict[int, tuple[_FitTable, list[int], list[int]]] = {}
    for position, f in enumerate(fits):
        _, positions, rows = parts.setdefault(id(f.table), (f.table, [], []))
        positions.append(position)
        rows.append(f.row)
    names = ("weights", "means", "variances", "bic")
    first = fits[0].table
    out = {name: np.empty((len(fits), *getattr(first, name).shape[1:])) for name in names}
    for table, positions, rows in parts.values():
        for name in names:
            out[name][positions] = getattr(table, name)[rows]
    return _FitTable(**out)


def _results(
    group: _Group, sweeps: list[_Sweep], cold_n: Sequence[int], config: MixtureConfig
) -> list[tuple[Mixture, SweepFits]]:
    """Per set of ``group``, the mixture of least BIC and every N's fit.

    ``cold_n[row]`` is the set's sample count at its last cold fit.
    """
    s_count, top = len(group.index), config.max_components
    scores = np.full((s_count, top), np.inf)
    converged = np.zeros((s_count, top), dtype=bool)
    tables = np.zeros((3, s_count, top, top))
    for k, sweep in enumerate(sweeps, start=1):
        scores[sweep.first :, k - 1] = sweep.bic
        converged[sweep.first :, k - 1] = sweep.converged
        for table, p in zip(tables, sweep.params, strict=True):
            table[sweep.first :, k - 1, :k] = p
    tables[1] += group.shift[:, None, None]  # means back to seconds
    tried = np.minimum(group.distinct, len(sweeps)).tolist()
    picks = np.argmin(scores, axis=1)  # the first on a tie, as fit_mixture
    every = np.arange(s_count)
    # The chosen fit of each set, components sorted by mean (stable, as argsort of the
    # k real ones: the columns beyond k, at +inf, sort last).
    chosen = tables[:, every, picks]
    beyond = np.arange(top)[None, :] > picks[:, None]
    order = np.argsort(np.where(beyond, np.inf, chosen[1]), axis=1, kind="stable")
    weights, means, variances = (np.take_along_axis(t, order, axis=1) for t in chosen)
    stds = np.sqrt(variances)
    ks = (picks + 1).tolist()
    sizes = group.n.astype(int).tolist()
    bics = scores.tolist()
    chosen_converged = converged[every, picks].tolist()
    fit_table = _FitTable(tables[0], tables[1], tables[2], scores)
    # Row views made by list() in one call each: indexing per row cost a third here.
    rows = zip(list(weights), list(means), list(stds), strict=True)
    found = []
    for row, (w, m, sd) in enumerate(rows):
        k = ks[row]
        mixture = Mixture(
            w[:k], m[:k], sd[:k], sizes[row], tuple(bics[row][: tried[row]]), chosen_converged[row]
        )
        found.append((mixture, SweepFits(sizes[row], cold_n[row], tried[row], fit_table, row)))
    return found


def fit_sweeps(
    sets: Sequence[NDArray[np.float64]],
    config: MixtureConfig | None = None,
    previous: Sequence[SweepFits | None] | None = None,
    *,
    compiled: bool = False,
) -> tuple[list[Mixture], list[SweepFits | None]]:
    """Fit a 1-D GMM to each sample set, N chosen by least BIC, all in batched EM.

    The semantics are those of :func:`pipeline.model.mixture.fit_mixture`: N = 1 ..
    min(``max_components``, distinct values), BIC = -2 ln L + (3N - 1) ln n, the floor
    ``min_std**2`` added to every variance, components sorted by mean; a set with one
    distinct value gets one component there with std ``min_std``. BICs are computed in
    the batch, over a set's centred distinct values: they match
    :func:`~pipeline.model.mixture.bic` up to rounding.

    **Warm starts.** When demonstrations are added one at a time, a set grows by a few
    samples and its optimum barely moves. ``previous[i]``, the fits of an earlier,
    smaller version of set i, makes each N's EM start from the earlier fit with N
    instead of from the two cold starts: no dynamic programme, no race, and EM
    converges in a few iterations. A set whose sweep got longer (more distinct values
    allow a larger N) is fitted cold; a set smaller than :data:`_COLD_BELOW` samples,
    or grown by :data:`_REFIT_GROWTH` since its last cold fit, is fitted both ways and
    keeps, for each N, the fit of higher likelihood: a warm start alone would stay in
    the optimum it found first.

    Args:
        sets: Each (n_i,) samples, seconds.
        config: The sweep's parameters; ``seed`` is unused (the starts are
            deterministic).
        previous: Per set, its earlier fits or ``None`` for a cold fit. A set with
            earlier fits grows by appending: they are the fits of its first ``n``
            samples.
        compiled: Run EM and the dynamic programme in the compiled kernels of
            :mod:`pipeline.model.em_kernel` (numba must be installed): the same fits up
            to the order of floating-point sums, several times faster, after a few
            tenths of a second to import numba and load the kernels.

    Returns:
        One mixture per set, in order, and per set its fits for a later warm start
        (``None`` for a set of one distinct value, whose fit needs no EM).

    Raises:
        ValueError: A set is empty or holds a non-finite value, ``previous`` does not
            match ``sets``, or ``config`` has no positive floor or no component to try.
    """
    config = config or MixtureConfig()
    if not config.min_std > 0 or config.max_components < 1:
        msg = f"need min_std > 0 and max_components >= 1, got {config}"
        raise ValueError(msg)
    reduced = _Reduced.of(sets)
    if previous is not None and len(previous) != len(sets):
        msg = f"need one previous fit (or None) per set, got {len(previous)} for {len(sets)}"
        raise ValueError(msg)
    results: list[Mixture | None] = [None] * len(sets)
    states: list[SweepFits | None] = [None] * len(sets)
    # Each set is fitted cold, warm, or both ways keeping the better fit of each N.
    plans: dict[_Plan, list[int]] = {"cold": [], "warm": [], "both": []}
    distinct, sizes = reduced.distinct.tolist(), reduced.n.tolist()
    for i in range(len(sets)):
        if distinct[i] == 1:
            x = reduced.values[reduced.offsets[i] : reduced.offsets[i] + 1]
            one = Mixture(np.ones(1), x.copy(), np.full(1, config.min_std), sizes[i])
            samples = np.full(sizes[i], x[0])
            results[i] = Mixture(one.weights, one.means, one.stds, sizes[i], (bic(samples, one),))
            continue
        plan = _plan(sizes[i], distinct[i], previous[i] if previous else None, config)
        plans[plan].append(i)
    for plan, indices in plans.items():
        for group in reduced.groups(np.array(indices, dtype=np.intp)):
            rows = group.index.tolist()
            earlier = [f for f in (previous[i] for i in rows) if f is not None] if previous else []
            added = (
                []
                if plan == "cold"
                else [
                    np.asarray(sets[i], dtype=np.float64).ravel()[f.n :]
                    for i, f in zip(rows, earlier, strict=True)
                ]
            )
            sweeps = _fit_planned(plan, group, earlier, added, config, compiled)
            if plan != "warm":
                sweeps = _polish(group, sweeps, config, compiled=compiled)
            if plan == "warm":
                cold_n = [f.cold_n for f in earlier]
            else:
                cold_n = group.n.astype(int).tolist()
            for i, found in zip(rows, _results(group, sweeps, cold_n, config), strict=True):
                results[i], states[i] = found
    return [m for m in results if m is not None], states


_Plan = Literal["cold", "warm", "both"]


def _plan(n: int, distinct: int, before: SweepFits | None, config: MixtureConfig) -> _Plan:
    """How a set of ``n`` samples, ``distinct`` values, fitted as ``before``, is fitted."""
    if before is None or before.tried != min(config.max_components, distinct):
        return "cold"
    if n >= _COLD_BELOW and n < _REFIT_GROWTH * before.cold_n:
        return "warm"
    return "both"


def _fit_planned(  # noqa: PLR0913, PLR0917 - warm fits need the earlier fits and samples
    plan: _Plan,
    group: _Group,
    earlier: Sequence[SweepFits],
    added: Sequence[FloatArray],
    config: MixtureConfig,
    compiled: bool = False,
) -> list[_Sweep]:
    """Every N's fit of the sets of ``group``, as ``plan`` says.

    ``earlier`` and ``added``, for warm fits: each set's previous fits and the samples it
    gained since.
    """
    if plan == "cold":
        return _fit_group(group, config, compiled)
    if plan == "warm":
        return _fit_group_warm(group, earlier, added, config, compiled)
    cold = _fit_group(group, config, compiled)
    warm = _fit_group_warm(group, earlier, added, config, compiled)
    return [_better(a, b) for a, b in zip(cold, warm, strict=True)]


def _polish(
    group: _Group, sweeps: list[_Sweep], config: MixtureConfig, *, compiled: bool = False
) -> list[_Sweep]:
    """The sweeps with each set's best N refitted from its fit until EM has settled.

    EM stops where the mean log-likelihood gains less than ``tol`` an iteration, short
    of the optimum by up to about ``tol`` per sample in each fitter's own way: two
    fitters in the same optimum then differ by up to 1e-4 in BIC, more than the quality
    bar's tolerance on small sets. So the fit of least BIC of each set goes on from
    where it stopped, to :data:`_POLISH` times ``tol``; EM never lowers the likelihood,
    so neither its BIC nor the choice of N gets worse.
    """
    scores = np.full((len(group.index), len(sweeps)), np.inf)
    for k, sweep in enumerate(sweeps, start=1):
        scores[sweep.first :, k - 1] = sweep.bic
    picks = np.argmin(scores, axis=1)
    tight = dataclasses.replace(config, tol=config.tol * _POLISH)
    polished = []
    for k, sweep in enumerate(sweeps, start=1):
        chosen = np.flatnonzero(picks[sweep.first :] == k - 1)
        if chosen.size == 0:
            polished.append(sweep)
            continue
        start = tuple(p[chosen] for p in sweep.params)
        params, log_l, _ = _batched_em(
            group,
            chosen + sweep.first,
            (start[0], start[1], start[2]),
            np.arange(chosen.size),
            tight,
            compiled,
        )
        refit = -2.0 * log_l + (3 * k - 1) * np.log(group.n[chosen + sweep.first])
        better = refit < sweep.bic[chosen]
        take = chosen[better]
        new_params = tuple(p.copy() for p in sweep.params)
        for out, p in zip(new_params, params, strict=True):
            out[take] = p[better]
        bic_k = sweep.bic.copy()
        bic_k[take] = refit[better]
        polished.append(
            _Sweep(
                sweep.first,
                (new_params[0], new_params[1], new_params[2]),
                sweep.converged,
                bic_k,
            )
        )
    return polished


def _better(a: _Sweep, b: _Sweep) -> _Sweep:
    """Per set, the fit of lower BIC of two sweeps of the same N and sets (a on a tie)."""
    take = b.bic < a.bic
    params = tuple(
        np.where(take[:, None], pb, pa) for pa, pb in zip(a.params, b.params, strict=True)
    )
    return _Sweep(
        a.first,
        (params[0], params[1], params[2]),
        np.where(take, b.converged, a.converged),
        np.minimum(a.bic, b.bic),
    )


def fit_mixtures(
    sets: Sequence[NDArray[np.float64]], config: MixtureConfig | None = None
) -> list[Mixture]:
    """Fit a 1-D GMM to each sample set, cold, as :func:`fit_sweeps` does (a fitter).

    >>> one, two = fit_mixtures([np.array([2.0, 2.0]), np.repeat([0.0, 5.0], [3, 1])])
    >>> one.means.tolist(), one.stds.tolist(), len(one.bic)
    ([2.0], [0.0136], 1)
    >>> two.components, np.round(two.means, 9).tolist(), np.round(two.weights, 9).tolist()
    (2, [0.0, 5.0], [0.75, 0.25])

    Raises:
        ValueError: A set is empty or holds a non-finite value, or ``config`` has no
            positive floor or no component to try.
    """
    return fit_sweeps(sets, config)[0]


def fit_mixture_batched(
    samples: NDArray[np.float64], config: MixtureConfig | None = None
) -> Mixture:
    """Fit one set as :func:`~pipeline.model.mixture.fit_mixture` does (a ``fitter``).

    Raises:
        ValueError: ``samples`` is empty or holds a non-finite value, or ``config`` has
            no positive floor or no component to try.
    """
    return fit_mixtures([samples], config)[0]
