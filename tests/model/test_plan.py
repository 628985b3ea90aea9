"""The planner on hand-made task models, against optima and relations worked out by hand.

Every model here is written as plain data (:func:`task_model`); the expected plans are
derived in the comments from the planner's documented objective, not from its code:

* hard: each STTC's four point conditions with eps = 0.1 s and margin 0.01 s (a strict
  one at least 0.11 s from equality, an equal one within 0.09 s), the duration ranges,
  starts >= 0, one action at a time per hand;
* soft, lexicographic: first the weighted deviations *beyond* one std, then the
  weighted absolute deviations, then the earliest timing (least sum of times); the
  weight of a target is 1 / max(std, min_std)^2.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping

import pytest

from pipeline.errors import InfeasibleError
from pipeline.model.actions import Hand
from pipeline.model.apkm import DurationStats
from pipeline.model.constraints.inference import find_subtasks
from pipeline.model.constraints.task import SSTTC, STTC, InferParameters, TaskConstraints
from pipeline.model.planning.plan import (
    ORDER_KEYS,
    OrderKey,
    Plan,
    PlanConfig,
    PlanParameters,
    PlanTarget,
    TargetKeypoints,
    ssttcs_within_one_std,
    within_one_std,
)
from pipeline.model.planning.synchronise import plan_task
from pipeline.model.relations.allen import (
    RELATIONS,
    KeypointName,
    Relation,
    classify,
    point_conditions,
)

EPS = 0.1  # s: the model's equality margin
MARGIN = 0.01  # s: the planner's default clearance of eps
TIME = 1e-6  # s: tolerance of a planned time (LP tolerances, nanosecond rounding)
HOLD, POUR = "hold cup", "pour milk"

# --- building models ------------------------------------------------------------------


def stats(  # noqa: PLR0913, PLR0917 - the fields of DurationStats
    mean: float,
    std: float,
    lo: float,
    hi: float,
    hands: Mapping[str, int],
    start: float = 0.0,
) -> DurationStats:
    return DurationStats(sum(hands.values()), mean, std, lo, hi, start=start, hands=hands)


def task_model(
    durations: Mapping[str, DurationStats],
    sttcs: Iterable[STTC],
    ssttcs: Iterable[SSTTC] = (),
) -> TaskConstraints:
    """A model of ``durations``' actions; subtasks as inference finds them."""
    actions = tuple(sorted(durations))
    sttcs = tuple(sttcs)
    partition = find_subtasks(actions, sttcs)
    return TaskConstraints(
        actions=actions,
        relations=(),
        sttcs=sttcs,
        dropped=(),
        subtasks=partition.subtasks,
        subtask_precedences=partition.precedences,
        ssttcs=tuple(ssttcs),
        durations=dict(durations),
        parameters=InferParameters(epsilon=EPS),
    )


def sttc(a1: str, relation: Relation, a2: str) -> STTC:
    return STTC(a1, relation, a2, 1.0)


def ssttc(  # noqa: PLR0913, PLR0917 - the fields of an SSTTC that matter here
    a1: str, relation: Relation, a2: str, keypoints: KeypointName, mean: float, std: float
) -> SSTTC:
    return SSTTC(a1, a2, relation, keypoints, mean, std, 1.0, 20)


def pouring(hold: tuple[float, float], pour: tuple[float, float]) -> TaskConstraints:
    """The paper's showcase: hold cup contains pour milk, 0.5 s apart at both ends.

    ``hold`` and ``pour`` are (mean, std) of the durations; the observed ranges are
    hold cup [3, 5] s and pour milk [1.5, 3.5] s, hold cup on the left hand and pour
    milk on the right in all 20 demonstrations.
    """
    return task_model(
        {
            HOLD: stats(*hold, 3.0, 5.0, {"left": 20}, start=1.0),
            POUR: stats(*pour, 1.5, 3.5, {"right": 20}, start=1.5),
        },
        [sttc(HOLD, "contains", POUR)],
        [
            ssttc(HOLD, "contains", POUR, "start-start", -0.5, 0.1),  # s_hold - s_pour
            ssttc(HOLD, "contains", POUR, "end-end", 0.5, 0.1),  # e_hold - e_pour
        ],
    )


def times(plan: Plan, action: str) -> tuple[float, float]:
    p = plan.action(action)
    return p.start, p.end


# --- the showcase: hand-computed optima -------------------------------------------------
#
# Write d_h, d_p for the durations, ss = s_h - s_p and ee = e_h - e_p. Always
#     d_h - d_p = (e_h - s_h) - (e_p - s_p) = ee - ss,
# so the four targets d_h = m_h, d_p = m_p, ss = -0.5, ee = 0.5 hold together only when
# m_h - m_p = 0.5 - (-0.5) = 1.0. Otherwise the difference D = (m_h - m_p) - 1.0 has to
# be taken up by deviations: -dev_h + dev_p + dev_ee - dev_ss = D (each deviation "pays"
# one second of D per second). Weights: ss and ee 1 / 0.1^2 = 100, a duration 1/std^2.
#
# (a) m_h 4.0 std 0.3 (w 11.1, band 0.3), m_p 2.5 std 0.5 (w 4, band 0.5): D = 0.5.
#     The bands hold 0.1 + 0.1 + 0.3 + 0.5 >= 0.5, so nothing need go beyond one std;
#     the cheapest second of deviation is pour milk's (w 4), and D = 0.5 fits in its band:
#     d_p = 3.0, the rest exact. Earliest: s_h = 0, so s_p = 0.5, e_h = 4.0, e_p = 3.5.
#     Cost 4 * 0.5 = 2.
# (b) m_h 4.0 std 0.6 (w 2.78), m_p 2.5 std 0.4 (w 6.25): D = 0.5 again, now hold cup
#     is cheaper: d_h = 3.5, s_h 0, e_h 3.5, s_p 0.5, e_p 3.0. Cost 0.5 / 0.36.
# (c) m_h 3.0, m_p 2.0: D = 0, every target met: s_h 0, e_h 3, s_p 0.5, e_p 2.5, cost 0.
# (d) m_h 4.5 std 0.3 (w 11.1), m_p 2.5 std 0.4 (w 6.25): D = 1.0, but the bands hold
#     only 0.1 + 0.1 + 0.3 + 0.4 = 0.9. Beyond-one-std is minimised first: every target
#     goes to the edge of its band in D's direction and the last 0.1 s goes beyond the
#     band with the least weight, pour milk's. Unique: dev_h = -0.3, dev_p = +0.5,
#     dev_ee = +0.1, dev_ss = -0.1: d_h 4.2, d_p 3.0, ss -0.6, ee 0.6. (The plain
#     weighted optimum would put all of D on pour milk, 0.6 s beyond its std.)
#     Earliest: s_h 0, e_h 4.2, s_p 0.6, e_p 3.6. Cost 0.3/0.09 + 0.5/0.16 + 2 * 0.1/0.01.
SHOWCASES = {
    "pour-milk-takes-the-mismatch": ((4.0, 0.3), (2.5, 0.5), (0.0, 4.0, 0.5, 3.5), 4 * 0.5),
    "hold-cup-takes-the-mismatch": ((4.0, 0.6), (2.5, 0.4), (0.0, 3.5, 0.5, 3.0), 0.5 / 0.36),
    "consistent-means-met-exactly": ((3.0, 0.3), (2.0, 0.5), (0.0, 3.0, 0.5, 2.5), 0.0),
    "beyond-one-std-minimised-first": (
        (4.5, 0.3),
        (2.5, 0.4),
        (0.0, 4.2, 0.6, 3.6),
        0.3 / 0.09 + 0.5 / 0.16 + 2 * 0.1 / 0.01,
    ),
}


@pytest.mark.parametrize(
    ("hold", "pour", "expected", "cost"), SHOWCASES.values(), ids=SHOWCASES.keys()
)
def test_showcase_plan_is_the_hand_computed_optimum(
    hold: tuple[float, float],
    pour: tuple[float, float],
    expected: tuple[float, float, float, float],
    cost: float,
) -> None:
    plan = plan_task(pouring(hold, pour))
    assert (*times(plan, HOLD), *times(plan, POUR)) == pytest.approx(expected, abs=TIME)
    assert plan.cost == pytest.approx(cost, abs=1e-5)
    assert [p.action for p in plan.actions] == [HOLD, POUR]


MET_SSTTCS = (
    "pour-milk-takes-the-mismatch",
    "hold-cup-takes-the-mismatch",
    "consistent-means-met-exactly",
)


@pytest.mark.parametrize(("hold", "pour"), [SHOWCASES[k][:2] for k in MET_SSTTCS], ids=MET_SSTTCS)
def test_showcase_pours_half_a_second_after_the_hold_and_ends_half_a_second_before(
    hold: tuple[float, float], pour: tuple[float, float]
) -> None:
    # The paper's result: as long as a duration's band can take the mismatch D, no
    # target goes beyond one std, and the SSTTCs' weight 100 beats any duration's, so
    # both SSTTCs are met exactly whatever the mean durations.
    plan = plan_task(pouring(hold, pour))
    h, p = plan.action(HOLD), plan.action(POUR)
    assert p.start - h.start == pytest.approx(0.5, abs=TIME)
    assert h.end - p.end == pytest.approx(0.5, abs=TIME)
    assert (h.hand, p.hand) == ("left", "right")
    assert classify(h.start, h.end, p.start, p.end, EPS) == "contains"
    assert plan.orders == {"left": (HOLD,), "right": (POUR,)}


def test_showcase_targets_report_the_hand_computed_values_and_weights() -> None:
    plan = plan_task(pouring((4.0, 0.3), (2.5, 0.5)))
    # Durations by action, then the SSTTCs in the model's order; weight 1 / std^2.
    got = [(t.a1, t.keypoints, t.mean, t.value, t.weight) for t in plan.targets]
    expected = [
        (HOLD, "duration", 4.0, 4.0, 1 / 0.3**2),
        (POUR, "duration", 2.5, 3.0, 1 / 0.5**2),
        (HOLD, "start-start", -0.5, -0.5, 100.0),
        (HOLD, "end-end", 0.5, 0.5, 100.0),
    ]
    assert [g[:2] for g in got] == [e[:2] for e in expected]
    assert [g[2:] for g in got] == [pytest.approx(e[2:], abs=TIME) for e in expected]
    assert plan.targets[1].deviation == pytest.approx(0.5, abs=TIME)
    assert plan.parameters.epsilon == EPS
    assert plan.parameters.config.margin == MARGIN


def test_a_fixed_motion_primitive_duration_stretches_the_other_action() -> None:
    # Consistent means (hold 3.0 std 0.3, pour 2.0 std 0.5), but the robot's pouring MP
    # takes 3.2 s. Then d_h - 3.2 = ee - ss, i.e. dev_h - dev_ee + dev_ss = 1.2 (with
    # dev_h = d_h - 3.0). Pour milk's deviation 1.2 is fixed and beyond its band anyway;
    # the bands of ss, ee (0.1 each) and hold cup (0.3) take 0.5, and the rest, 0.7, goes
    # beyond the band of the lightest of them, hold cup (w 11.1 against 100): d_h 4.0,
    # ss -0.4, ee 0.4. Earliest: s_h 0, s_p 0.4, e_p 3.6, e_h 4.0.
    model = pouring((3.0, 0.3), (2.0, 0.5))
    plan = plan_task(model, config=PlanConfig(durations={POUR: (3.2, 3.2)}))
    expected = (0.0, 4.0, 0.4, 3.6)
    assert (*times(plan, HOLD), *times(plan, POUR)) == pytest.approx(expected, abs=TIME)
    assert plan.parameters.config.durations == {POUR: (3.2, 3.2)}


# --- hard constraints -----------------------------------------------------------------


def pair(relation: Relation) -> TaskConstraints:
    """``a relation b`` with targets that pull the plan away from ``relation``.

    Both last 2 s on average (range [1, 3]); a is on the left hand, b on the right.
    The SSTTCs ask for ss = ee = 0, which is ``equals`` (for ``equals`` itself they ask
    for ss = 1, ee = -1, which is ``during``), with a weight (1 / 0.05^2 = 400) far above
    the durations': only the hard constraints keep the relation.
    """
    ss, ee = (1.0, -1.0) if relation == "equals" else (0.0, 0.0)
    return task_model(
        {
            "a": stats(2.0, 0.2, 1.0, 3.0, {"left": 5}),
            "b": stats(2.0, 0.2, 1.0, 3.0, {"right": 5}, start=0.5),
        },
        [sttc("a", relation, "b")],
        [
            ssttc("a", relation, "b", "start-start", ss, 0.05),
            ssttc("a", relation, "b", "end-end", ee, 0.05),
        ],
    )


@pytest.mark.parametrize("relation", RELATIONS)
def test_every_allen_relation_holds_in_the_plan_with_the_margin_kept(relation: Relation) -> None:
    plan = plan_task(pair(relation))
    a, b = plan.action("a"), plan.action("b")
    assert classify(a.start, a.end, b.start, b.end, EPS) == relation
    assert (a.hand, b.hand) == ("left", "right")
    point = {"s": {"a": a.start, "b": b.start}, "e": {"a": a.end, "b": b.end}}
    for keypoints, condition in point_conditions(relation).items():
        d = point[keypoints[0]]["a"] - point[keypoints[1]]["b"]
        if condition == "equals":
            assert abs(d) <= EPS - MARGIN + 1e-9, keypoints
        else:
            assert abs(d) >= EPS + MARGIN - 1e-9, keypoints
    assert min(a.start, b.start) == pytest.approx(0.0, abs=TIME)  # the earliest plan
    for p in (a, b):
        assert 1.0 - 1e-9 <= p.duration <= 3.0 + 1e-9


@pytest.mark.parametrize("hand", ["left", "right"])
def test_overlapping_actions_pinned_to_one_hand_name_the_sttc_and_the_pins(hand: Hand) -> None:
    model = pair("overlaps")
    with pytest.raises(InfeasibleError, match="a overlaps b") as info:
        plan_task(model, config=PlanConfig(hands={"a": hand, "b": hand}))
    pins = {f"a on the {hand} hand", f"b on the {hand} hand"}
    assert {"a overlaps b", *pins} <= set(info.value.conflicts)
    for name in pins:
        assert name in str(info.value)


def test_a_duration_that_cannot_fit_names_both_durations_and_the_sttc() -> None:
    # Pour milk during hold cup needs d_p <= d_h - 2 * 0.11 <= 5 - 0.22: 6 s cannot fit.
    model = task_model(
        {
            HOLD: stats(4.0, 0.3, 3.0, 5.0, {"left": 20}),
            POUR: stats(2.5, 0.5, 1.5, 3.5, {"right": 20}),
        },
        [sttc(POUR, "during", HOLD)],
    )
    with pytest.raises(InfeasibleError) as info:
        plan_task(model, config=PlanConfig(durations={POUR: (6.0, 6.0)}))
    names = {
        "duration of pour milk in [6.000, 6.000] s (requested)",
        "duration of hold cup in [3.000, 5.000] s (observed)",
        "pour milk during hold cup",
    }
    assert set(info.value.conflicts) == names
    for name in names:
        assert name in str(info.value)


@pytest.mark.parametrize(
    ("relation", "all_pairs"),
    [("during", True), ("during", False), ("equals", True)],
    ids=["nested-three-sttcs", "nested-implied-outer-pair", "all-equal"],
)
def test_three_actions_that_must_overlap_pairwise_cannot_go_on_two_hands(
    relation: Relation, all_pairs: bool
) -> None:
    # a R b and b R c (and a R c, or only implied by them through the network): each
    # pair must overlap, so a two-colouring of the three is impossible.
    durations = {
        "a": stats(1.0, 0.1, 0.5, 5.0, {"left": 3}),
        "b": stats(2.0, 0.1, 0.5, 5.0, {"right": 3}),
        "c": stats(3.0, 0.1, 0.5, 5.0, {"left": 3}),
    }
    sttcs = [sttc("a", relation, "b"), sttc("b", relation, "c")]
    if all_pairs:
        sttcs.append(sttc("a", relation, "c"))
    with pytest.raises(InfeasibleError, match="two hands cannot do these actions") as info:
        plan_task(task_model(durations, sttcs))
    message = str(info.value)
    [listed] = re.findall(r"must overlap the next: ([^(]*) \(", message)
    assert sorted(listed.split(", ")) == ["a", "b", "c"]
    # The cycle's edges name the STTCs that force each pair to overlap; without the
    # a-c STTC, the two that imply it.
    assert set(info.value.conflicts) >= {f"a {relation} b", f"b {relation} c"}
    for name in info.value.conflicts:
        assert name in message


# --- hands ----------------------------------------------------------------------------


def test_actions_swapped_between_hands_that_must_overlap_go_on_different_hands() -> None:
    # Half the people held the cup left and poured right, half the other way round: the
    # counts tie, the contains STTC decides. On a tie the first action by mean start
    # (hold cup, 1.0 s before pour milk's 1.5 s) takes the left hand.
    swapped = {"left": 10, "right": 10}
    model = task_model(
        {
            HOLD: stats(3.0, 0.3, 2.0, 4.0, swapped, start=1.0),
            POUR: stats(2.0, 0.3, 1.0, 3.0, swapped, start=1.5),
        },
        [sttc(HOLD, "contains", POUR)],
    )
    plan = plan_task(model)
    assert (plan.action(HOLD).hand, plan.action(POUR).hand) == ("left", "right")


def test_actions_that_both_overlap_a_third_share_the_other_hand() -> None:
    # Hold cup contains pour milk and stir tea, which come one after the other: the
    # two go on one hand, hold cup on the other, whatever the (tied) counts.
    swapped = {"left": 4, "right": 4}
    stir = "stir tea"
    model = task_model(
        {
            HOLD: stats(6.0, 0.3, 4.0, 8.0, swapped, start=0.0),
            POUR: stats(2.0, 0.3, 1.0, 3.0, swapped, start=0.5),
            stir: stats(2.0, 0.3, 1.0, 3.0, swapped, start=3.0),
        },
        [sttc(HOLD, "contains", POUR), sttc(HOLD, "contains", stir), sttc(POUR, "before", stir)],
    )
    plan = plan_task(model)
    hands = {p.action: p.hand for p in plan.actions}
    assert hands[POUR] == hands[stir] != hands[HOLD]
    assert plan.orders[hands[POUR]] == (POUR, stir)
    assert plan.orders[hands[HOLD]] == (HOLD,)


@pytest.mark.parametrize(
    ("hold", "pour", "expected"),
    [
        # Not overlapping (before): each action goes where it was done most.
        ({"left": 7, "right": 3}, {"left": 2, "right": 8}, ("left", "right")),
        ({"left": 3, "right": 7}, {"left": 8, "right": 2}, ("right", "left")),
    ],
)
def test_the_hand_that_did_an_action_most_often_does_it(
    hold: dict[str, int], pour: dict[str, int], expected: tuple[Hand, Hand]
) -> None:
    model = task_model(
        {HOLD: stats(3.0, 0.3, 2.0, 4.0, hold), POUR: stats(2.0, 0.3, 1.0, 3.0, pour)},
        [sttc(HOLD, "before", POUR)],
    )
    plan = plan_task(model)
    assert (plan.action(HOLD).hand, plan.action(POUR).hand) == expected


@pytest.mark.parametrize(
    ("hold", "pour", "expected"),
    [
        # Hold cup left and pour milk right agrees with 10 + 4 observations, the other
        # way round with 0 + 6: pour milk goes right though it was done left more often.
        ({"left": 10}, {"left": 6, "right": 4}, ("left", "right")),
        # Left/right agrees with 3 + 0, right/left with 0 + 10: hold cup moves right.
        ({"left": 3}, {"left": 10}, ("right", "left")),
    ],
)
def test_overlapping_actions_take_the_colouring_most_observations_agree_with(
    hold: dict[str, int], pour: dict[str, int], expected: tuple[Hand, Hand]
) -> None:
    model = task_model(
        {HOLD: stats(3.0, 0.3, 2.0, 4.0, hold), POUR: stats(2.0, 0.3, 1.0, 3.0, pour)},
        [sttc(HOLD, "contains", POUR)],
    )
    plan = plan_task(model)
    assert (plan.action(HOLD).hand, plan.action(POUR).hand) == expected


def test_hands_asked_for_are_obeyed() -> None:
    model = pouring((3.0, 0.3), (2.0, 0.5))  # hold cup left, pour milk right, 20 of 20
    plan = plan_task(model, config=PlanConfig(hands={POUR: "left"}))
    assert (plan.action(HOLD).hand, plan.action(POUR).hand) == ("right", "left")
    assert plan.parameters.config.hands == {POUR: "left"}
    # Actions that need not overlap may share the hand asked for, in order.
    model = task_model(
        {
            HOLD: stats(3.0, 0.3, 2.0, 4.0, {"left": 5}),
            POUR: stats(2.0, 0.3, 1.0, 3.0, {"right": 5}),
        },
        [sttc(HOLD, "before", POUR)],
    )
    plan = plan_task(model, config=PlanConfig(hands={HOLD: "right", POUR: "right"}))
    assert plan.orders == {"left": (), "right": (HOLD, POUR)}
    assert plan.action(HOLD).end <= plan.action(POUR).start


# --- determinism and order keys -------------------------------------------------------


@pytest.mark.parametrize("order", ORDER_KEYS)
def test_every_order_key_gives_the_same_valid_plan_twice(order: OrderKey) -> None:
    swapped = {"left": 4, "right": 4}
    stir = "stir tea"
    model = task_model(
        {
            HOLD: stats(6.0, 0.3, 4.0, 8.0, swapped, start=0.0),
            POUR: stats(2.0, 0.3, 1.0, 3.0, swapped, start=0.5),
            stir: stats(2.0, 0.3, 1.0, 3.0, swapped, start=3.0),
        },
        [sttc(HOLD, "contains", POUR), sttc(HOLD, "contains", stir), sttc(POUR, "before", stir)],
        [ssttc(HOLD, "contains", POUR, "start-start", -0.5, 0.1)],
    )
    config = PlanConfig(order=order)
    first, second = plan_task(model, config=config), plan_task(model, config=config)
    assert first == second
    for c in first.sttcs:
        p1, p2 = first.action(c.a1), first.action(c.a2)
        assert classify(p1.start, p1.end, p2.start, p2.end, EPS) == c.relation


# --- "SSTTCs within 1 std": one count ---------------------------------------------------


def test_ssttcs_within_one_std_counts_each_ssttc_within_its_band_edge_included() -> None:
    def target(keypoints: TargetKeypoints, mean: float, std: float, value: float) -> PlanTarget:
        return PlanTarget(HOLD, POUR, "contains", keypoints, mean, std, 1 / std**2, value)

    targets = (
        # Durations are targets too, but not SSTTCs: never counted, however far off.
        PlanTarget(HOLD, HOLD, None, "duration", 4.0, 0.1, 100.0, 4.0),
        PlanTarget(POUR, POUR, None, "duration", 3.0, 0.1, 100.0, 9.0),
        target("start-start", -0.5, 0.05, -0.5),  # on the mean: within
        target("end-end", 0.5, 0.04, 0.54 + 0.6e-9),  # at the edge, rounded to ns: within
        target("start-end", -3.0, 0.05, -3.05 - 0.6e-9),  # the edge below: within
        target("end-start", 3.5, 0.04, 3.54 + 5e-9),  # 5 ns beyond the edge: off
        target("start-start", 0.2, 0.002, 0.208),  # std below min_std (0.01): within 0.01
        target("end-end", 0.2, 0.002, 0.2101),  # beyond min_std: off
        target("end-start", 1.0, 0.3, 0.0),  # 1 s off a 0.3 s std: off
    )
    plan = Plan(
        actions=(),
        sttcs=(),
        targets=targets,
        orders={},
        cost=0.0,
        parameters=PlanParameters(config=PlanConfig(min_std=0.01)),
    )
    assert [within_one_std(plan, t) for t in targets[2:]] == [
        True, True, True, False, True, False, False,
    ]  # fmt: skip
    assert ssttcs_within_one_std(plan) == (4, 7)
    # With a smaller floor, the narrow SSTTC's own std is the band: now off.
    narrow = Plan((), (), targets, {}, 0.0, PlanParameters(config=PlanConfig(min_std=0.001)))
    assert ssttcs_within_one_std(narrow) == (3, 7)
