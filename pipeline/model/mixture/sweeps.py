"""Every N of a sweep for a group of sets: cold from the starts, or warm from before.

A cold fit races the two starts of :mod:`pipeline.model.mixture.starts` for each N; a
warm fit (the learning scenarios, a set grown by a few samples) starts each N's EM from
the set's previous fit with N, which :class:`SweepFits` keeps.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np

from pipeline.model.mixture import MixtureConfig
from pipeline.model.mixture import kernel as em_kernel
from pipeline.model.mixture.em import _RACE, _batched_em, _e_step, _race, _Sweep, _sweep
from pipeline.model.mixture.groups import FloatArray, IntArray, _Group
from pipeline.model.mixture.starts import _dp_partitions, _hard_start, _lloyd

# Warm starts (fit_sweeps): a set is also fitted cold while it has fewer samples than
# this (small sets are cheap, and their optimum still moves a lot), and again each time
# it has grown by this factor since its last cold fit; the better fit of each N is
# kept. Warm starts alone stay in the optimum they first found and fall short of the
# quality bar; with these refits `make bench` measures 98.6% of BICs no worse than
# scikit-learn's. 10 and 1.5 cost a fifth less, but a step of the pouring scenario of
# tests/model/test_learning.py then falls to 91%.
_COLD_BELOW: Final = 20


_REFIT_GROWTH: Final = 1.25


# In a warm fit, an N whose BIC was this far above the set's best is only rescored. A
# few new samples move a BIC by a few units; 10 is "very strong" evidence against a
# model on Kass and Raftery's scale, so such an N does not become the best in one step.
_HOPELESS: Final = 10.0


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
    if compiled:  # every N in one call: the loop below costs more in numpy than EM does
        top = np.minimum(group.distinct, config.max_components)
        (w, m, v), log_ls, converged_all = em_kernel.warm_sweep(
            group.values,
            group.counts,
            group.distinct,
            (weights, means, variances, earlier_log_l),
            top,
            hopeful,
            (new_values, new_counts, lengths),
            (config.tol, config.max_iter, config.min_std**2, _RACE),
        )
        return [
            _sweep(
                group,
                first,
                (
                    (w[first:, k - 1, :k], m[first:, k - 1, :k], v[first:, k - 1, :k]),
                    log_ls[first:, k - 1],
                    converged_all[first:, k - 1],
                ),
            )
            for k in range(1, max_k + 1)
            for first in [int(np.searchsorted(group.distinct, k))]
        ]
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
            )
            for out, p in zip(params, fitted, strict=True):
                out[refit] = p
        kept = ~refit
        if kept.any():
            r = rows[kept]
            old = (start[0][kept], start[1][kept], start[2][kept])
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
