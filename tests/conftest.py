"""Shared fixtures: demonstrations, and recordings written by the real writer libraries."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import distributed
import pytest
from typer.testing import CliRunner, Result

from pipeline.cli import app
from pipeline.io import writers
from pipeline.model.actions import Observation

S = 1_000_000_000

WriteRecordings = Callable[[Path, Sequence[Observation]], Path]


def _by_demo(observations: Sequence[Observation]) -> dict[str, list[Observation]]:
    demos: dict[str, list[Observation]] = {}
    for obs in observations:
        demos.setdefault(obs.demo_id, []).append(obs)
    return demos


def _one_file_per_demo(
    write: Callable[[Path, list[Observation]], None], suffix: str
) -> WriteRecordings:
    def write_all(directory: Path, observations: Sequence[Observation]) -> Path:
        directory.mkdir(parents=True, exist_ok=True)
        for demo_id, demo in _by_demo(observations).items():
            write(directory / f"{demo_id}{suffix}", demo)
        return directory

    return write_all


def _csv(directory: Path, observations: Sequence[Observation]) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    writers.write_csv(directory / "labels.csv", observations)
    return directory


# Every format extract reads, each written with its own writer library. ROS and MCAP
# formats get one recording per demonstration, as recorders make them.
FORMATS: dict[str, WriteRecordings] = {
    "mcap-ros2": _one_file_per_demo(writers.write_mcap_ros2, ".mcap"),
    "mcap-ros2-string": _one_file_per_demo(
        lambda p, o: writers.write_mcap_ros2(p, o, encoding="string"), ".mcap"
    ),
    "mcap-json": _one_file_per_demo(writers.write_mcap_json, ".mcap"),
    "ros2-sqlite3": _one_file_per_demo(writers.write_ros2_bag, ""),
    "ros2-mcap": _one_file_per_demo(lambda p, o: writers.write_ros2_bag(p, o, storage="mcap"), ""),
    "ros2-string": _one_file_per_demo(
        lambda p, o: writers.write_ros2_bag(p, o, encoding="string"), ""
    ),
    "ros1": _one_file_per_demo(writers.write_ros1_bag, ".bag"),
    "ros1-string": _one_file_per_demo(
        lambda p, o: writers.write_ros1_bag(p, o, encoding="string"), ".bag"
    ),
    "csv": _csv,
}


def pouring_demo(demo_id: str, offset_ns: int = 0) -> list[Observation]:
    """A bimanual pouring demonstration with nanosecond times (left holds, right pours)."""

    def obs(hand: str, verb: str, obj: str, start: float, end: float) -> Observation:
        return Observation(
            demo_id,
            hand,
            verb,
            obj,
            offset_ns + round(start * S) + 7,
            offset_ns + round(end * S) + 7,
        )

    return [
        obs("left", "approach", "cup", 0.0, 1.2),
        obs("left", "lift", "cup", 1.2, 1.9),
        obs("left", "hold", "cup", 1.9, 6.4),
        obs("left", "place", "cup", 6.4, 7.1),
        obs("left", "retreat", "", 7.1, 8.0),
        obs("right", "approach", "milk", 0.3, 1.6),
        obs("right", "lift", "milk", 1.6, 2.2),
        obs("right", "pour", "milk", 2.4, 5.9),
        obs("right", "place", "milk", 6.0, 6.8),
        obs("right", "retreat", "", 6.8, 7.7),
    ]


FUZZ_SUITE = Path(__file__).resolve().parent / "fuzz"


@pytest.hookimpl(tryfirst=True)  # before -m deselects by these marks
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark the fuzz suite ``fuzz`` and every user of a Dask cluster ``cluster``.

    By place and by fixture rather than test by test, so that a new fuzz test or a new
    user of ``dask_scheduler`` stays out of ``make check`` unasked. Here and not in a
    tests/fuzz/conftest.py, whose module name would shadow this one for the fuzz
    modules, which import it as ``conftest``.
    """
    for item in items:
        if item.path.is_relative_to(FUZZ_SUITE):
            item.add_marker(pytest.mark.fuzz)
        if "dask_scheduler" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.cluster)


@pytest.fixture(scope="session", autouse=True)
def _no_timed_progress_lines() -> Iterator[None]:
    """No plain progress lines unless a test asks for them (``TTM_PROGRESS_INTERVAL``).

    They are timed: on a loaded machine a command would print them into the stderr
    that tests compare line by line. tests/stages/test_progress.py sets its own.
    """
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("TTM_PROGRESS_INTERVAL", "inf")
        yield


@pytest.fixture
def demos() -> list[Observation]:
    """Three pouring demonstrations at epoch-like times (ns digits matter)."""
    return [
        obs
        for i, demo_id in enumerate(("demo_01", "demo_02", "demo_03"))
        for obs in pouring_demo(demo_id, 1_700_000_000 * S + i * 20 * S)
    ]


@pytest.fixture
def kit_demo() -> list[Observation]:
    """A demonstration expressible in the KIT format: KIT verbs, no objects, 30 fps frames."""

    def obs(hand: str, verb: str, first: int, last: int) -> Observation:
        return Observation("take_0", hand, verb, "", first * S // 30, last * S // 30)

    return [
        obs("right", "idle", 0, 12),
        obs("right", "approach", 12, 45),
        obs("right", "pour", 45, 90),
        obs("right", "unknown", 90, 93),
        obs("right", "retreat", 93, 120),
        obs("left", "approach", 0, 30),
        obs("left", "hold", 30, 99),
        obs("left", "idle", 99, 120),
    ]


def error_line(result: Result) -> str:
    """Return the one ``error:`` line of a run that failed with exit status 2."""
    assert result.exit_code == 2, result.output
    assert result.stdout == ""
    assert "Traceback" not in result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: ")
    return lines[0]


@pytest.fixture
def cli() -> Callable[..., Result]:
    """Run ``ttm-pipe`` in-process; stdout and stderr are kept apart."""
    runner = CliRunner()

    def run(*args: str | Path) -> Result:
        return runner.invoke(app, [str(a) for a in args])

    return run


@pytest.fixture(scope="session")
def dask_scheduler() -> Iterator[str]:
    """The address of a local Dask cluster of two single-threaded worker processes."""
    # The scheduler serves HTTP even without a dashboard: on port 8787, or with a
    # UserWarning on another one when 8787 is taken. Port 0 is a free one, no warning.
    # distributed's LocalCluster() is not annotated.
    with distributed.LocalCluster(  # type: ignore[no-untyped-call]
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
    ) as cluster:
        yield cluster.scheduler_address
