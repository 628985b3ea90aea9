"""EM for many 1-D mixtures at once, in numpy or in the compiled kernels.

Every model of a batch goes through the same E- and M-steps, vectorised over models x
components x values; the semantics are scikit-learn's (variance floor, convergence on
the mean log-likelihood, the M-step after the last E-step). With ``compiled``,
:mod:`pipeline.model.mixture.kernel` runs the same EM as loops.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np

from pipeline.model.mixture import MixtureConfig
from pipeline.model.mixture import kernel as em_kernel
from pipeline.model.mixture.groups import BoolArray, FloatArray, IntArray, Params, _Group

_HALF_LOG_2PI: Final = 0.5 * math.log(2.0 * math.pi)


_EM_CELLS: Final = 1 << 17  # models x components x values of one EM batch


# EM iterations after which only the leading start of a fit goes on (the first E-step
# compares the starts themselves).
_RACE: Final = 1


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
    splits a fit. With ``compiled``, :func:`pipeline.model.mixture.kernel.em` runs the same EM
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


def _bic(log_l: FloatArray, k: int, n: FloatArray) -> FloatArray:
    """The BIC of k-component fits of log-likelihoods ``log_l`` to sets of ``n`` samples.

    The batched form of :func:`pipeline.model.mixture.bic`: 3k - 1 free parameters.
    """
    bic: FloatArray = -2.0 * log_l + (3 * k - 1) * np.log(n)
    return bic


def _sweep(group: _Group, first: int, fit: tuple[Params, FloatArray, BoolArray]) -> _Sweep:
    """The :class:`_Sweep` of one fit per set ``first ..`` of ``group``."""
    (weights, means, variances), log_l, converged = fit
    k = weights.shape[1]
    return _Sweep(first, (weights, means, variances), converged, _bic(log_l, k, group.n[first:]))
