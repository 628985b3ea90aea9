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
:mod:`pipeline.model.mixture.kernel` instead: the same partitions, EM to the last bits of
its sums. numba's import and cached kernels cost a few tenths of a second a process,
which a single ``fit`` does not win back, so only the learning scenarios use them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final, Literal

import numpy as np
from numpy.typing import NDArray

from pipeline.model.mixture import Mixture, MixtureConfig, bic
from pipeline.model.mixture.em import _batched_em, _bic, _Sweep
from pipeline.model.mixture.groups import FloatArray, IntArray, _Group, _Reduced
from pipeline.model.mixture.sweeps import (
    _COLD_BELOW,
    _REFIT_GROWTH,
    _REFIT_WITHIN,
    FitState,
    SweepFits,
    _fit_group,
    _fit_group_warm,
)

__all__ = [
    "FitState",
    "MixtureTable",
    "SweepFits",
    "fit_mixture_batched",
    "fit_mixtures",
    "fit_sweep_table",
    "fit_sweeps",
]


# The best N of a cold fit goes on until EM gains less than this times tol (see _polish).
_POLISH: Final = 1e-3


@dataclass(frozen=True, slots=True)
class MixtureTable:
    """The chosen mixture of each of S sets, as arrays (what :func:`fit_sweep_table` returns).

    Attributes:
        weights, means, stds: (S, K) for K = ``max_components``: set s's ``k[s]``
            components, sorted by mean, in its first ``k[s]`` columns (seconds); the
            columns beyond hold no component.
        k: (S,) the number of components.
        n: (S,) the number of samples.
        bic: (S, K) the BIC of each N tried, +inf beyond.
        tried: (S,) the largest N tried.
        converged: (S,) whether EM converged for the chosen N.
    """

    weights: FloatArray
    means: FloatArray
    stds: FloatArray
    k: NDArray[np.intp]
    n: NDArray[np.intp]
    bic: FloatArray
    tried: NDArray[np.intp]
    converged: NDArray[np.bool_]

    @classmethod
    def empty(cls, sets: int, top: int) -> MixtureTable:
        """A table of ``sets`` rows to fill."""
        return cls(
            np.zeros((sets, top)),
            np.zeros((sets, top)),
            np.zeros((sets, top)),
            np.zeros(sets, dtype=np.intp),
            np.zeros(sets, dtype=np.intp),
            np.full((sets, top), np.inf),
            np.zeros(sets, dtype=np.intp),
            np.ones(sets, dtype=bool),
        )

    @classmethod
    def of(cls, mixtures: Sequence[Mixture], top: int) -> MixtureTable:
        """The table of ``mixtures`` (each of at most ``top`` components)."""
        table = cls.empty(len(mixtures), top)
        for row, m in enumerate(mixtures):
            k = m.components
            table.weights[row, :k], table.means[row, :k], table.stds[row, :k] = (
                m.weights,
                m.means,
                m.stds,
            )
            table.k[row], table.n[row], table.converged[row] = k, m.n, m.converged
            table.bic[row, : len(m.bic)], table.tried[row] = m.bic, len(m.bic)
        return table

    def mixture(self, row: int) -> Mixture:
        """The :class:`~pipeline.model.mixture.Mixture` of set ``row``."""
        k = int(self.k[row])
        return Mixture(
            self.weights[row, :k],
            self.means[row, :k],
            self.stds[row, :k],
            int(self.n[row]),
            tuple(self.bic[row, : self.tried[row]].tolist()),
            bool(self.converged[row]),
        )


def _results(
    group: _Group,
    sweeps: list[_Sweep],
    cold_n: IntArray,
    config: MixtureConfig,
    into: tuple[MixtureTable, FitState],
) -> None:
    """Fill rows ``group.index`` of ``into``: the mixtures of least BIC, every N's fits.

    ``cold_n[row]`` is the set's sample count at its last cold fit.
    """
    table, state = into
    s_count, top = len(group.index), config.max_components
    scores = np.full((s_count, top), np.inf)
    converged = np.zeros((s_count, top), dtype=bool)
    tables = np.zeros((3, s_count, top, top))
    for k, sweep in enumerate(sweeps, start=1):
        scores[sweep.first :, k - 1] = sweep.bic
        converged[sweep.first :, k - 1] = sweep.converged
        for fits, p in zip(tables, sweep.params, strict=True):
            fits[sweep.first :, k - 1, :k] = p
    tables[1] += group.shift[:, None, None]  # means back to seconds
    tried = np.minimum(group.distinct, len(sweeps))
    picks = np.argmin(scores, axis=1)  # the first on a tie, as fit_mixture
    every = np.arange(s_count)
    # The chosen fit of each set, components sorted by mean (stable, as argsort of the
    # k real ones: the columns beyond k, at +inf, sort last).
    chosen = tables[:, every, picks]
    beyond = np.arange(top)[None, :] > picks[:, None]
    order = np.argsort(np.where(beyond, np.inf, chosen[1]), axis=1, kind="stable")
    weights, means, variances = chosen[:, every[:, None], order]
    rows = group.index
    table.weights[rows], table.means[rows], table.stds[rows] = weights, means, np.sqrt(variances)
    table.k[rows], table.n[rows] = picks + 1, group.n
    table.bic[rows], table.tried[rows] = scores, tried
    table.converged[rows] = converged[every, picks]
    state.n[rows], state.cold_n[rows], state.tried[rows] = group.n, cold_n, tried
    state.weights[rows], state.means[rows], state.variances[rows] = tables
    state.bic[rows] = scores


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
            :mod:`pipeline.model.mixture.kernel` (numba must be installed): the same fits up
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
    if previous is not None and len(previous) != len(sets):
        msg = f"need one previous fit (or None) per set, got {len(previous)} for {len(sets)}"
        raise ValueError(msg)
    earlier = None if previous is None else FitState.of(previous, config.max_components)
    table, state = fit_sweep_table(sets, config, earlier, compiled=compiled)
    fits = [SweepFits(state, row) if state.tried[row] > 0 else None for row in range(len(sets))]
    return [table.mixture(row) for row in range(len(sets))], fits


def fit_sweep_table(
    sets: Sequence[NDArray[np.float64]],
    config: MixtureConfig | None = None,
    previous: FitState | None = None,
    *,
    compiled: bool = False,
) -> tuple[MixtureTable, FitState]:
    """:func:`fit_sweeps` on tables: the mixtures, and every N's fits, as arrays.

    The learner reads its degrees straight off the mixture table and keeps the fits of
    all its sets in one :class:`FitState`: an object per set, made and taken apart
    again at every step, was a fifth of a learning scenario.

    Args:
        sets: As :func:`fit_sweeps`.
        config: As :func:`fit_sweeps`.
        previous: Row i: the earlier fits of set i (``tried`` 0 for none).
        compiled: As :func:`fit_sweeps`.

    Returns:
        The mixture of each set, and its fits for a later warm start (``tried`` 0 for a
        set of one distinct value, whose fit needs no EM).

    Raises:
        ValueError: As :func:`fit_sweeps`.
    """
    config = config or MixtureConfig()
    if not config.min_std > 0 or config.max_components < 1:
        msg = f"need min_std > 0 and max_components >= 1, got {config}"
        raise ValueError(msg)
    arrays = [np.asarray(x, dtype=np.float64).ravel() for x in sets]
    reduced = _Reduced.of(arrays)
    if previous is not None and len(previous.n) != len(sets):
        msg = f"need one previous fit (or none) per set, got {len(previous.n)} for {len(sets)}"
        raise ValueError(msg)
    top = config.max_components
    table = MixtureTable.empty(len(sets), top)
    state = FitState.empty(len(sets), top)
    single = reduced.distinct == 1
    for i in np.flatnonzero(single).tolist():
        x = reduced.values[reduced.offsets[i] : reduced.offsets[i] + 1]
        n = int(reduced.n[i])
        one = Mixture(np.ones(1), x.copy(), np.full(1, config.min_std), n)
        table.weights[i, 0], table.means[i, 0], table.stds[i, 0] = 1.0, x[0], config.min_std
        table.k[i], table.n[i], table.tried[i] = 1, n, 1
        table.bic[i, 0] = bic(np.full(n, x[0]), one)
    # Each set is fitted cold, warm, or both ways keeping the better fit of each N.
    for plan, indices in _plans(reduced, ~single, previous, config).items():
        for group in reduced.groups(indices):
            rows = group.index
            if plan == "cold" or previous is None:  # only cold plans without earlier fits
                earlier, added = FitState.empty(0, top), []
            else:
                earlier = previous.take(rows)
                added = [
                    arrays[i][n:] for i, n in zip(rows.tolist(), earlier.n.tolist(), strict=True)
                ]
            sweeps = _fit_planned(plan, group, earlier, added, config, compiled)
            if plan != "warm":
                sweeps = _polish(group, sweeps, config, compiled=compiled)
            cold_n = earlier.cold_n if plan == "warm" else group.n.astype(np.intp)
            _results(group, sweeps, cold_n, config, (table, state))
    return table, state


_Plan = Literal["cold", "warm", "both"]


def _plans(
    reduced: _Reduced, fitted: NDArray[np.bool_], previous: FitState | None, config: MixtureConfig
) -> dict[_Plan, IntArray]:
    """The sets ``fitted`` selects, by how each is fitted (ascending, as they come).

    Cold: no earlier fits, or a sweep that got longer (more distinct values allow a
    larger N). Warm: at least :data:`_COLD_BELOW` samples, grown by less than
    :data:`_REFIT_GROWTH` since the last cold fit. Both ways: the others.
    """
    if previous is None:
        return {"cold": np.flatnonzero(fitted), "warm": _NONE, "both": _NONE}
    cold = fitted & (previous.tried != np.minimum(config.max_components, reduced.distinct))
    n = reduced.n
    warm = fitted & ~cold & (n >= _COLD_BELOW) & (n < _REFIT_GROWTH * previous.cold_n)
    both = fitted & ~cold & ~warm
    return {
        "cold": np.flatnonzero(cold),
        "warm": np.flatnonzero(warm),
        "both": np.flatnonzero(both),
    }


_NONE: Final = np.zeros(0, dtype=np.intp)


def _fit_planned(  # noqa: PLR0913, PLR0917 - warm fits need the earlier fits and samples
    plan: _Plan,
    group: _Group,
    earlier: FitState,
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
    warm = _fit_group_warm(group, earlier, added, config, compiled)
    cold = _fit_group(group, config, compiled, upto=_contending(warm, len(group.index)))
    return [_better(a, b) for a, b in zip(cold, warm, strict=True)]


def _scores(sweeps: Sequence[_Sweep], size: int) -> FloatArray:
    """(S, N) each set's BIC with N = 1 .. len(sweeps); +inf where a set allows no such N."""
    scores = np.full((size, len(sweeps)), np.inf)
    for k, sweep in enumerate(sweeps, start=1):
        scores[sweep.first :, k - 1] = sweep.bic
    return scores


def _contending(sweeps: Sequence[_Sweep], size: int) -> IntArray:
    """(S,) the largest N of each set whose BIC is within :data:`_REFIT_WITHIN` of its best.

    A refit looks for the optimum warm starts may have missed; an N far behind the
    set's best in its warm fit would need a cold fit that much better to matter.
    """
    scores = _scores(sweeps, size)
    near = scores <= scores.min(axis=1, keepdims=True) + _REFIT_WITHIN
    largest: IntArray = (near.shape[1] - np.argmax(near[:, ::-1], axis=1)).astype(np.intp)
    return largest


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
    picks = np.argmin(_scores(sweeps, len(group.index)), axis=1)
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
        refit = _bic(log_l, k, group.n[chosen + sweep.first])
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
