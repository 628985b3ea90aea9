"""Learning scenarios: the paper's evaluation, demonstrations added one at a time.

The paper evaluates how fast each method learns: a scenario is a random order of D
demonstrations of a dataset, added one by one; after each, the model of those seen so
far is fitted, its STTCs, subtasks and precedences inferred, and the result scored
against the truth (docs/design.md, "Learning scenarios"), for the APKM method and for the
pure-symbolic baseline.

Refitting from scratch at every step would redo almost all the work of the step
before, so :class:`Learner` keeps what a new demonstration does not change:

- the keypoint differences of each demonstration are computed once
  (:func:`prepare`), and a pair's sample sets grow by the new demonstration's block;
- a pair the new demonstration does not hold keeps its mixtures and its degrees;
- the GMMs of a pair that grew start their EM from the previous step's fits
  (:func:`~pipeline.model.mixture.batched.fit_sweep_table`, warm starts), unless
  ``warm_start`` is off or a reference fitter (scikit-learn) is chosen, which fits
  every set cold as ``ttm-pipe fit`` does; with numba installed, in the compiled
  kernels of :mod:`~pipeline.model.mixture.kernel` (a scenario runs long enough to repay
  their load);
- the step's mixtures stay one table of arrays, from which the fuzzy degrees of all
  pairs are read at once (no mixture object per set: :meth:`Learner.mixtures` makes
  them when asked).

Every step's inference is the one of
:func:`~pipeline.model.constraints.inference.infer_constraints` (degrees, greedy
path-consistent STTCs, subtasks), without the SSTTCs, which are not scored.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from pipeline.defaults import METHODS
from pipeline.model.constraints.baseline import frequencies, relation_counts_of
from pipeline.model.constraints.inference import DEFAULT_TAU, GreedyAssigner, symbolic_constraints
from pipeline.model.constraints.task import (
    InferParameters,
    Method,
    PairDegrees,
    TaskConstraints,
    check_fraction,
    check_method,
)
from pipeline.model.differences import keypoint_differences
from pipeline.model.evaluation.scoring import Score, closure_of, score, score_figures
from pipeline.model.evaluation.truth import Truth
from pipeline.model.mixture import BatchFitter, Mixture, MixtureConfig
from pipeline.model.mixture import kernel as em_kernel
from pipeline.model.mixture.batched import FitState, MixtureTable, fit_sweep_table
from pipeline.model.relations.allen import KEYPOINTS, RELATIONS, Keypoints, Relation, check_epsilon
from pipeline.model.relations.fuzzy import (
    DEFAULT_EPSILON,
    Components,
    allen_degrees_of_components,
)

__all__ = [
    "METHODS",
    "Learner",
    "LearningConfig",
    "Prepared",
    "StepResult",
    "prepare",
    "run_scenario",
    "scenario_order",
]


Pair = tuple[str, str]
FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Prepared:
    """A dataset's keypoint differences, cut per demonstration.

    Attributes:
        demos: Demonstration ids, sorted; scenarios index into them.
        blocks: Per demonstration, (a1, a2) with a1 < a2 -> (4, m) differences in
            :data:`~pipeline.model.relations.allen.KEYPOINTS` order, m its observation pairs.
        actions: Per demonstration, the actions it holds.
    """

    demos: tuple[str, ...]
    blocks: tuple[dict[Pair, NDArray[np.float64]], ...]
    actions: tuple[frozenset[str], ...]


def prepare(
    demo: Sequence[str],
    action: Sequence[str],
    start: NDArray[np.float64],
    end: NDArray[np.float64],
) -> Prepared:
    """Cut observations (arrays as in :func:`~pipeline.model.differences.keypoint_differences`).

    >>> p = prepare(["d", "d", "e"], ["a", "b", "a"], np.zeros(3), np.ones(3))
    >>> p.demos, p.blocks[0][("a", "b")].tolist(), p.blocks[1]
    (('d', 'e'), [[0.0], [-1.0], [1.0], [0.0]], {})
    """
    demos = np.asarray(demo)
    actions = np.asarray(action)
    ids = tuple(sorted(set(demos.tolist())))
    blocks, held = [], []
    for d in ids:
        rows = np.flatnonzero(demos == d)
        picked = actions[rows].tolist()
        differences = keypoint_differences([d] * len(rows), picked, start[rows], end[rows])
        blocks.append({p: np.stack([s[k] for k in KEYPOINTS]) for p, s in differences.items()})
        held.append(frozenset(picked))
    return Prepared(ids, tuple(blocks), tuple(held))


def scenario_order(available: int, demos: int, seed: int, scenario: int) -> tuple[int, ...]:
    """The demonstrations of scenario ``scenario``: ``demos`` of ``available``, in order.

    Each scenario draws from its own stream, seeded by (seed, scenario), so a scenario
    is the same whether it runs alone, in another process or among more scenarios.

    >>> scenario_order(5, 3, seed=0, scenario=0) == scenario_order(5, 3, 0, 0)
    True
    >>> sorted(scenario_order(5, 5, 0, 1))
    [0, 1, 2, 3, 4]
    """
    if not 1 <= demos <= available:
        msg = f"a scenario needs 1 to {available} demonstrations, got {demos}"
        raise ValueError(msg)
    rng = np.random.default_rng([seed, scenario])
    return tuple(int(i) for i in rng.permutation(available)[:demos])


@dataclass(frozen=True, slots=True)
class LearningConfig:
    """How each step learns.

    Attributes:
        mixture: The GMMs' BIC sweep.
        epsilon: Equality margin (s).
        tau: Candidate threshold on degrees.
        methods: The methods scored at each step.
        warm_start: Start each grown set's EM from the previous step's fits.
        fitter: ``None`` for the batched fitter; another fitter (such as scikit-learn's
            :func:`~pipeline.model.mixture.fit_each`) fits every grown set cold.
        resolution: Frame period (s) the labels lie on, 0 for none
            (:func:`~pipeline.model.timebase.label_resolution`).
    """

    mixture: MixtureConfig = field(default_factory=MixtureConfig)
    epsilon: float = DEFAULT_EPSILON
    tau: float = DEFAULT_TAU
    methods: tuple[Method, ...] = METHODS
    warm_start: bool = True
    fitter: BatchFitter | None = None
    resolution: float = 0.0

    def __post_init__(self) -> None:
        """Reject parameters no step could use."""
        check_epsilon(self.epsilon)
        check_fraction("tau", self.tau)
        if not self.methods:
            msg = f"methods must be some of {', '.join(METHODS)}, got none"
            raise ValueError(msg)
        for method in self.methods:
            check_method(method)


@dataclass(frozen=True, slots=True)
class StepResult:
    """The score of one method after one step of a scenario.

    Attributes:
        scenario: The scenario's number.
        step: Demonstrations learned from so far (1 ..).
        demo: The demonstration added at this step.
        method: ``apkm`` or ``symbolic``.
        score: Against the truth.
        sttcs: Number of STTCs inferred.
    """

    scenario: int
    step: int
    demo: str
    method: Method
    score: Score
    sttcs: int

    def metrics(self) -> dict[str, Any]:
        """One flat row of plain values (the evaluation table's columns)."""
        return {
            "scenario": self.scenario,
            "step": self.step,
            "demo": self.demo,
            "method": self.method,
            **score_figures(self.score),
            "sttcs": self.sttcs,
        }


class _Growing:
    """A pair's (4, m) differences, grown by appending columns.

    The buffer doubles when full, so that a scenario copies each difference a few times
    in all rather than once per step (concatenating every step's block anew).
    """

    def __init__(self, first: FloatArray) -> None:
        self._buffer = np.array(first, dtype=np.float64)
        self._length = first.shape[1]

    def append(self, block: FloatArray) -> None:
        """Add the columns of ``block``."""
        end = self._length + block.shape[1]
        if end > self._buffer.shape[1]:
            grown = np.empty((self._buffer.shape[0], max(end, 2 * self._buffer.shape[1])))
            grown[:, : self._length] = self._buffer[:, : self._length]
            self._buffer = grown
        self._buffer[:, self._length : end] = block
        self._length = end

    def rows(self) -> FloatArray:
        """(4, m) every column so far (a view: the next append leaves it as it is)."""
        return self._buffer[:, : self._length]


# The range of a pair not seen before: widening it by a block gives the block's range.
_NO_RANGE: Final = (np.full(4, np.inf), np.full(4, -np.inf))


class Learner:
    """The model of the demonstrations seen so far, grown one demonstration at a time.

    >>> p = prepare(["d", "d"], ["a", "b"], np.array([0.0, 2.0]), np.array([1.0, 3.0]))
    >>> learner = Learner(p, LearningConfig(methods=("symbolic",)))
    >>> learner.add(0)
    >>> [(c.a1, c.relation, c.a2) for c in learner.constraints("symbolic").sttcs]
    [('a', 'before', 'b')]
    """

    def __init__(self, prepared: Prepared, config: LearningConfig | None = None) -> None:
        """Start with no demonstration."""
        self.prepared = prepared
        self.config = config or LearningConfig()
        self.actions: set[str] = set()
        self._blocks: dict[Pair, _Growing] = {}
        self._mixtures: dict[Pair, tuple[MixtureTable, int]] = {}  # its 4 rows' first
        # Every N's fits of every set, 4 rows a pair from _rows[pair], for warm starts.
        self._fits = FitState.empty(0, self.config.mixture.max_components)
        self._rows: dict[Pair, int] = {}
        self._counts: dict[Pair, NDArray[np.int64]] = {}  # crisp relations, per pair
        self._support: dict[Pair, tuple[FloatArray, FloatArray]] = {}  # (4,) least, greatest
        self._degrees: dict[Method, dict[Pair, dict[Relation, float]]] = {
            m: {} for m in self.config.methods
        }
        # Each step's candidates mostly repeat the last step's (GreedyAssigner).
        self._assigners = {m: GreedyAssigner() for m in self.config.methods}

    def add(self, index: int) -> None:
        """Learn from demonstration ``index`` of the prepared dataset as well."""
        block = self.prepared.blocks[index]
        self.actions |= self.prepared.actions[index]
        grown = sorted(block)
        for pair in grown:
            if pair in self._blocks:
                self._blocks[pair].append(block[pair])
            else:
                self._blocks[pair] = _Growing(block[pair])
        if "apkm" in self._degrees and grown:
            table = self._fit(grown)
            components = Components.of_table(table.weights, table.means, table.stds, table.k)
            support = self._grown_support(grown, block)
            rows = allen_degrees_of_components(
                components, support, self.config.epsilon, self.config.resolution
            )
            for pair, row in zip(grown, rows.tolist(), strict=True):
                self._degrees["apkm"][pair] = dict(zip(RELATIONS, row, strict=True))
        if "symbolic" in self._degrees and grown:
            added = relation_counts_of([block[p] for p in grown], self.config.epsilon)
            for pair, new_counts in zip(grown, added, strict=True):
                counts = new_counts + self._counts[pair] if pair in self._counts else new_counts
                self._counts[pair] = counts
                self._degrees["symbolic"][pair] = frequencies(counts)

    def _grown_support(
        self, grown: Sequence[Pair], block: Mapping[Pair, FloatArray]
    ) -> FloatArray:
        """(4P, 2) the least and greatest difference of each set of ``grown`` now.

        Each pair's range grows by the range of its rows ``block`` added: all pairs'
        at once, by ``reduceat`` over their columns side by side.
        """
        widths = [block[pair].shape[1] for pair in grown]  # each at least 1
        added = np.concatenate([block[pair] for pair in grown], axis=1)
        starts = np.cumsum(widths) - widths
        low = np.minimum.reduceat(added, starts, axis=1).T  # (P, 4)
        high = np.maximum.reduceat(added, starts, axis=1).T
        before = np.array([self._support.get(pair, _NO_RANGE) for pair in grown])  # (P, 2, 4)
        low, high = np.minimum(low, before[:, 0]), np.maximum(high, before[:, 1])
        for pair, least, greatest in zip(grown, low, high, strict=True):
            self._support[pair] = (least, greatest)
        return np.stack([low.ravel(), high.ravel()], axis=1)

    def _fit(self, grown: Sequence[Pair]) -> MixtureTable:
        """Fit the sets of ``grown``; their mixtures, pair after pair, in KEYPOINTS order."""
        # A pair's rows are its four differences in KEYPOINTS order.
        sets = [row for pair in grown for row in self._blocks[pair].rows()]
        config = self.config
        if config.fitter is not None:
            fitted = config.fitter(sets, config.mixture)
            table = MixtureTable.of(fitted, config.mixture.max_components)
        else:
            rows = self._rows_of(grown)
            # Where every set grows, in order (every demonstration holds every pair),
            # the fits go in and come back whole, without a copy of the table.
            whole = len(rows) == len(self._fits.n) and bool((rows == np.arange(len(rows))).all())
            earlier = self._fits if whole else self._fits.take(rows)
            table, fits = fit_sweep_table(
                sets,
                config.mixture,
                earlier if config.warm_start else None,
                compiled=em_kernel.available(),
            )
            if whole:
                self._fits = fits
            else:
                self._fits.put(rows, fits)
        for i, pair in enumerate(grown):
            self._mixtures[pair] = (table, 4 * i)
        return table

    def _rows_of(self, pairs: Sequence[Pair]) -> NDArray[np.intp]:
        """The rows of :attr:`_fits` of the sets of ``pairs`` (4 each), new pairs added."""
        for pair in pairs:
            if pair not in self._rows:
                self._rows[pair] = 4 * len(self._rows)
        if 4 * len(self._rows) > len(self._fits.n):
            self._fits = self._fits.grown(4 * len(self._rows))
        return np.array([self._rows[p] + k for p in pairs for k in range(4)], dtype=np.intp)

    def degrees(self, method: Method) -> Mapping[Pair, Mapping[Relation, float]]:
        """(a1, a2) with a1 < a2 -> its degrees under ``method`` now."""
        return self._degrees[method]

    def mixtures(self, a1: str, a2: str) -> dict[Keypoints, Mixture]:
        """The GMMs of the pair (a1 < a2) so far (APKM method only)."""
        table, first = self._mixtures[a1, a2]
        return {k: table.mixture(first + i) for i, k in enumerate(KEYPOINTS)}

    def constraints(self, method: Method) -> TaskConstraints:
        """The STTCs, subtasks and precedences ``method`` infers now (no SSTTCs)."""
        degrees = tuple(PairDegrees(*p, d) for p, d in sorted(self._degrees[method].items()))
        parameters = InferParameters(self.config.epsilon, self.config.tau, method)
        return symbolic_constraints(
            sorted(self.actions), degrees, parameters, self._assigners[method].assign
        )


def run_scenario(  # noqa: PLR0913 - the scenario's number and a progress hook, by keyword
    prepared: Prepared,
    order: Sequence[int],
    truth: Truth,
    config: LearningConfig | None = None,
    *,
    scenario: int = 0,
    on_step: Callable[[], None] | None = None,
) -> list[StepResult]:
    """Add the demonstrations ``order`` one by one, scoring every method after each.

    Returns:
        Per step, per method (in ``config.methods`` order), the score.

    Raises:
        InfeasibleError: The truth's STTCs contradict each other.
    """
    config = config or LearningConfig()
    learner = Learner(prepared, config)
    closure = closure_of(truth)
    results = []
    for step, index in enumerate(order, start=1):
        learner.add(index)
        for method in config.methods:
            model = learner.constraints(method)
            result = score(model, truth, closure=closure)
            demo = prepared.demos[index]
            results.append(StepResult(scenario, step, demo, method, result, len(model.sttcs)))
        if on_step is not None:
            on_step()
    return results
