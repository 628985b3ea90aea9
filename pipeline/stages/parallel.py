"""Run independent work items in parallel: worker processes here, or a Dask cluster.

:func:`run_parallel` is the one place that starts processes or talks to a scheduler;
:func:`parallel_map` wraps it as the model's :class:`~pipeline.model.apkm.Mapper`. The
results come back in item order, whatever the order in which they complete, and the
items are the caller's (``fit`` cuts fixed chunks of pairs), so a result does not depend
on the number of jobs.

Worker processes are *spawned*, not forked: while the main process waits, rich runs its
live display in a thread, and a forked child inherits every lock of the parent's threads
in whatever state it was (POSIX allows such a child only async-signal-safe calls until
it execs). Spawning costs each worker an interpreter start and the imports of ttm-pipe,
a second or two, which is why one job (or one item) runs in this process, without a pool.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Final, TypeVar, cast

from threadpoolctl import threadpool_limits

from pipeline.errors import UsageError
from pipeline.model.apkm import Mapper

__all__ = ["CONNECT_TIMEOUT_S", "default_jobs", "parallel_map", "run_parallel"]

T = TypeVar("T")
R = TypeVar("R")

CONNECT_TIMEOUT_S: Final = 10.0
"""Seconds to wait for a Dask scheduler to answer (Dask retries a refused connection)."""

_CLUSTER_EXTRA: Final = "scheduler needs the cluster extra: pip install 'ttm-pipe[cluster]'"

# What BLAS (OpenBLAS, MKL) and OpenMP read when they load.
_THREAD_VARIABLES: Final = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def default_jobs() -> int:
    """Return the number of cores this process may run on (its CPU affinity, if any).

    >>> default_jobs() >= 1
    True
    """
    if hasattr(os, "sched_getaffinity"):  # Linux: the cores it may be scheduled on (taskset)
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def _checked(jobs: int | None) -> int:
    jobs = default_jobs() if jobs is None else jobs
    if jobs < 1:
        msg = f"jobs must be at least 1, got {jobs}"
        raise UsageError(msg, option="jobs")
    return jobs


def _start_worker(function: Callable[..., object]) -> None:
    """Initialise a worker process: one BLAS and OpenMP thread, and the function it runs.

    By default each library starts a thread per core, so N workers would run N x cores
    threads on the cores: oversubscribed, they take turns and evict each other's caches,
    and the parallel fit gets slower than the serial one. threadpoolctl caps the
    libraries loaded already (numpy's BLAS comes with the pickled function's imports);
    the variables cap those that load later.

    The function arrives here once per worker, not with every item: a learning
    scenario's function carries the whole prepared dataset (4 MB of arrays for the motor
    benchmark, 0.2 s to pickle in the main process and 0.1 s to unpickle), which sent with
    each of 100 scenarios cost the main process a core's worth of pickling for half a
    minute, on a machine whose cores the workers need.
    """
    for name in _THREAD_VARIABLES:
        os.environ[name] = "1"
    threadpool_limits(1)  # type: ignore[no-untyped-call] # threadpoolctl has no annotations
    _worker_function.append(function)


# The function of this worker process (_start_worker), called by _call for each item.
_worker_function: list[Callable[..., object]] = []


def _call(item: object) -> object:
    """Run this worker's function on ``item``."""
    return _worker_function[0](item)


def _here(
    function: Callable[[T], R], items: Sequence[T], on_result: Callable[[int, R], None] | None
) -> list[R]:
    results = []
    # One thread here too: one job is one core, the calls do the same arithmetic as in a
    # worker, and small fits gain (scikit-learn's OpenMP k-means on a few hundred samples
    # spends its time starting threads: the sklearn fit of motor_disassembly took 26 s
    # with one thread, 65-194 s with OpenMP's default of one per core, on a busy 2-core
    # machine).
    with threadpool_limits(1):  # type: ignore[no-untyped-call] # no annotations
        for index, item in enumerate(items):
            results.append(result := function(item))
            if on_result is not None:
                on_result(index, result)
    return results


def _in_processes(
    function: Callable[[T], R],
    items: Sequence[T],
    workers: int,
    on_result: Callable[[int, R], None] | None,
) -> list[R]:
    results: dict[int, R] = {}
    with ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_start_worker,
        initargs=(function,),
    ) as pool:
        futures = {pool.submit(_call, item): index for index, item in enumerate(items)}
        try:
            for future in as_completed(futures):
                index = futures[future]
                results[index] = cast("R", future.result())  # a worker's exception too
                if on_result is not None:
                    on_result(index, results[index])
        except BaseException:
            # Leaving the block waits for the items that run; those not started are dropped.
            for future in futures:
                future.cancel()
            raise
    return [results[index] for index in range(len(items))]


def _call_shared(item: object, function: Callable[..., object]) -> object:
    """Run ``function``, the one scattered to this Dask worker, on ``item``."""
    return function(item)


def _on_cluster(
    function: Callable[[T], R],
    items: Sequence[T],
    address: str,
    on_result: Callable[[int, R], None] | None,
    timeout: float,
) -> list[R]:
    try:
        import distributed  # noqa: PLC0415 - the optional cluster extra, loaded when asked for
    except ImportError as err:
        raise UsageError(_CLUSTER_EXTRA, option="scheduler") from err
    # distributed is typed in part: Client(), as_completed() and cancel() are not annotated.
    try:
        client = distributed.Client(  # type: ignore[no-untyped-call]
            address, timeout=timeout, set_as_default=False
        )
    except (OSError, ValueError) as err:  # nothing answers there; not an address at all
        msg = f"scheduler {address}: no Dask scheduler reached: {err}"
        raise UsageError(msg, option="scheduler") from err
    results: dict[int, R] = {}
    # as_completed gathers the results through the current client: this one, here only.
    with client, client.as_current():
        # The function goes to the workers once (as _start_worker does here), not in
        # the graph of every task: Dask would pickle a scenario's 4 MB with each.
        shared = client.scatter(  # type: ignore[no-untyped-call] # not annotated
            function, broadcast=True, hash=False
        )
        futures = client.map(_call_shared, items, function=shared, pure=False)
        indices = {future.key: index for index, future in enumerate(futures)}
        try:
            arrivals = distributed.as_completed(  # type: ignore[no-untyped-call]
                futures, with_results=True
            )
            for future, result in arrivals:
                index = indices[future.key]
                results[index] = result
                if on_result is not None:
                    on_result(index, result)
        except BaseException:
            client.cancel(futures)  # type: ignore[no-untyped-call]
            raise
    return [results[index] for index in range(len(items))]


def run_parallel(  # noqa: PLR0913 - keyword-only settings of one call
    function: Callable[[T], R],
    items: Sequence[T],
    *,
    jobs: int | None = None,
    scheduler: str | None = None,
    on_result: Callable[[int, R], None] | None = None,
    connect_timeout: float = CONNECT_TIMEOUT_S,
) -> list[R]:
    """Return ``[function(x) for x in items]``, the calls run in parallel.

    Args:
        function: Called once per item. Run elsewhere, it and the items are pickled: it
            must be a module-level function (or a :func:`functools.partial` of one).
        items: The work items.
        jobs: Worker processes on this machine; ``None``: :func:`default_jobs`. With 1
            job, or a single item, the calls run in this process, one after the other.
            Here and in the worker processes, BLAS and OpenMP get one thread (as Dask's
            nanny gives its workers by default).
        scheduler: Address of a Dask scheduler, ``tcp://host:port``: the calls run on
            its workers (which need ttm-pipe installed), and ``jobs`` is not used.
        on_result: Called as ``on_result(index, result)`` in this process as each result
            arrives, in the order they complete: to advance progress, or to checkpoint.
        connect_timeout: Seconds to wait for the scheduler.

    Raises:
        UsageError: ``jobs`` is below 1; ``scheduler`` is given but ``distributed`` is not
            installed, or no scheduler answers there.
        Exception: The first exception raised by a call, as it was raised (the calls not
            started yet are cancelled).

    >>> run_parallel(abs, [-2, 1, -3], jobs=1)
    [2, 1, 3]
    """
    jobs = _checked(jobs)
    if not items:
        return []
    if scheduler is not None:
        return _on_cluster(function, items, scheduler, on_result, connect_timeout)
    if jobs == 1 or len(items) == 1:
        return _here(function, items, on_result)
    return _in_processes(function, items, min(jobs, len(items)), on_result)


def parallel_map(jobs: int | None = None, scheduler: str | None = None) -> Mapper:
    """Return the :class:`~pipeline.model.apkm.Mapper` that maps with :func:`run_parallel`.

    Raises:
        UsageError: ``jobs`` is below 1 (checked now, before any work).

    >>> parallel_map(jobs=1)(abs, [-1, 2])
    [1, 2]
    """
    _checked(jobs)

    def mapper(
        function: Callable[[T], R],
        items: Sequence[T],
        /,
        on_result: Callable[[int, R], None] | None = None,
    ) -> list[R]:
        return run_parallel(function, items, jobs=jobs, scheduler=scheduler, on_result=on_result)

    return mapper
