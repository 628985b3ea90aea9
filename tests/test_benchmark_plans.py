"""Plans for all actions of each bundled benchmark, checked against independent references.

Each benchmark is learned once per module from its MCAP rendition, as in
``tests/test_benchmarks.py``, and planned once per order key. The checks do not use the
planner's own machinery: the crisp classifier for the STTCs, plain comparisons for hands
and durations, and a linear program written here (``scipy.optimize.linprog``, not
:func:`pipeline.model.planning.stn.best_timing`) for how well the targets can be met.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import cache
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.optimize import linprog

import pipeline
from pipeline.model.actions import HANDS
from pipeline.model.constraints.task import TaskConstraints
from pipeline.model.planning.plan import (
    ORDER_KEYS,
    OrderKey,
    Plan,
    PlanConfig,
    PlanTarget,
)
from pipeline.model.planning.synchronise import plan_task
from pipeline.model.relations.allen import classify, point_conditions
from pipeline.stages.extract import extract

SAMPLE_LOGS = Path(__file__).resolve().parent.parent / "sample_logs"
BENCHMARKS = ("pouring", "muesli", "motor_disassembly")
NS = 1e-9  # s: the plan's times are rounded to nanoseconds

Plans = dict[OrderKey, Plan]
Learned = Callable[[str], tuple[TaskConstraints, Plans]]


@pytest.fixture(scope="module")
def learned(tmp_path_factory: pytest.TempPathFactory) -> Learned:
    """Benchmark name -> its model and its plan for all actions by each order key, once."""

    @cache
    def learn(name: str) -> tuple[TaskConstraints, Plans]:
        keypoints = tmp_path_factory.mktemp(name) / "keypoints.parquet"
        extract([SAMPLE_LOGS / name / "mcap"], keypoints, show_progress=False)
        model = pipeline.learn(keypoints).constraints
        plans = {o: plan_task(model, config=PlanConfig(order=o)) for o in ORDER_KEYS}
        return model, plans

    return learn


@pytest.fixture(scope="module", params=BENCHMARKS)
def dataset(request: pytest.FixtureRequest) -> str:
    name: str = request.param
    return name


@pytest.fixture(scope="module")
def model(dataset: str, learned: Learned) -> TaskConstraints:
    return learned(dataset)[0]


@pytest.fixture(scope="module")
def plans(dataset: str, learned: Learned) -> Plans:
    return learned(dataset)[1]


# --- the plan's times, read independently ----------------------------------------------


def point(plan: Plan, action: str, which: str) -> float:
    """The plan's time of ``which`` ("start" or "end") of ``action``."""
    p = plan.action(action)
    return {"start": p.start, "end": p.end}[which]


def times(plan: Plan, action: str) -> tuple[float, float]:
    p = plan.action(action)
    return p.start, p.end


def value(plan: Plan, t: PlanTarget) -> float:
    """A target's value from the planned times.

    A duration, or for an SSTTC's ``"k1-k2"`` (e.g. ``"end-start"``) t_k1(a1) - t_k2(a2).
    """
    if t.keypoints == "duration":
        return plan.action(t.a1).duration
    k1, k2 = t.keypoints.split("-")
    return point(plan, t.a1, k1) - point(plan, t.a2, k2)


def band(plan: Plan, t: PlanTarget) -> float:
    """One std, at least the planner's least std."""
    return max(t.std, plan.parameters.config.min_std)


def excess(plan: Plan) -> float:
    """Weighted sum of the deviations beyond one std, weights 1 / band^2."""
    return sum(
        max(abs(value(plan, t) - t.mean) - band(plan, t), 0.0) / band(plan, t) ** 2
        for t in plan.targets
    )


def cost(plan: Plan) -> float:
    return sum(abs(value(plan, t) - t.mean) / band(plan, t) ** 2 for t in plan.targets)


# --- hard constraints -----------------------------------------------------------------


@pytest.mark.parametrize("order", ORDER_KEYS)
def test_a_plan_of_all_actions_plans_each_once_with_all_sttcs(
    model: TaskConstraints, plans: Plans, order: OrderKey
) -> None:
    plan = plans[order]
    assert sorted(p.action for p in plan.actions) == sorted(model.actions)
    assert plan.sttcs == model.sttcs
    assert sorted(a for hand in HANDS for a in plan.orders[hand]) == sorted(model.actions)
    assert all(p.start >= 0.0 for p in plan.actions)


@pytest.mark.parametrize("order", ORDER_KEYS)
def test_every_sttc_holds_by_the_crisp_classifier(
    model: TaskConstraints, plans: Plans, order: OrderKey
) -> None:
    plan, eps = plans[order], model.parameters.epsilon
    broken = [
        (c.a1, c.relation, c.a2, found)
        for c in model.sttcs
        if (found := classify(*times(plan, c.a1), *times(plan, c.a2), eps)) != c.relation
    ]
    assert broken == []


@pytest.mark.parametrize("order", ORDER_KEYS)
def test_no_hand_does_two_actions_at_once(plans: Plans, order: OrderKey) -> None:
    plan = plans[order]
    for hand in HANDS:
        mine = sorted((p for p in plan.actions if p.hand == hand), key=lambda p: p.start)
        assert tuple(p.action for p in mine) == plan.orders[hand]
        for first, then in pairwise(mine):
            assert first.end <= then.start, (first, then)


@pytest.mark.parametrize("order", ORDER_KEYS)
def test_every_duration_is_within_its_observed_range(
    model: TaskConstraints, plans: Plans, order: OrderKey
) -> None:
    for p in plans[order].actions:
        stats = model.durations[p.action]
        assert stats.min - NS <= p.duration <= stats.max + NS, p


# --- soft targets ---------------------------------------------------------------------


@pytest.mark.parametrize("order", ORDER_KEYS)
def test_the_targets_are_the_models_durations_and_ssttcs_with_the_planned_values(
    model: TaskConstraints, plans: Plans, order: OrderKey
) -> None:
    plan = plans[order]
    durations = [t for t in plan.targets if t.keypoints == "duration"]
    ssttcs = [t for t in plan.targets if t.keypoints != "duration"]
    assert [(t.a1, t.mean, t.std) for t in durations] == [
        (a, model.durations[a].mean, model.durations[a].std) for a in sorted(model.actions)
    ]
    assert [(t.a1, t.a2, t.relation, t.keypoints, t.mean, t.std) for t in ssttcs] == [
        (s.a1, s.a2, s.relation, s.keypoints, s.mean, s.std) for s in model.ssttcs
    ]
    for t in plan.targets:
        assert t.value == pytest.approx(value(plan, t), abs=2 * NS)
        assert t.weight == pytest.approx(1 / band(plan, t) ** 2, rel=1e-12)
    assert plan.cost == pytest.approx(cost(plan), rel=1e-9)


class Rows:
    """The rows ``A_ub x <= b_ub`` of a linear program over starts, ends and excesses.

    x = (s_1, e_1, ..., s_n, e_n, x_1, ..., x_k): the starts and ends (s) of the n
    actions, by id, then one excess (s) per target.
    """

    def __init__(self, actions: Sequence[str], targets: int) -> None:
        self.column = {a: 2 * i for i, a in enumerate(sorted(actions))}
        self.size = 2 * len(actions) + targets
        self.rows: list[NDArray[np.float64]] = []
        self.limits: list[float] = []

    def of(self, action: str, which: str) -> int:
        """The column of the start ("s", "start") or end ("e", "end") of ``action``."""
        return self.column[action] + (0 if which in {"s", "start"} else 1)

    def at_most(self, plus: int, minus: int, limit: float, excess: int | None = None) -> None:
        """x[plus] - x[minus] (- x[excess]) <= limit."""
        row = np.zeros(self.size)
        row[plus] += 1.0
        row[minus] -= 1.0
        if excess is not None:
            row[excess] = -1.0
        self.rows.append(row)
        self.limits.append(limit)


def hard_rows(model: TaskConstraints, plan: Plan, rows: Rows) -> None:
    """Each STTC's point conditions, the duration ranges, and the plan's hand orders."""
    eps, margin = model.parameters.epsilon, plan.parameters.config.margin
    for c in model.sttcs:
        for keypoints, condition in point_conditions(c.relation).items():
            x, y = rows.of(c.a1, keypoints[0]), rows.of(c.a2, keypoints[1])  # d = t_x - t_y
            if condition == "before":  # d <= -(eps + margin)
                rows.at_most(x, y, -(eps + margin))
            elif condition == "after":  # d >= eps + margin
                rows.at_most(y, x, -(eps + margin))
            else:  # |d| <= eps - margin
                rows.at_most(x, y, eps - margin)
                rows.at_most(y, x, eps - margin)
    for a, stats in model.durations.items():
        rows.at_most(rows.of(a, "e"), rows.of(a, "s"), stats.max)
        rows.at_most(rows.of(a, "s"), rows.of(a, "e"), -stats.min)
    for hand in HANDS:
        for first, then in pairwise(plan.orders[hand]):
            rows.at_most(rows.of(first, "e"), rows.of(then, "s"), 0.0)


def least_excess(model: TaskConstraints, plan: Plan) -> float:
    """The least weighted excess beyond one std of any timing with ``plan``'s hand orders.

    Minimises sum_k x_k / band_k^2 over the starts, ends and excesses (:class:`Rows`)
    subject to each STTC's four point conditions (a strict one at least eps + margin
    from equality, an equal one within eps - margin), min <= e - s <= max per action,
    s >= 0, e_prev <= s_next for consecutive actions of each hand (``plan.orders``), and
    |value_k - mean_k| - band_k <= x_k, x_k >= 0 for every target.
    """
    rows = Rows(model.actions, len(plan.targets))
    hard_rows(model, plan, rows)
    weights = np.zeros(rows.size)
    first_excess = 2 * len(model.actions)
    for u, t in enumerate(plan.targets):
        if t.keypoints == "duration":
            plus, minus = rows.of(t.a1, "e"), rows.of(t.a1, "s")
        else:
            k1, k2 = t.keypoints.split("-")
            plus, minus = rows.of(t.a1, k1), rows.of(t.a2, k2)
        rows.at_most(plus, minus, t.mean + band(plan, t), first_excess + u)
        rows.at_most(minus, plus, -t.mean + band(plan, t), first_excess + u)
        weights[first_excess + u] = 1 / band(plan, t) ** 2
    # Starts >= 0 (so ends too, as e - s >= min > 0) and excesses >= 0.
    bounds = [(0.0, None)] * rows.size
    a_ub, b_ub = np.array(rows.rows), np.array(rows.limits)
    result = linprog(weights, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs")
    assert result.status == 0, result.message
    assert result.x is not None
    return float(weights @ result.x)


@pytest.mark.parametrize("order", ORDER_KEYS)
def test_deviations_beyond_one_std_are_as_small_as_the_constraints_allow(
    model: TaskConstraints, plans: Plans, order: OrderKey
) -> None:
    plan = plans[order]
    least = least_excess(model, plan)
    # The plan's times are rounded to ns: a target's value moves by at most 1 ns, its
    # weighted excess by its weight times that.
    rounding = sum(NS / band(plan, t) ** 2 for t in plan.targets)
    assert excess(plan) == pytest.approx(least, rel=1e-6, abs=rounding)


def ssttcs_beyond_one_std(plan: Plan) -> list[PlanTarget]:
    return [
        t
        for t in plan.targets
        if t.keypoints != "duration" and abs(value(plan, t) - t.mean) > band(plan, t) + NS
    ]


@pytest.mark.parametrize(("name", "misses"), [("pouring", 0), ("muesli", 0)])
def test_all_ssttcs_but_the_few_expected_are_met_within_one_std(
    learned: Learned, name: str, misses: int
) -> None:
    # Motor disassembly's 173 STTCs leave many of its SSTTCs unreachable together; the
    # LP test above checks that its plan still comes as close as the constraints allow.
    _, plans = learned(name)
    assert len(ssttcs_beyond_one_std(plans["best"])) <= misses


def test_the_learned_pouring_showcase_meets_both_ssttcs_exactly(learned: Learned) -> None:
    # The paper's showcase from the learned model: the SSTTCs (std ~0.1 s, weight ~90)
    # outweigh the durations (std ~0.5 s, weight ~4), so the durations take whatever
    # the means leave, and pour milk starts and ends ~0.5 s inside hold cup.
    model, _ = learned("pouring")
    plan = plan_task(model, ["hold cup", "pour milk"])
    hold, pour = plan.action("hold cup"), plan.action("pour milk")
    assert (hold.hand, pour.hand) == ("left", "right")
    assert classify(hold.start, hold.end, pour.start, pour.end, 0.1) == "contains"
    [ss] = [s for s in model.ssttcs if s.keypoints == "start-start" and s.a2 == "pour milk"]
    [ee] = [s for s in model.ssttcs if s.keypoints == "end-end" and s.a2 == "pour milk"]
    assert (ss.a1, ee.a1) == ("hold cup", "hold cup")
    assert hold.start - pour.start == pytest.approx(ss.mean, abs=1e-6)
    assert hold.end - pour.end == pytest.approx(ee.mean, abs=1e-6)
    assert pour.start - hold.start == pytest.approx(0.5, abs=0.1)
    assert hold.end - pour.end == pytest.approx(0.5, abs=0.1)


# --- determinism and order keys -------------------------------------------------------


def test_the_same_model_planned_twice_gives_equal_plans(
    model: TaskConstraints, plans: Plans
) -> None:
    assert plan_task(model) == plans["best"]
    assert plan_task(model, config=PlanConfig(order="id")) == plans["id"]


def test_best_is_no_worse_than_observed_excess_first_then_cost(plans: Plans) -> None:
    best, observed = plans["best"], plans["observed"]
    tolerance = 1e-6 * max(1.0, excess(observed))
    assert excess(best) <= excess(observed) + tolerance
    if excess(best) >= excess(observed) - tolerance:  # a tie on the excess
        assert cost(best) <= cost(observed) * (1 + 1e-6) + 1e-6
