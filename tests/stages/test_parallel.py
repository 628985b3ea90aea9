"""run_parallel and parallel_map: the same ordered results here, in processes and on Dask.

Work items run in spawned worker processes or on the workers of a local Dask cluster
(``dask_scheduler`` in conftest), so the functions they call are module-level ones, here
or in ttm-pipe, as they must be to pickle. A pool of worker processes costs a second or
two to start, so each test here starts at most one.
"""

from __future__ import annotations

import functools
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from pipeline.errors import InputError, UsageError
from pipeline.io.keypoints import read_keypoints
from pipeline.stages.parallel import default_jobs, parallel_map, run_parallel

ITEMS = tuple(range(8))
SQUARES = [n * n for n in ITEMS]


def square_and_pid(n: int) -> tuple[int, int]:
    """Return n squared and the id of the process that computed it, after a pause.

    The pause shrinks as n grows, so that with two workers later items tend to finish
    before earlier ones.
    """
    time.sleep(0.01 * (len(ITEMS) - n))
    return n * n, os.getpid()


class Pickled:
    """A payload that counts how often this process pickles it."""

    times = 0

    def __reduce__(self) -> tuple[type[Pickled], tuple[()]]:
        Pickled.times += 1
        return Pickled, ()


def square_with(_payload: Pickled, n: int) -> tuple[int, int]:
    """:func:`square_and_pid`, bound to a payload as a scenario's data is."""
    return square_and_pid(n)


def touch_or_fail(path: Path) -> None:
    """Raise an InputError for a path named ``fail``; otherwise pause, then create it."""
    if path.name == "fail":
        raise InputError(path, "cannot be touched", "item 0")
    time.sleep(0.05)
    path.touch()


def recorder() -> tuple[list[tuple[int, tuple[int, int]]], Callable[[int, tuple[int, int]], None]]:
    arrived: list[tuple[int, tuple[int, int]]] = []
    return arrived, lambda index, result: arrived.append((index, result))


def test_default_jobs_is_the_number_of_cores_this_process_may_use() -> None:
    assert default_jobs() == len(os.sched_getaffinity(0))
    assert default_jobs() >= 1


def test_one_job_runs_every_item_in_this_process_in_order() -> None:
    arrived, on_result = recorder()
    results = run_parallel(square_and_pid, ITEMS, jobs=1, on_result=on_result)
    assert results == [(s, os.getpid()) for s in SQUARES]
    assert arrived == list(enumerate(results))


def test_two_jobs_give_the_results_of_one_in_item_order_from_two_workers() -> None:
    arrived, on_result = recorder()
    results = run_parallel(square_and_pid, ITEMS, jobs=2, on_result=on_result)
    assert [square for square, _ in results] == SQUARES
    workers = {pid for _, pid in results}
    assert os.getpid() not in workers
    assert 1 <= len(workers) <= 2
    # Each result was reported once, with its index, as it arrived (in any order).
    assert len(arrived) == len(ITEMS)
    assert sorted(arrived) == list(enumerate(results))


def test_the_function_goes_to_each_worker_once_not_with_every_item() -> None:
    # A learning scenario's function carries the whole prepared dataset.
    Pickled.times = 0
    results = run_parallel(functools.partial(square_with, Pickled()), ITEMS, jobs=2)
    assert [square for square, _ in results] == SQUARES
    assert Pickled.times == 2  # once per worker, not 8 times


def test_a_single_item_runs_in_this_process_whatever_the_jobs() -> None:
    assert run_parallel(square_and_pid, [3], jobs=2) == [(9, os.getpid())]


def test_no_items_give_no_results() -> None:
    assert run_parallel(square_and_pid, [], jobs=2) == []


def test_an_error_in_a_worker_reaches_the_caller_and_the_items_not_started_are_cancelled(
    tmp_path: Path,
) -> None:
    items = [tmp_path / "fail", *(tmp_path / f"item_{i:02d}" for i in range(30))]
    with pytest.raises(InputError) as caught:
        run_parallel(touch_or_fail, items, jobs=2)
    # Raised in a worker, pickled across: the same class, fields, message and exit status.
    error = caught.value
    assert (error.path, error.reason, error.record) == (items[0], "cannot be touched", "item 0")
    assert str(error) == f"{items[0]}: item 0: cannot be touched"
    assert error.exit_code == 2
    # The items a worker had taken before the error still ran; the rest did not.
    assert len(list(tmp_path.iterdir())) < 10


@pytest.mark.parametrize("jobs", [0, -1])
def test_fewer_than_one_job_is_a_usage_error(jobs: int) -> None:
    message = f"^jobs must be at least 1, got {jobs}$"  # the CLI says --jobs
    with pytest.raises(UsageError, match=message):
        run_parallel(square_and_pid, ITEMS, jobs=jobs)
    with pytest.raises(UsageError, match=message):
        parallel_map(jobs)


def test_parallel_map_is_an_ordered_map_that_reports_each_result() -> None:
    arrived, on_result = recorder()
    results = parallel_map(jobs=1)(square_and_pid, ITEMS, on_result=on_result)
    assert results == [(s, os.getpid()) for s in SQUARES]
    assert arrived == list(enumerate(results))


# --- Dask --------------------------------------------------------------------------------


def test_a_dask_cluster_gives_the_results_of_a_local_run(dask_scheduler: str) -> None:
    arrived, on_result = recorder()
    results = run_parallel(square_and_pid, ITEMS, scheduler=dask_scheduler, on_result=on_result)
    assert [square for square, _ in results] == SQUARES
    assert os.getpid() not in {pid for _, pid in results}
    assert sorted(arrived) == list(enumerate(results))


def test_the_function_goes_to_a_dask_cluster_once_not_with_every_task(dask_scheduler: str) -> None:
    Pickled.times = 0
    bound = functools.partial(square_with, Pickled())
    results = run_parallel(bound, ITEMS, scheduler=dask_scheduler)
    assert [square for square, _ in results] == SQUARES
    assert Pickled.times == 1  # scattered once, not 8 times


def test_parallel_map_on_a_dask_cluster_is_the_same_ordered_map(dask_scheduler: str) -> None:
    results = parallel_map(scheduler=dask_scheduler)(square_and_pid, ITEMS)
    assert [square for square, _ in results] == SQUARES


def test_an_input_error_on_a_dask_worker_reaches_the_caller_with_its_fields(
    dask_scheduler: str, tmp_path: Path
) -> None:
    missing = tmp_path / "a.parquet"
    with pytest.raises(InputError) as caught:
        run_parallel(read_keypoints, [missing], scheduler=dask_scheduler)
    assert str(caught.value) == f"{missing}: no such file"
    assert (caught.value.path, caught.value.record) == (missing, None)


def test_an_unreachable_scheduler_is_a_usage_error_naming_it() -> None:
    began = time.perf_counter()
    with pytest.raises(
        UsageError, match=r"^scheduler tcp://127\.0\.0\.1:1: no Dask scheduler reached: "
    ):
        run_parallel(square_and_pid, ITEMS, scheduler="tcp://127.0.0.1:1", connect_timeout=0.5)
    assert time.perf_counter() - began < 5


def test_a_scheduler_address_without_a_port_is_a_usage_error_naming_it() -> None:
    with pytest.raises(UsageError, match=r"^scheduler nowhere: no Dask scheduler reached: "):
        run_parallel(square_and_pid, ITEMS, scheduler="nowhere")


def test_a_scheduler_without_distributed_installed_names_the_extra(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` fails
    with pytest.raises(UsageError) as caught:
        run_parallel(square_and_pid, ITEMS, scheduler="tcp://127.0.0.1:8786")
    assert caught.value.flagged() == (
        "--scheduler needs the cluster extra: pip install 'ttm-pipe[cluster]'"
    )
