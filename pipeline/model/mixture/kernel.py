"""Compiled EM for the batched fitter: one model at a time, fused E- and M-steps.

:mod:`pipeline.model.mixture.batched` runs EM as numpy passes over models x components
x values. Most of that time goes to ``exp`` (scalar in numpy on CPUs without AVX-512)
and to the temporaries and per-call overhead of small batches. Here the same EM is a
loop compiled by numba: each model's E-step, responsibilities and M-step moments in one
pass over its values, with no padding, and a density clipped at e^-600 (where the
numpy code clips too) is taken as that constant without calling ``exp`` (about half of
all cells in the learning scenarios).

The semantics are those of ``_em`` and ``_e_step`` there (variance floor, convergence
on the mean log-likelihood, the race of starts after one iteration, log-space redo of a
model where a sample's density underflows); only the order of floating-point sums
differs, so a fit can differ from the numpy one in the last bits.

numba is imported on first use: a process that never runs EM here does not pay for its
import. Compiled code is cached on disk (``cache=True``), so only the first process
after an install compiles (a few seconds).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["available", "em", "lloyd", "partitions", "warm_sweep"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]

_kernels: dict[str, Any] = {}


def available() -> bool:
    """Whether numba can be imported (the compiled EM can run)."""
    try:
        _compiled()
    except ImportError:
        return False
    return True


def _compiled() -> dict[str, Any]:
    """The compiled kernels, loaded from numba's cache (or compiled) on first use."""
    if not _kernels:
        from pipeline.model.mixture import _numba  # noqa: PLC0415 - lazy: numba's import is slow

        _kernels.update(
            em=_numba.em,
            partitions=_numba.partitions,
            lloyd=_numba.lloyd,
            warm_sweep=_numba.warm_sweep,
        )
    return _kernels


def _run(name: str, *args: Any) -> Any:  # noqa: ANN401 - each kernel returns its own arrays
    """Call kernel ``name``; a Ctrl-C that lands in compiled code stays a KeyboardInterrupt.

    Python's signal handler raises while numba's dispatcher returns, and CPython then
    wraps the pending KeyboardInterrupt in a SystemError ("returned a result with an
    exception set"); where it lands in a helper the compiled code calls back into (numba's
    ``_numba_unpickle``), each compiled frame on the way out wraps the SystemError of the
    one below in another, so the interrupt is at the bottom of a chain of them. The
    command must see the interrupt itself, to stop cleanly.
    """
    try:
        return _compiled()[name](*args)
    except SystemError as err:
        cause = err.__cause__
        while isinstance(cause, SystemError):
            cause = cause.__cause__
        if isinstance(cause, KeyboardInterrupt):
            raise cause from None
        raise


def em(  # noqa: PLR0913, PLR0917 - the arrays of a batch, and EM's three parameters
    values: FloatArray,
    counts: FloatArray,
    distinct: IntArray,
    rows: IntArray,
    owner: IntArray,
    start: tuple[FloatArray, FloatArray, FloatArray],
    tol: float,
    max_iter: int,
    floor: float,
    race: int,
) -> tuple[tuple[FloatArray, FloatArray, FloatArray], FloatArray, BoolArray]:
    """EM on the models ``rows`` of a group, as ``mixture._em``.

    Args:
        values: (S, L) each set's centred distinct values, ascending.
        counts: (S, L) their multiplicities.
        distinct: (S,) how many values of each row are real (the rest is padding).
        rows: (M,) the set of each model.
        owner: (M,) ascending: models with the same owner are starts of one fit, of
            which only the one of highest log-likelihood after ``race`` iterations goes
            on (the first on a tie).
        start: Weights, means and variances, each (M, k).
        tol: Convergence threshold on the change of the mean log-likelihood.
        max_iter: Iterations at most.
        floor: Added to every variance (``min_std**2``).
        race: Iterations before the race.

    Returns:
        The final parameters, their log-likelihoods (-inf for the starts that lost
        the race) and whether EM converged, each per model.
    """
    w, m, v, log_l, converged = _run(
        "em",
        values,
        counts,
        distinct.astype(np.intp),
        rows.astype(np.intp),
        owner.astype(np.intp),
        *(np.ascontiguousarray(p, dtype=np.float64) for p in start),
        float(tol),
        int(max_iter),
        float(floor),
        int(race),
    )
    return (w, m, v), log_l, converged


def warm_sweep(  # noqa: PLR0913, PLR0917 - a group's arrays, its earlier fits, EM's settings
    values: FloatArray,
    counts: FloatArray,
    distinct: IntArray,
    earlier: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
    top: IntArray,
    hopeful: BoolArray,
    added: tuple[FloatArray, FloatArray, IntArray],
    settings: tuple[float, int, float],
) -> tuple[tuple[FloatArray, FloatArray, FloatArray], FloatArray, BoolArray]:
    """Every N's warm fit of every set of a group in one call (``sweeps._fit_group_warm``).

    Args:
        values: (S, L) each set's centred distinct values, ascending.
        counts: (S, L) their multiplicities.
        distinct: (S,) how many values of each row are real.
        earlier: Each set's previous fits, weights, means (centred) and variances, each
            (S, K, K) with N's in row N - 1, and their log-likelihoods (S, K).
        top: (S,) the largest N of each set.
        hopeful: (S, K) the Ns refitted by EM from their previous fit; the others are
            rescored: their earlier log-likelihood plus that of the added samples.
        added: The samples each set gained, (S, A) values (centred, ascending) and
            counts, and (S,) how many.
        settings: ``tol``, ``max_iter`` and the variance floor.

    Returns:
        The fits (S, K, K) each, their log-likelihoods and whether EM converged (S, K).
    """
    w0, m0, v0, earlier_log_l = earlier
    new_values, new_counts, lengths = added
    tol, max_iter, floor = settings
    w, m, v, log_l, converged = _run(
        "warm_sweep",
        values,
        counts,
        distinct.astype(np.intp),
        *(np.ascontiguousarray(p, dtype=np.float64) for p in (w0, m0, v0)),
        top.astype(np.intp),
        np.ascontiguousarray(hopeful, dtype=np.bool_),
        np.ascontiguousarray(new_values, dtype=np.float64),
        np.ascontiguousarray(new_counts, dtype=np.float64),
        lengths.astype(np.intp),
        np.ascontiguousarray(earlier_log_l, dtype=np.float64),
        float(tol),
        int(max_iter),
        float(floor),
    )
    return (w, m, v), log_l, converged


def partitions(
    atoms: IntArray,
    prefix: tuple[FloatArray, FloatArray, FloatArray],
    last: IntArray,
    max_k: int,
    floor: float,
) -> IntArray:
    """The dynamic programme of ``mixture._dp_partitions``, compiled.

    Args:
        atoms: (S, A + 1) each set's atom boundaries (indices of its distinct values).
        prefix: (S, A + 1) each, the prefix sums of counts, x and x**2 at them.
        last: (S,) how many atoms each set has.
        max_k: Largest number of runs.
        floor: ``min_std**2``, in the likelihood cost.

    Returns:
        (2, max_k, S, max_k + 1): for the k-means and the likelihood cost, for k = 1 ..
        ``max_k``, the k + 1 boundaries (in distinct values) of each set's best
        partition into k runs, in the first k + 1 columns.
    """
    found: IntArray = _run(
        "partitions",
        np.ascontiguousarray(atoms, dtype=np.intp),
        *(np.ascontiguousarray(p, dtype=np.float64) for p in prefix),
        np.ascontiguousarray(last, dtype=np.intp),
        int(max_k),
        float(floor),
    )
    return found


def lloyd(
    values: FloatArray,
    distinct: IntArray,
    prefix: tuple[FloatArray, FloatArray],
    bounds: IntArray,
    max_iter: int,
) -> IntArray:
    """``mixture._lloyd`` compiled: Lloyd's iterations on run partitions.

    Args:
        values: (M, L) each model's set's centred distinct values, ascending.
        distinct: (M,) how many of them are real.
        prefix: (M, L + 1) each, prefix sums of counts and of counts x.
        bounds: (M, k + 1) the starting run boundaries.
        max_iter: Iterations at most.
    """
    moved: IntArray = _run(
        "lloyd",
        np.ascontiguousarray(values, dtype=np.float64),
        np.ascontiguousarray(distinct, dtype=np.intp),
        *(np.ascontiguousarray(p, dtype=np.float64) for p in prefix),
        np.ascontiguousarray(bounds, dtype=np.intp),
        int(max_iter),
    )
    return moved
