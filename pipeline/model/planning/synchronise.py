"""Timed bimanual plans from a learned task model: the paper's MP synchronisation.

The paper's showcase synchronises two unimanual movement primitives (hold cup, pour
milk) by choosing their durations so that the SSTTCs between them hold (section
"Showcase on Synchronizing Movement Primitives"). :func:`plan_task` does the same for
any selection of a model's actions: it gives each one a hand, a start and a duration.

* **Hard constraints.** Every STTC between two selected actions, as all four of its
  time point conditions with the model's equality margin eps: a strict condition keeps
  ``eps + margin`` clear of equality, an equal one stays within ``eps - margin``, so
  that the crisp classifier (:func:`~pipeline.model.relations.allen.classify`) finds the STTC's
  relation in the plan even after its times are rounded to nanoseconds. Each
  duration stays within its observed range (or the range a caller asks for, e.g. the
  duration a robot's MP needs), every action starts at or after the plan's start, and
  a hand does one action at a time.
* **Soft targets.** Each SSTTC's mean and each action's mean duration, weighted by
  the inverse of their variance. The deviations beyond one std are minimised first,
  then the weighted sum of the absolute deviations; among those timings the earliest
  one is taken.

All hard constraints but the last are bounds on differences of time points: a simple
temporal network (:mod:`pipeline.model.planning.stn`), in which a conflict is found before any
optimisation and named by the constraints of a negative cycle. "One action at a time"
is a disjunction, which a linear program cannot express, so it is settled first:

1. Hands (:mod:`.hands`). Two actions the network does not let follow one another
   must overlap and go on different hands, a two-colouring of the graph of such pairs;
   each connected part of it takes the colouring that agrees most with the hands seen
   doing its actions.
2. Orders (:mod:`.orders`). A depth-first search tries each hand's actions in the
   order of a key and keeps the first order the network allows. The keys
   (:data:`OrderKey`) put a subtask's actions together, as people do them; ``best``
   tries every order of the subtasks the model allows and keeps the plan that meets its
   targets best.

The timing is then a lexicographic linear program (HiGHS,
:func:`~pipeline.model.planning.stn.best_timing`): exact and deterministic.

For the paper's two actions, "hold cup contains pour milk" with SSTTCs start-start
-0.5 s and end-end 0.5 s, the plan starts pouring 0.5 s after the cup is held and ends
it 0.5 s before the cup is put down, and puts what the mean durations cannot give onto
the duration with the larger variance.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from itertools import pairwise

import numpy as np
from numpy.typing import NDArray

from pipeline.errors import InfeasibleError
from pipeline.model.actions import HANDS, Hand
from pipeline.model.constraints.task import STTC, TaskConstraints
from pipeline.model.planning.hands import assign_hands
from pipeline.model.planning.orders import hand_orders, sort_keys
from pipeline.model.planning.plan import (
    ORDER_KEYS,
    Plan,
    PlanConfig,
    PlannedAction,
    PlanParameters,
    PlanTarget,
)
from pipeline.model.planning.stn import (
    INF,
    Bound,
    PointIndex,
    Target,
    TemporalNetwork,
    best_timing,
    point_bound,
)
from pipeline.model.relations.allen import KEYPOINTS_BY_NAME, classify, point_conditions
from pipeline.model.timebase import NS_DECIMALS

__all__ = ["plan_task"]


def _check(model: TaskConstraints, selection: Sequence[str], config: PlanConfig) -> None:
    if unknown := [a for a in selection if a not in model.actions]:
        msg = f"no action {unknown[0]!r} in the model"
        raise ValueError(msg)
    if missing := [a for a in selection if a not in model.durations]:
        msg = f"the model has no duration statistics of {missing[0]!r}"
        raise ValueError(msg)
    if not config.margin >= 0 or not config.min_std > 0:
        msg = f"margin must be >= 0 and min_std > 0, got {config.margin}, {config.min_std}"
        raise ValueError(msg)
    if config.order not in ORDER_KEYS:
        msg = f"unknown order {config.order!r}; expected one of {', '.join(ORDER_KEYS)}"
        raise ValueError(msg)
    for action, hand in config.hands.items():
        if action not in selection or hand not in HANDS:
            msg = f"a hand is asked for {action!r}: it must be planned and the hand left or right"
            raise ValueError(msg)
    for action, (lo, hi) in config.durations.items():
        if action not in selection:
            msg = f"a duration is given for {action!r}, which is not planned"
            raise ValueError(msg)
        if not 0 < lo <= hi < INF:
            msg = f"the duration of {action!r} must satisfy 0 < least <= greatest, got {lo}, {hi}"
            raise ValueError(msg)


def _sttc_bounds(index: PointIndex, c: STTC, eps: float, margin: float) -> list[Bound]:
    """All four point conditions of ``a1 R a2``, kept ``margin`` inside their regions."""
    label = f"{c.a1} {c.relation} {c.a2}"
    width = max(eps - margin, 0.0)
    return [
        point_bound(*index.keypoints(c.a1, c.a2, key), relation, (eps + margin, INF),
                    (-width, width), label)
        for key, relation in point_conditions(c.relation).items()
    ]  # fmt: skip


def _network(
    model: TaskConstraints,
    selection: Sequence[str],
    index: PointIndex,
    sttcs: Sequence[STTC],
    config: PlanConfig,
) -> TemporalNetwork:
    eps = model.parameters.epsilon
    bounds = []
    for a in selection:
        bounds.append(Bound(0, index.start(a), 0.0, INF, f"{a} starts in the plan"))
        stats = model.durations[a]
        lo, hi = config.durations.get(a, (stats.min, stats.max))
        source = "requested" if a in config.durations else "observed"
        label = f"duration of {a} in [{lo:.3f}, {hi:.3f}] s ({source})"
        bounds.append(Bound(index.start(a), index.end(a), lo, hi, label))
    for c in sttcs:
        bounds.extend(_sttc_bounds(index, c, eps, config.margin))
    try:
        return TemporalNetwork(index.size, bounds)
    except InfeasibleError as err:
        msg = f"no plan: {err}"
        raise InfeasibleError(msg, err.conflicts) from None


def _targets(
    model: TaskConstraints, selection: Sequence[str], index: PointIndex, config: PlanConfig
) -> tuple[list[Target], list[PlanTarget]]:
    """The LP's targets and their descriptions (value still 0), in the same order."""
    lp: list[Target] = []
    described: list[PlanTarget] = []

    def want(i: int, j: int, target: PlanTarget) -> None:
        lp.append((i, j, target.mean, target.weight))
        described.append(target)

    def weight(std: float) -> float:
        return 1.0 / max(std, config.min_std) ** 2

    for a in selection:
        d = model.durations[a]
        target = PlanTarget(a, a, None, "duration", d.mean, d.std, weight(d.std), 0.0)
        want(index.start(a), index.end(a), target)
    chosen = set(selection)
    for s in model.ssttcs:
        if s.a1 in chosen and s.a2 in chosen:
            key = KEYPOINTS_BY_NAME[s.keypoints]
            x, y = index.keypoints(s.a1, s.a2, key)
            target = PlanTarget(
                s.a1, s.a2, s.relation, s.keypoints, s.mean, s.std, weight(s.std), 0.0
            )
            want(y, x, target)  # t_x - t_y = t_j - t_i with i = y, j = x
    return lp, described


def plan_task(
    model: TaskConstraints,
    actions: Sequence[str] | None = None,
    config: PlanConfig | None = None,
) -> Plan:
    """Plan ``actions`` (default: all of the model's) as described in the module docstring.

    Raises:
        ValueError: An action is not in the model or has no duration statistics, or
            ``config`` is out of range. (A model fitted before hands and starts were
            recorded plans too: its hands follow from the constraints alone.)
        InfeasibleError: The hard constraints cannot hold together; the message and
            ``conflicts`` name the constraints (STTCs, durations, hand orders).
    """
    config = config or PlanConfig()
    selection = sorted(set(actions)) if actions is not None else list(model.actions)
    _check(model, selection, config)
    chosen = set(selection)
    sttcs = tuple(c for c in model.sttcs if c.a1 in chosen and c.a2 in chosen)
    index = PointIndex(selection)
    network = _network(model, selection, index, sttcs, config)
    keys = sort_keys(model, selection, config.order)
    hands = assign_hands(model, selection, index, network, config.hands, key=keys[0])
    lp, described = _targets(model, selection, index, config)
    bands = [max(t.std, config.min_std) for t in described]
    best: tuple[tuple[float, float], NDArray[np.float64], dict[Hand, tuple[str, ...]]] | None
    best, error = None, None
    for key in keys:
        try:
            orders, ordered = hand_orders(hands, index, network, key)
        except InfeasibleError as err:
            error = error or err
            continue
        times, _ = best_timing(ordered, lp, bands=bands, earliest=True)
        times = times.round(NS_DECIMALS) + 0.0  # + 0.0: no -0.0 in the artefact
        deviations = np.abs(np.array([times[j] - times[i] - v for i, j, v, _ in lp]))
        weights = np.array([w for *_, w in lp])
        excess = float(weights @ np.maximum(deviations - bands, 0.0))
        score = (round(excess, 6), round(float(weights @ deviations), 6))
        if best is None or score < best[0]:  # the first of equals: the preferred key's
            best = (score, times, orders)
    if best is None:
        assert error is not None  # noqa: S101 - keys is never empty
        raise error
    _, times, orders = best
    planned = sorted(
        (
            PlannedAction(a, hands[a], float(times[index.start(a)]), float(times[index.end(a)]))
            for a in selection
        ),
        key=lambda p: (p.start, p.hand, p.action),
    )
    targets = tuple(
        replace(t, value=float(times[j] - times[i]))
        for t, (i, j, _, _) in zip(described, lp, strict=True)
    )
    eps = model.parameters.epsilon
    _verify(planned, sttcs, eps)
    return Plan(
        actions=tuple(planned),
        sttcs=sttcs,
        targets=targets,
        orders=orders,
        cost=sum(t.weight * abs(t.deviation) for t in targets),
        parameters=PlanParameters(eps, config, tuple(actions) if actions is not None else None),
    )


def _verify(planned: Sequence[PlannedAction], sttcs: Sequence[STTC], eps: float) -> None:
    """Check the rounded plan against the crisp classifier: a failure is a bug here."""
    by_id = {p.action: p for p in planned}
    for c in sttcs:
        p1, p2 = by_id[c.a1], by_id[c.a2]
        found = classify(p1.start, p1.end, p2.start, p2.end, eps)
        if found != c.relation:  # pragma: no cover - the bounds keep a margin
            msg = f"plan breaks {c.a1} {c.relation} {c.a2}: classified {found}"
            raise RuntimeError(msg)
    for hand in HANDS:
        mine = sorted((p for p in planned if p.hand == hand), key=lambda p: p.start)
        for first, second in pairwise(mine):
            if first.end > second.start:  # pragma: no cover - the orders are bounds
                msg = f"plan overlaps {first.action} and {second.action} on the {hand} hand"
                raise RuntimeError(msg)
