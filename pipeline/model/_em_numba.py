"""numba kernels of :mod:`pipeline.model.em_kernel` (imports numba: import lazily).

Module-level functions, so that numba's on-disk cache (``cache=True``) finds them again
in the next process instead of compiling them anew.
"""

# ruff: noqa: ANN001, ANN202, PLR0913, PLR0917
import math

import numba
import numpy as np

from pipeline.model.em_kernel import (
    _FLOOR_DENSITY as floor_density,
    _HALF_LOG_2PI as half_log_2pi,
    _LOG_FLOOR as log_floor,
    _TINY as tiny,
    _UNDERFLOW as underflow,
)


@numba.njit(cache=True, nogil=True)
def step(x, c, length, w, m, v, out_w, out_m, out_v, q, d, total, floor, update):
    # One E-step of the model (w, m, v) on x[:length] with counts c; with update,
    # the M-step's parameters go to out_*. Returns the log-likelihood.
    k = w.shape[0]
    a = np.empty(k)
    b = np.empty(k)
    e = np.empty(k)
    for j in range(k):
        a[j] = -0.5 / v[j]
        b[j] = m[j] / v[j]
        e[j] = -0.5 * m[j] * b[j] - 0.5 * math.log(v[j]) + math.log(w[j])
    lost = False
    for i in range(length):
        xi = x[i]
        xx = xi * xi
        t = 0.0
        for j in range(k):
            p = a[j] * xx + b[j] * xi + e[j]
            q[j, i] = p
            dens = math.exp(p) if p > log_floor else floor_density
            d[j, i] = dens
            t += dens
        total[i] = t
        if t < underflow:
            lost = True
    log_l = 0.0
    if lost:  # log-sum-exp: the largest term of each sample becomes exp(0) = 1
        for i in range(length):
            top = q[0, i]
            for j in range(1, k):
                top = max(top, q[j, i])
            t = 0.0
            for j in range(k):
                p = q[j, i] - top
                dens = math.exp(p) if p > log_floor else floor_density
                d[j, i] = dens
                t += dens
            total[i] = t
            log_l += c[i] * top
    n = 0.0
    for i in range(length):
        log_l += c[i] * math.log(total[i])
        n += c[i]
    log_l -= half_log_2pi * n
    if not update:
        return log_l
    s0 = np.zeros(k)
    s1 = np.zeros(k)
    s2 = np.zeros(k)
    for i in range(length):
        xi = x[i]
        xx = xi * xi
        share = c[i] / total[i]
        for j in range(k):
            r = d[j, i] * share
            s0[j] += r
            s1[j] += r * xi
            s2[j] += r * xx
    norm = 0.0
    for j in range(k):
        nk = s0[j] + tiny
        mean = s1[j] / nk
        out_m[j] = mean
        out_v[j] = max(s2[j] / nk - mean * mean, 0.0) + floor
        out_w[j] = nk
        norm += nk
    for j in range(k):
        out_w[j] /= norm
    return log_l

@numba.njit(cache=True, nogil=True)
def em(values, counts, distinct, rows, owner, w0, m0, v0, tol, max_iter, floor, race):
    models, k = w0.shape
    length = values.shape[1]
    w = w0.copy()
    m = m0.copy()
    v = v0.copy()
    nw = np.empty(k)
    nm = np.empty(k)
    nv = np.empty(k)
    q = np.empty((k, length))
    d = np.empty((k, length))
    total = np.empty(length)
    log_l = np.full(models, -np.inf)
    first = np.full(models, -np.inf)
    converged = np.zeros(models, dtype=np.bool_)
    running = np.ones(models, dtype=np.bool_)
    previous = np.full(models, -np.inf)
    # The first iterations of every start, then the race among the starts of a fit.
    for r in range(models):
        s = rows[r]
        x, c, size = values[s], counts[s], distinct[s]
        n = 0.0
        for i in range(size):
            n += c[i]
        for _ in range(min(race, max_iter)):
            ll = step(x, c, size, w[r], m[r], v[r], nw, nm, nv, q, d, total, floor, True)
            w[r], m[r], v[r] = nw, nm, nv
            mean = ll / n
            if abs(mean - previous[r]) < tol:
                converged[r] = True
            previous[r] = mean
            first[r] = ll
            if converged[r]:
                break
    if race >= 1 and max_iter >= race:
        lead = 0
        for r in range(1, models + 1):
            if r == models or owner[r] != owner[lead]:
                best = lead
                for o in range(lead + 1, r):
                    if first[o] > first[best]:
                        best = o
                for o in range(lead, r):
                    if o != best:
                        running[o] = False
                        converged[o] = False
                lead = r
    for r in range(models):
        if not running[r]:
            continue
        s = rows[r]
        x, c, size = values[s], counts[s], distinct[s]
        n = 0.0
        for i in range(size):
            n += c[i]
        if not converged[r]:
            for _ in range(min(race, max_iter), max_iter):
                ll = step(x, c, size, w[r], m[r], v[r], nw, nm, nv, q, d, total, floor, True)
                w[r], m[r], v[r] = nw, nm, nv
                mean = ll / n
                if abs(mean - previous[r]) < tol:
                    converged[r] = True
                    break
                previous[r] = mean
        log_l[r] = step(x, c, size, w[r], m[r], v[r], nw, nm, nv, q, d, total, floor, False)
    return w, m, v, log_l, converged

@numba.njit(cache=True, nogil=True)
def log_likelihoods(values, counts, distinct, rows, w, m, v):
    models, k = w.shape
    length = values.shape[1]
    scratch = np.empty(k)
    q = np.empty((k, length))
    d = np.empty((k, length))
    total = np.empty(length)
    out = np.empty(models)
    for r in range(models):
        s = rows[r]
        out[r] = step(
            values[s], counts[s], distinct[s], w[r], m[r], v[r],
            scratch, scratch, scratch, q, d, total, 1.0, False,
        )  # fmt: skip
    return out

