"""numba kernels of :mod:`pipeline.model.mixture.kernel` (imports numba: import lazily).

Module-level functions, so that numba's on-disk cache (``cache=True``) finds them again
in the next process instead of compiling them anew.
"""

# Compiled loops, untyped for numba and long by nature (one pass does what numpy does
# in many): ruff's annotation, size and complexity rules do not apply here.
# mypy: disallow-untyped-defs=False
# ruff: noqa: ANN001, ANN202, C901, FBT003, PLR0912, PLR0913, PLR0915, PLR0917
import math

import numba
import numpy as np

# As in mixture.em: the clip of log densities, the density below which a sample
# is redone in log space, sklearn's epsilon on responsibility sums.
LOG_FLOOR = -600.0
FLOOR_DENSITY = math.exp(LOG_FLOOR)
UNDERFLOW = math.exp(-550.0)
TINY = 10.0 * float(np.finfo(np.float64).eps)
HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


@numba.njit(cache=True, nogil=True)
def step(x, c, length, w, m, v, out_w, out_m, out_v, lo, hi, d, total, floor, update, a, b, e):
    # One E-step of the model (w, m, v) on x[:length] (ascending) with counts c; with
    # update, the M-step's parameters go to out_*. Returns the log-likelihood. lo, hi,
    # d, total, a, b and e are the caller's scratch: an allocation per call costs as
    # much as the arithmetic of a small set's step.
    #
    # Component j's log density exceeds the clip at -600 only where (x - m)^2 <
    # 2 v (600 + ln w - ln(v) / 2): a run lo[j] .. hi[j] of the sorted values, found by
    # bisection. Outside it the clipped density, e^-600, is left out of every sum: beside
    # a total of at least e^-550 it changes nothing a double can hold.
    k = w.shape[0]
    for j in range(k):
        a[j] = -0.5 / v[j]
        b[j] = m[j] / v[j]
        e[j] = -0.5 * m[j] * b[j] - 0.5 * math.log(v[j]) + math.log(w[j])
        reach = 2.0 * v[j] * (-LOG_FLOOR + math.log(w[j]) - 0.5 * math.log(v[j]))
        if reach > 0.0:
            r = math.sqrt(reach) * (1.0 + 1e-9) + 1e-12
            lo[j] = np.searchsorted(x[:length], m[j] - r)
            hi[j] = np.searchsorted(x[:length], m[j] + r, side="right")
        else:
            lo[j] = 0
            hi[j] = 0
    for i in range(length):
        total[i] = 0.0
    for j in range(k):
        for i in range(lo[j], hi[j]):
            xi = x[i]
            p = a[j] * xi * xi + b[j] * xi + e[j]
            dens = math.exp(p) if p > LOG_FLOOR else FLOOR_DENSITY
            d[j, i] = dens
            total[i] += dens
    lost = False
    for i in range(length):
        if total[i] < UNDERFLOW:
            lost = True
            break
    log_l = 0.0
    if lost:  # log-sum-exp over every cell: the largest term of each sample becomes 1
        for j in range(k):
            lo[j] = 0
            hi[j] = length
        for i in range(length):
            xi = x[i]
            top = a[0] * xi * xi + b[0] * xi + e[0]
            for j in range(1, k):
                top = max(top, a[j] * xi * xi + b[j] * xi + e[j])
            t = 0.0
            for j in range(k):
                p = a[j] * xi * xi + b[j] * xi + e[j] - top
                dens = math.exp(p) if p > LOG_FLOOR else FLOOR_DENSITY
                d[j, i] = dens
                t += dens
            total[i] = t
            log_l += c[i] * top
    n = 0.0
    for i in range(length):
        log_l += c[i] * math.log(total[i])
        n += c[i]
    log_l -= HALF_LOG_2PI * n
    if not update:
        return log_l
    for i in range(length):
        total[i] = c[i] / total[i]  # each value's share of its responsibilities
    norm = 0.0
    for j in range(k):
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for i in range(lo[j], hi[j]):
            xi = x[i]
            r = d[j, i] * total[i]
            s0 += r
            s1 += r * xi
            s2 += r * xi * xi
        nk = s0 + TINY
        mean = s1 / nk
        out_m[j] = mean
        out_v[j] = max(s2 / nk - mean * mean, 0.0) + floor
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
    lo = np.empty(k, dtype=np.intp)
    hi = np.empty(k, dtype=np.intp)
    d = np.empty((k, length))
    total = np.empty(length)
    a = np.empty(k)
    b = np.empty(k)
    e = np.empty(k)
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
            ll = step(
                x, c, size, w[r], m[r], v[r], nw, nm, nv, lo, hi, d, total, floor, True, a, b, e
            )  # fmt: skip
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
                ll = step(
                    x, c, size, w[r], m[r], v[r], nw, nm, nv, lo, hi, d, total, floor, True,
                    a, b, e,
                )  # fmt: skip
                w[r], m[r], v[r] = nw, nm, nv
                mean = ll / n
                if abs(mean - previous[r]) < tol:
                    converged[r] = True
                    break
                previous[r] = mean
        log_l[r] = step(
            x, c, size, w[r], m[r], v[r], nw, nm, nv, lo, hi, d, total, floor, False, a, b, e
        )  # fmt: skip
    return w, m, v, log_l, converged


@numba.njit(cache=True, nogil=True)
def warm_sweep(
    values, counts, distinct, w0, m0, v0, top, hopeful, new_values, new_counts, lengths,
    earlier, tol, max_iter, floor,
):  # fmt: skip
    # sweeps._fit_group_warm for every set s of a group and N = 1 .. top[s] in one call:
    # a hopeful N's EM from its previous fit (w0, m0, v0: (S, K, K), N's in row N - 1),
    # as em runs a fit of one start (no race to run); any other N keeps its
    # fit, its log-likelihood the earlier one plus the added samples'. The same steps on
    # the same numbers as em (and the E-step alone, for the rescored), one model at a
    # time, so the same bits as a call per N.
    sets, size_k = hopeful.shape
    length = max(values.shape[1], new_values.shape[1])
    w = w0.copy()
    m = m0.copy()
    v = v0.copy()
    log_l = np.full((sets, size_k), -np.inf)
    converged = np.ones((sets, size_k), dtype=np.bool_)
    nw = np.empty(size_k)
    nm = np.empty(size_k)
    nv = np.empty(size_k)
    lo = np.empty(size_k, dtype=np.intp)
    hi = np.empty(size_k, dtype=np.intp)
    d = np.empty((size_k, length))
    total = np.empty(length)
    a = np.empty(size_k)
    b = np.empty(size_k)
    e = np.empty(size_k)
    for s in range(sets):
        x, c, size = values[s], counts[s], distinct[s]
        n = 0.0
        for i in range(size):
            n += c[i]
        for k in range(1, top[s] + 1):
            wk, mk, vk = w[s, k - 1, :k], m[s, k - 1, :k], v[s, k - 1, :k]
            ow, om, ov = nw[:k], nm[:k], nv[:k]
            if not hopeful[s, k - 1]:
                gained = step(
                    new_values[s], new_counts[s], lengths[s], wk, mk, vk,
                    ow, om, ov, lo, hi, d, total, 1.0, False, a, b, e,
                )  # fmt: skip
                log_l[s, k - 1] = earlier[s, k - 1] + gained
                continue
            previous = -np.inf
            done = False
            for _ in range(max_iter):
                ll = step(
                    x, c, size, wk, mk, vk, ow, om, ov, lo, hi, d, total, floor, True, a, b, e
                )  # fmt: skip
                wk[:] = ow
                mk[:] = om
                vk[:] = ov
                mean = ll / n
                if abs(mean - previous) < tol:
                    done = True
                    break
                previous = mean
            converged[s, k - 1] = done
            log_l[s, k - 1] = step(
                x, c, size, wk, mk, vk, ow, om, ov, lo, hi, d, total, floor, False, a, b, e
            )  # fmt: skip
    return w, m, v, log_l, converged


@numba.njit(cache=True, nogil=True)
def partitions(atoms, p0, p1, p2, last, max_k, floor):
    # The dynamic programme of mixture._dp_partitions, set by set: for both
    # run costs (k-means, classification likelihood) and k = 1 .. max_k, the best
    # partition of each set's atoms into k runs, as (2, max_k, S, max_k + 1) values of
    # ``atoms`` (k + 1 boundaries in row k - 1). Ties go to the smaller split, as argmin.
    sets, size = atoms.shape
    out = np.zeros((2, max_k, sets, max_k + 1), dtype=np.intp)
    cost = np.full((2, size, size), np.inf)
    best = np.empty(size)
    new = np.empty(size)
    choice = np.zeros((max_k, size), dtype=np.intp)
    for s in range(sets):
        for j in range(size):
            for i in range(size):
                w = p0[s, j] - p0[s, i]
                if i < j and w > 0:
                    s1 = p1[s, j] - p1[s, i]
                    sse = max(p2[s, j] - p2[s, i] - s1 * s1 / w, 0.0)
                    variance = sse / w + floor
                    like = 0.5 * math.log(variance) + 0.5 * sse / (variance * w) - math.log(w)
                    cost[0, j, i] = sse
                    cost[1, j, i] = like * w
                else:
                    cost[0, j, i] = np.inf
                    cost[1, j, i] = np.inf
        for c in range(2):
            for j in range(size):
                best[j] = np.inf
            best[0] = 0.0
            for k in range(max_k):
                for j in range(size):
                    arg = 0
                    low = best[0] + cost[c, j, 0]
                    for i in range(1, size):
                        t = best[i] + cost[c, j, i]
                        if t < low:
                            low = t
                            arg = i
                    choice[k, j] = arg
                    new[j] = low
                for j in range(size):
                    best[j] = new[j]
            for k in range(1, max_k + 1):
                at = last[s]
                out[c, k - 1, s, k] = atoms[s, at]
                for level in range(k, 0, -1):
                    at = choice[level - 1, at]
                    out[c, k - 1, s, level - 1] = atoms[s, at]
    return out


@numba.njit(cache=True, nogil=True)
def lloyd(values, distinct, p0, p1, bounds, max_iter):
    # mixture._lloyd set by set: Lloyd's iterations on run partitions (M, k + 1)
    # of the sorted values until no boundary moves (or max_iter).
    models, edges = bounds.shape
    k = edges - 1
    out = bounds.copy()
    means = np.empty(k)
    moved = np.empty(edges, dtype=np.intp)
    for s in range(models):
        size = distinct[s]
        b = out[s]
        for _ in range(max_iter):
            for r in range(k):
                means[r] = (p1[s, b[r + 1]] - p1[s, b[r]]) / (p0[s, b[r + 1]] - p0[s, b[r]])
            moved[0] = 0
            moved[k] = size
            top = 0
            for r in range(k - 1):
                middle = 0.5 * (means[r + 1] + means[r])
                cut = np.searchsorted(values[s, :size], middle, side="right")
                cut = min(max(cut, r + 1), size - (k - 1) + r)
                top = max(top, cut - r) if r > 0 else cut - r
                moved[r + 1] = top + r
            same = True
            for r in range(edges):
                if moved[r] != b[r]:
                    same = False
                    b[r] = moved[r]
            if same:
                break
    return out
