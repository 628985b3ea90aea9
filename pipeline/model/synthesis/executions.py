"""The exhaustive temporal planner of ``ttm-pipe synth``.

From a :class:`~pipeline.model.synthesis.taskspec.TaskSpec` it enumerates every valid execution
of the task and samples demonstrations of it with known ground truth.

An **execution** is a mode together with the order of the actions on each hand. Every
execution is a simple temporal network (:mod:`pipeline.model.planning.stn`): action durations,
the Allen constraints of the spec and of the mode (each strict condition a gap of at
least ``min_gap``, or the gap's distribution when the spec gives one), the mode's subtask
order, the required subtask precedences, the order of a repeated action's occurrences,
and the one-action-per-hand rule for the chosen orders. The planner searches the orders
of each hand depth first and keeps an order only while its network stays consistent, so
the enumeration is exhaustive and every execution it returns can happen. Within one
execution timings vary continuously, and so may the relations between actions that no
constraint ties.

A demonstration draws a mode by weight and one of its executions uniformly, draws target
durations and gaps from the spec's distributions, and takes the timing that meets them
best within the execution's network: a linear program (HiGHS) that minimises the
weighted absolute deviations, so every hard constraint holds exactly. Label noise
comes last: the spec's annotation noise (:mod:`pipeline.model.synthesis.annotation`), keypoint
jitter, then rounding to frames.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Final

import numpy as np
from numpy.typing import NDArray

from pipeline.errors import InfeasibleError, SpecError
from pipeline.model.actions import HANDS, Hand, Observation
from pipeline.model.planning.orders import HandOrderSearch
from pipeline.model.planning.stn import (
    INF,
    Bound,
    PointIndex,
    TemporalNetwork,
    best_timing,
    point_bound,
)
from pipeline.model.relations.allen import necessary_conditions, point_conditions
from pipeline.model.synthesis.annotation import annotate
from pipeline.model.synthesis.taskspec import ConstraintSpec, Distribution, ModeSpec, TaskSpec
from pipeline.model.timebase import frame_to_ns

__all__ = [
    "Demonstration",
    "Execution",
    "enumerate_executions",
    "execution_network",
    "sample_demonstrations",
]


MAX_EXECUTIONS: Final = 100_000
_MIN_WEIGHT_STD: Final = 0.05  # s: a target with a tiny std must not dominate the LP


@dataclass(frozen=True, slots=True)
class Execution:
    """A mode and the order of the actions on each hand."""

    mode: str
    left: tuple[str, ...]
    right: tuple[str, ...]

    def sequence(self, hand: Hand) -> tuple[str, ...]:
        """The actions of ``hand`` in order."""
        return self.left if hand == "left" else self.right


@dataclass(frozen=True, slots=True)
class Demonstration:
    """One sampled demonstration; observation times are ns from its start."""

    demo_id: str
    mode: str
    execution: int
    observations: tuple[Observation, ...]


def _constraint_bounds(
    spec: TaskSpec, index: PointIndex, constraint: ConstraintSpec
) -> Iterator[Bound]:
    """The bounds of ``a1 R a2``: its necessary conditions, strict ones with a gap."""
    conditions = point_conditions(constraint.relation)
    for key in necessary_conditions(constraint.relation):
        x, y = index.keypoints(constraint.a1, constraint.a2, key)
        gap = constraint.offsets.get(key)
        apart = gap.support(floor=spec.min_gap) if gap else (spec.min_gap, INF)
        yield point_bound(x, y, conditions[key], apart, (0.0, 0.0), constraint.label)


def _mode_constraints(spec: TaskSpec, mode: ModeSpec) -> tuple[ConstraintSpec, ...]:
    return spec.constraints + mode.constraints


def _subtask_orders(spec: TaskSpec, mode: ModeSpec) -> list[tuple[str, str, str]]:
    """(before, after, label) for the required precedences and the mode's order."""
    pairs = [(b, a, f"subtask {b!r} before {a!r}") for b, a in spec.precedences]
    pairs += [
        (b, a, f"mode {mode.name!r} does {b!r} before {a!r}") for b, a in pairwise(mode.order)
    ]
    return pairs


def _mode_bounds(spec: TaskSpec, index: PointIndex, mode: ModeSpec) -> list[Bound]:
    bounds: list[Bound] = []
    for action in spec.actions:
        s, e = index.start(action.id), index.end(action.id)
        bounds.append(Bound(index.origin, s, 0.0, INF, f"{action.id} starts after the origin"))
        lo, hi = action.duration.support(floor=spec.duration_floor)
        bounds.append(Bound(s, e, lo, hi, f"duration of {action.id}"))
        first, last = index.span(action.subtask)
        bounds.append(Bound(first, s, 0.0, INF, f"{action.id} is in subtask {action.subtask!r}"))
        bounds.append(Bound(e, last, 0.0, INF, f"{action.id} is in subtask {action.subtask!r}"))
    for earlier, later in spec.occurrence_order:
        # The k-th occurrence is the k-th by start time, as a learner numbers them.
        label = f"{earlier} comes before {later}"
        bounds.append(Bound(index.end(earlier), index.start(later), 0.0, INF, label))
    for constraint in _mode_constraints(spec, mode):
        bounds.extend(_constraint_bounds(spec, index, constraint))
    for before, after, label in _subtask_orders(spec, mode):
        bounds.append(Bound(index.span(before)[1], index.span(after)[0], spec.min_gap, INF, label))
    return bounds


def _hand_actions(spec: TaskSpec, mode: ModeSpec) -> dict[Hand, list[str]]:
    hands = spec.hands_in(mode)
    return {h: [a for a in spec.action_ids if hands[a] in (h, "both")] for h in HANDS}


def enumerate_executions(spec: TaskSpec, limit: int = MAX_EXECUTIONS) -> tuple[Execution, ...]:
    """Return every valid execution of the task, mode by mode, in a fixed order.

    Raises:
        InfeasibleError: A mode admits no execution; the message names the mode and
            the constraints that conflict.
        SpecError: The task has more than ``limit`` executions.
    """
    index = PointIndex(spec.action_ids, spec.subtasks)
    found: list[Execution] = []
    for mode in spec.modes:
        try:
            base = TemporalNetwork(index.size, _mode_bounds(spec, index, mode))
        except InfeasibleError as err:
            msg = f"mode {mode.name!r} admits no execution: {err}"
            raise InfeasibleError(msg, err.conflicts) from None
        actions = _hand_actions(spec, mode)
        search = HandOrderSearch(index)
        count = 0
        for left, after_left in search.orders(base, "left", actions["left"], ()):
            for right, _ in search.orders(after_left, "right", actions["right"], ()):
                found.append(Execution(mode.name, left, right))
                count += 1
                if len(found) > limit:
                    msg = (
                        f"the task has more than {limit} executions; "
                        "constrain the order of its actions or subtasks"
                    )
                    raise SpecError(msg)
        if count == 0:
            reason = str(search.conflict) if search.conflict else "no order of the hands fits"
            conflicts = search.conflict.conflicts if search.conflict else ()
            msg = f"mode {mode.name!r} admits no execution: {reason}"
            raise InfeasibleError(msg, conflicts)
    return tuple(found)


def execution_network(spec: TaskSpec, execution: Execution) -> TemporalNetwork:
    """Return the temporal network of one execution (consistent by construction)."""
    index = PointIndex(spec.action_ids, spec.subtasks)
    mode = next(m for m in spec.modes if m.name == execution.mode)
    bounds = _mode_bounds(spec, index, mode)
    for hand in HANDS:
        order = execution.sequence(hand)
        for prev, nxt in pairwise(order):
            label = f"the {hand} hand does {prev} before {nxt}"
            bounds.append(Bound(index.end(prev), index.start(nxt), 0.0, INF, label))
    return TemporalNetwork(index.size, bounds)


def _draw(rng: np.random.Generator, dist: Distribution, floor: float) -> float:
    lo, hi = dist.support(floor=floor)
    return float(np.clip(rng.normal(dist.mean, dist.std), lo, hi))


def _targets(
    spec: TaskSpec, index: PointIndex, execution: Execution, rng: np.random.Generator
) -> list[tuple[int, int, float, float]]:
    """(i, j, target of t_j - t_i, weight) for one demonstration."""
    mode = next(m for m in spec.modes if m.name == execution.mode)
    targets: list[tuple[int, int, float, float]] = []

    def want(i: int, j: int, value: float, dist: Distribution) -> None:
        targets.append((i, j, value, 1.0 / max(dist.std, _MIN_WEIGHT_STD)))

    for action in spec.actions:
        value = _draw(rng, action.duration, spec.duration_floor)
        want(index.start(action.id), index.end(action.id), value, action.duration)
    for constraint in _mode_constraints(spec, mode):
        conditions = point_conditions(constraint.relation)
        for key, dist in sorted(constraint.offsets.items()):
            x, y = index.keypoints(constraint.a1, constraint.a2, key)
            first, second = (x, y) if conditions[key] == "before" else (y, x)
            want(first, second, _draw(rng, dist, spec.min_gap), dist)
    for hand in HANDS:
        order = execution.sequence(hand)
        if order:
            want(index.origin, index.start(order[0]), _draw(rng, spec.idle, 0.0), spec.idle)
        for prev, nxt in pairwise(order):
            want(index.end(prev), index.start(nxt), _draw(rng, spec.idle, 0.0), spec.idle)
    # Only subtasks done one right after the other get a pause target; a required
    # precedence across other subtasks is a bound, not a wish for a short gap.
    for before, after in pairwise(mode.order):
        value = _draw(rng, spec.subtask_gap, spec.min_gap)
        want(index.span(before)[1], index.span(after)[0], value, spec.subtask_gap)
    return targets


def _observe(  # noqa: PLR0913 - the demonstration's two random streams, by keyword
    spec: TaskSpec,
    execution: Execution,
    times: NDArray[np.float64],
    rng: np.random.Generator,
    demo_id: str,
    *,
    annotator: np.random.Generator | None = None,
) -> list[Observation]:
    """Label the actions: annotation noise, jitter each boundary, then round it to a frame.

    Every occurrence of a repeated action is labelled as the action, ``hold bowl``.

    ``annotator`` is the stream of the spec's annotation noise
    (:func:`~pipeline.model.synthesis.annotation.annotate`); without it the labels are the true
    segments, moved only by the jitter.
    """
    index = PointIndex(spec.action_ids, spec.subtasks)

    def jitter() -> float:
        if not spec.jitter:
            return 0.0
        return float(np.clip(rng.normal(0.0, spec.jitter), -2 * spec.jitter, 2 * spec.jitter))

    observations: list[Observation] = []
    for hand in HANDS:
        segments = [
            (a, float(times[index.start(a)]), float(times[index.end(a)]))
            for a in execution.sequence(hand)
        ]
        if annotator is not None:
            segments = annotate(segments, spec.annotation, annotator)
        # A boundary shared by two actions of a hand is one event: it gets one label.
        labels: dict[float, int] = {}
        previous_end = 0
        for action, *bounds in segments:
            frames = []
            for t in bounds:
                key = round(t, 9)
                if key not in labels:
                    labels[key] = max(0, round((key + jitter()) * spec.fps))
                frames.append(labels[key])
            # Noise must not make a hand do two things at once, nor an action vanish.
            first = max(frames[0], previous_end)
            last = max(frames[1], first + 1)
            previous_end = last
            act = spec.action(action)
            observations.append(
                Observation(
                    demo_id,
                    hand,
                    act.verb,
                    act.object,
                    frame_to_ns(first, spec.fps),
                    frame_to_ns(last, spec.fps),
                )
            )
    return observations


def sample_demonstrations(
    spec: TaskSpec,
    n: int,
    seed: int,
    executions: Sequence[Execution] | None = None,
    *,
    stream: int = 0,
) -> tuple[Demonstration, ...]:
    """Sample ``n`` demonstrations, deterministically from ``seed`` (and ``stream``).

    Demonstration i uses its own random stream ``(seed, stream, i)``, so the first
    demonstrations do not change when more are asked for.
    """
    executions = tuple(executions or enumerate_executions(spec))
    index = PointIndex(spec.action_ids, spec.subtasks)
    weights = np.array([m.weight for m in spec.modes])
    by_mode = {
        m.name: [k for k, ex in enumerate(executions) if ex.mode == m.name] for m in spec.modes
    }
    networks: dict[int, TemporalNetwork] = {}
    width = max(3, len(str(n)))
    noisy = spec.annotation.active
    demos = []
    for i in range(n):
        rng = np.random.default_rng([seed, stream, i])
        mode = spec.modes[int(rng.choice(len(weights), p=weights / weights.sum()))]
        candidates = by_mode[mode.name]
        k = candidates[int(rng.integers(len(candidates)))]
        if k not in networks:
            networks[k] = execution_network(spec, executions[k])
        times, _ = best_timing(networks[k], _targets(spec, index, executions[k], rng))
        demo_id = f"demo_{i + 1:0{width}d}"
        # The annotation noise draws from a stream of its own, so that a spec without it
        # gives the same demonstrations as before it existed.
        annotator = np.random.default_rng([seed, stream, i, 1]) if noisy else None
        observations = _observe(spec, executions[k], times, rng, demo_id, annotator=annotator)
        demos.append(Demonstration(demo_id, mode.name, k, tuple(observations)))
    return tuple(demos)
