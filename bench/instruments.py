"""What the benchmark measures with: a stopwatch and timed stand-ins for the library's calls.

The learner's parts are timed where it calls them: :func:`instrumented` binds the names
:mod:`pipeline.model.evaluation.learning` calls (``fit_sweep_table``,
``allen_degrees_of_components``, the
``GreedyAssigner`` it makes per method) and inference's ``find_subtasks`` to timed
wrappers of the same functions for the length of a block, so that the library's own
code path runs, unchanged, and the bench reads the seconds off. The fit of (a) is timed through
``fit_apkm``'s ``map`` argument (:class:`TimedMap`), which runs the fitter calls and
nothing else.
"""

from __future__ import annotations

import contextlib
import resource
import time
from collections import Counter, defaultdict
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from types import ModuleType
from typing import ParamSpec, TypeVar

import numpy as np
from numpy.typing import NDArray

from pipeline.model.constraints import inference
from pipeline.model.constraints.inference import DEFAULT_TAU, GreedyAssigner, find_subtasks
from pipeline.model.constraints.task import STTC, Dropped, PairDegrees
from pipeline.model.evaluation import learning
from pipeline.model.mixture import MixtureConfig
from pipeline.model.mixture.batched import FitState, MixtureTable, fit_sweep_table
from pipeline.model.relations.fuzzy import allen_degrees_of_components

__all__ = ["Stopwatch", "TimedMap", "instrumented", "patched", "peak_kib", "plans_of"]

P = ParamSpec("P")
R = TypeVar("R")
T = TypeVar("T")


class Stopwatch:
    """Wall time (s) summed per label, read off in laps."""

    def __init__(self) -> None:
        self.seconds: defaultdict[str, float] = defaultdict(float)
        self._last: dict[str, float] = {}

    @contextlib.contextmanager
    def timing(self, label: str) -> Iterator[None]:
        """Add the block's wall time to ``label``."""
        start = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[label] += time.perf_counter() - start

    def wrap(self, label: str, function: Callable[P, R]) -> Callable[P, R]:
        """``function``, each call timed under ``label``."""

        def timed(*args: P.args, **kwargs: P.kwargs) -> R:
            with self.timing(label):
                return function(*args, **kwargs)

        return timed

    def lap(self) -> defaultdict[str, float]:
        """The seconds per label since the last lap (0 for a label not timed since).

        >>> watch = Stopwatch()
        >>> with watch.timing("fit"):
        ...     pass
        >>> watch.lap()["fit"] > 0.0, watch.lap()["fit"], watch.lap()["degrees"]
        (True, 0.0, 0.0)
        """
        now = dict(self.seconds)
        lap = defaultdict(float, {k: v - self._last.get(k, 0.0) for k, v in now.items()})
        self._last = now
        return lap


@contextlib.contextmanager
def patched(module: ModuleType, **replacements: Callable[..., object]) -> Iterator[None]:
    """Bind ``module``'s names to ``replacements`` for the block, then restore them.

    A name the module does not have raises AttributeError: were the library to stop
    calling a function by that name, the bench would otherwise time nothing and
    report zeros.

    >>> import math
    >>> with patched(math, sqrt=lambda x: -1.0):
    ...     math.sqrt(4.0)
    -1.0
    >>> math.sqrt(4.0)
    2.0
    """
    originals = {name: getattr(module, name) for name in replacements}
    for name, replacement in replacements.items():
        setattr(module, name, replacement)
    try:
        yield
    finally:
        for name, original in originals.items():
            setattr(module, name, original)


def plans_of(before: FitState | None, after: FitState) -> list[str]:
    """How :func:`~pipeline.model.mixture.batched.fit_sweep_table` fitted each set.

    ``before`` is what the sets' fits started from (``None``: no warm start), ``after``
    what it returned (``tried`` 0: a set of one value, which needs no EM).
    """
    plans = []
    earlier = before.tried.tolist() if before is not None else [0] * len(after.n)
    for tried_before, tried, cold_n, n in zip(
        earlier, after.tried.tolist(), after.cold_n.tolist(), after.n.tolist(), strict=True
    ):
        if tried == 0:
            plans.append("one value")
        elif tried_before != tried:
            plans.append("cold")  # a new set, warm starts off, or a sweep grown longer
        elif cold_n == n:
            plans.append("cold + warm")  # a small set, or one grown by _REFIT_GROWTH since
        else:
            plans.append("warm")
    return plans


@contextlib.contextmanager
def instrumented(watch: Stopwatch, plans: Counter[str]) -> Iterator[None]:
    """Time the calls a :class:`~pipeline.model.evaluation.learning.Learner` makes, for the block.

    The labels are ``fit``, ``degrees``, ``assign`` and ``subtasks``; ``plans`` counts
    how each set given to ``fit_sweep_table`` was fitted (:func:`plans_of`).
    """

    def fit(
        sets: Sequence[NDArray[np.float64]],
        config: MixtureConfig | None = None,
        previous: FitState | None = None,
        *,
        compiled: bool = False,
    ) -> tuple[MixtureTable, FitState]:
        with watch.timing("fit"):
            found = fit_sweep_table(sets, config, previous, compiled=compiled)
        plans.update(plans_of(previous, found[1]))
        return found

    class TimedAssigner(GreedyAssigner):
        """The learner's assigner (one per method), each ``assign`` timed."""

        def assign(
            self, degrees: Sequence[PairDegrees], tau: float = DEFAULT_TAU
        ) -> tuple[tuple[STTC, ...], tuple[Dropped, ...]]:
            with watch.timing("assign"):
                return super().assign(degrees, tau)

    # The learner's subtasks are found where its STTCs are (symbolic_constraints).
    with (
        patched(
            learning,
            fit_sweep_table=fit,
            allen_degrees_of_components=watch.wrap("degrees", allen_degrees_of_components),
            GreedyAssigner=TimedAssigner,
        ),
        patched(inference, find_subtasks=watch.wrap("subtasks", find_subtasks)),
    ):
        yield


class TimedMap:
    """A serial :class:`~pipeline.model.apkm.Mapper` that times the calls it makes (s)."""

    def __init__(self) -> None:
        self.seconds = 0.0

    def __call__(
        self,
        function: Callable[[T], R],
        items: Sequence[T],
        /,
        on_result: Callable[[int, R], None] | None = None,
    ) -> list[R]:
        """``[function(x) for x in items]``, timed."""
        results = []
        for index, item in enumerate(items):
            start = time.perf_counter()
            results.append(result := function(item))
            self.seconds += time.perf_counter() - start
            if on_result is not None:
                on_result(index, result)
        return results


def peak_kib() -> int:
    """This process's peak resident memory (KiB): VmHWM of its own address space.

    ``ru_maxrss`` does as well in the parent, but not in a spawned child: Linux carries
    the high-water mark of the address space a process had before exec (the parent's,
    at fork) over to the new one.
    """
    with contextlib.suppress(OSError):
        for line in Path("/proc/self/status").read_text(encoding="ascii").splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
