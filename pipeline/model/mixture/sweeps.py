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
from pipeline.model.mixture.em import _batched_em, _bic, _e_step, _race, _Sweep, _sweep
from pipeline.model.mixture.groups import BoolArray, FloatArray, IntArray, Params, _Group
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


# A refit (warm and cold both) fits each set cold only up to its largest N whose warm
# BIC is within this of the set's best: a cold fit looks for an optimum the warm start
# missed, and an N that far behind rarely has one. The cold fits of the larger N are
# not only lost for this step: they are the next steps' warm starts. 20 left every
# figure of the clean motor and muesli evaluations (100 scenarios each) as with every
# N refitted, and took a motor scenario from 3.9 to 3.5 s; 10 took it to 3.25 s but
# cost one muesli scenario a false positive at two steps.
_REFIT_WITHIN: Final = 20.0


def _fit_k(
    group: _Group,
    chosen: IntArray,
    candidates: list[IntArray],
    config: MixtureConfig,
    compiled: bool = False,
) -> tuple[Params, FloatArray, BoolArray]:
    """Fit k components to the sets ``chosen`` of ``group`` from each candidate start.

    ``candidates`` are partitions, each (len(chosen), k + 1), in order of preference.

    Returns:
        Per chosen set, the fit of the start that led the race: its parameters, its
        log-likelihood and whether its EM converged.
    """
    stacked = np.stack(candidates)
    # A start that repeats an earlier one would repeat its EM.
    new = np.ones(stacked.shape[:2], dtype=bool)
    for c in range(1, len(candidates)):
        for earlier in range(c):
            new[c] &= np.any(stacked[c] != stacked[earlier], axis=1)
    owner, which = np.nonzero(new.T)  # the models, by set, then by start
    rows = chosen[owner]
    p0, p1, p2 = (p[rows] for p in group.prefix)
    start = _hard_start((p0, p1, p2), stacked[which, owner], config.min_std**2)
    params, log_l, converged = _batched_em(group, rows, start, owner, config, compiled)
    best = ~_race(owner, log_l)  # one per set, in set order
    return (params[0][best], params[1][best], params[2][best]), log_l[best], converged[best]


def _fit_group(
    group: _Group, config: MixtureConfig, compiled: bool = False, upto: IntArray | None = None
) -> list[_Sweep]:
    """Fit every N of every set of ``group``; element N - 1 holds the fits with N.

    With ``upto``, set s is fitted only for N <= ``upto[s]``; its fits with a larger N
    are left out (BIC +inf), for a warm fit to stand in for.
    """
    max_k = int(min(config.max_components, group.distinct[-1]))
    top = max_k if upto is None else int(np.clip(upto.max(), 1, max_k))
    kmeans, likelihood = _dp_partitions(group, top, config.min_std**2, compiled)
    sweeps = []
    for k in range(1, max_k + 1):
        # Sets are sorted by their number of distinct values: those that allow k
        # components are a suffix.
        first = int(np.searchsorted(group.distinct, k))
        tail = np.arange(first, len(group.index))
        chosen = tail if upto is None else tail[upto[first:] >= k]
        if chosen.size == 0:
            sweeps.append(_left_out(group, first, k))
            continue
        if k == 1:  # one component, one partition
            candidates = [kmeans[0][chosen]]
        else:
            candidates = [
                _lloyd(group.rows(chosen), kmeans[k - 1][chosen], compiled=compiled),
                likelihood[k - 1][chosen],
            ]
        fit = _fit_k(group, chosen, candidates, config, compiled)
        if chosen.size == tail.size:
            sweeps.append(_sweep(group, first, fit))
        else:
            sweeps.append(_scattered(group, first, chosen, fit))
    return sweeps


def _left_out(group: _Group, first: int, k: int) -> _Sweep:
    """A sweep of N = k for the sets ``first ..`` that fitted none of them (BIC +inf)."""
    size = len(group.index) - first
    params = (np.full((size, k), 1.0 / k), np.zeros((size, k)), np.ones((size, k)))
    return _Sweep(first, params, np.zeros(size, dtype=bool), np.full(size, np.inf))


def _scattered(
    group: _Group, first: int, chosen: IntArray, fit: tuple[Params, FloatArray, BoolArray]
) -> _Sweep:
    """The sweep of the sets ``first ..`` from the fits of the sets ``chosen`` alone."""
    (weights, means, variances), log_l, converged = fit
    k = weights.shape[1]
    out = _left_out(group, first, k)
    at = chosen - first
    for whole, part in zip(out.params, (weights, means, variances), strict=True):
        whole[at] = part
    out.converged[at] = converged
    out.bic[at] = _bic(log_l, k, group.n[chosen])
    return out


def _fit_group_warm(
    group: _Group,
    previous: FitState,
    added: Sequence[FloatArray],
    config: MixtureConfig,
    compiled: bool = False,
) -> list[_Sweep]:
    """As :func:`_fit_group`, each N's EM started from the set's previous fit with N.

    Row ``row`` of ``previous`` is the earlier fit of set ``row`` of ``group``, with every N the
    set allows now; ``added[row]`` the samples the set gained since (s). An N whose
    previous BIC was more than :data:`_HOPELESS` above the set's best is not refitted:
    its previous fit is scored on the grown set, which bounds its BIC from above; once
    that comes within reach of the best, it is refitted again. Its parameters are those
    its previous log-likelihood was computed with, so only the added samples need an
    E-step: ln L(grown) = ln L(earlier) + ln L(added).
    """
    max_k = int(min(config.max_components, group.distinct[-1]))
    weights, means, variances = previous.weights, previous.means, previous.variances
    bics = previous.bic
    means = means - group.shift[:, None, None]
    hopeful = bics <= bics.min(axis=1, keepdims=True) + _HOPELESS
    # The earlier log-likelihood of each N, back from its BIC, and the added samples
    # as a padded group of their own (ascending, centred as the set).
    earlier_n = previous.n.astype(np.float64)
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
            (config.tol, config.max_iter, config.min_std**2),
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
class FitState:
    """Every N's fit of S sample sets: where the next fits of the grown sets may start.

    One table for all the sets a learner fits, so that a step gathers its starts, and
    keeps its new fits, with one fancy index per array rather than an object per set.

    Attributes:
        n: (S,) number of samples fitted; 0 for a set without fits to start from (one
            distinct value, or never fitted).
        cold_n: (S,) number of samples at the set's last fit from cold starts.
        tried: (S,) the largest N fitted, 0 for none.
        weights, means, variances: (S, K, K) for K = ``max_components``: [s, N - 1]
            holds set s's N components' parameters in its first N columns (means in
            seconds, variances in s^2).
        bic: (S, K) the BIC of each N, +inf beyond the N tried.
    """

    n: IntArray
    cold_n: IntArray
    tried: IntArray
    weights: FloatArray
    means: FloatArray
    variances: FloatArray
    bic: FloatArray

    @classmethod
    def empty(cls, sets: int, top: int) -> FitState:
        """``sets`` sets without fits."""
        none = np.zeros(sets, dtype=np.intp)
        return cls(
            none,
            none.copy(),
            none.copy(),
            np.zeros((sets, top, top)),
            np.zeros((sets, top, top)),
            np.zeros((sets, top, top)),
            np.full((sets, top), np.inf),
        )

    def take(self, rows: IntArray) -> FitState:
        """The sets ``rows``, copied."""
        return FitState(
            self.n[rows],
            self.cold_n[rows],
            self.tried[rows],
            self.weights[rows],
            self.means[rows],
            self.variances[rows],
            self.bic[rows],
        )

    def put(self, rows: IntArray, other: FitState) -> None:
        """Make the sets ``rows`` those of ``other`` (in order)."""
        for name in ("n", "cold_n", "tried", "weights", "means", "variances", "bic"):
            getattr(self, name)[rows] = getattr(other, name)

    def grown(self, sets: int) -> FitState:
        """This state with room for ``sets`` sets, the new ones without fits."""
        more = FitState.empty(sets - len(self.n), self.bic.shape[1])
        return FitState(*(np.concatenate([getattr(self, f), getattr(more, f)]) for f in _FIELDS))

    @classmethod
    def of(cls, fits: Sequence[SweepFits | None], top: int) -> FitState:
        """The state of ``fits`` (each a set's row of some state, or ``None``)."""
        state = cls.empty(len(fits), top)
        for position, f in enumerate(fits):
            if f is not None:
                state.put(np.array([position]), f.state.take(np.array([f.row])))
        return state


_FIELDS: Final = ("n", "cold_n", "tried", "weights", "means", "variances", "bic")


@dataclass(frozen=True, slots=True)
class SweepFits:
    """Every N's fit of one sample set: its row of a :class:`FitState`.

    Attributes:
        state: The fits of the sets the set was fitted with.
        row: The set's row of ``state``.
    """

    state: FitState
    row: int

    @property
    def n(self) -> int:
        """Number of samples fitted."""
        return int(self.state.n[self.row])

    @property
    def cold_n(self) -> int:
        """Number of samples at the last fit from cold starts."""
        return int(self.state.cold_n[self.row])

    @property
    def tried(self) -> int:
        """The largest N fitted."""
        return int(self.state.tried[self.row])

    @property
    def weights(self) -> FloatArray:
        """(K, K): row N - 1 holds the N components' weights in its first N columns."""
        row: FloatArray = self.state.weights[self.row]
        return row

    @property
    def means(self) -> FloatArray:
        """(K, K) as :attr:`weights`, the means (s)."""
        row: FloatArray = self.state.means[self.row]
        return row

    @property
    def variances(self) -> FloatArray:
        """(K, K) as :attr:`weights`, the variances (s^2)."""
        row: FloatArray = self.state.variances[self.row]
        return row

    @property
    def bic(self) -> FloatArray:
        """(K,) the BIC of each N, +inf beyond :attr:`tried`."""
        row: FloatArray = self.state.bic[self.row]
        return row
