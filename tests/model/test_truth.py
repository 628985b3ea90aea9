"""Ground truth of synthetic tasks, on specs whose true relations can be worked out by hand.

Relations in sampled demonstrations are checked with the independent crisp classifier of
``test_planner`` (Allen's endpoint definitions with the equality margin), not with
:func:`pipeline.model.relations.allen.classify`.
"""

from __future__ import annotations

from collections import Counter
from itertools import combinations, product

import pytest
from test_planner import (
    EPS,
    POURING,
    action,
    allen_relation,
    constraint,
    intervals,
    make_spec,
)

from pipeline.errors import SpecError
from pipeline.io.taskspec import read_task_spec
from pipeline.model.evaluation.truth import Truth, normalise
from pipeline.model.relations.allen import RELATIONS as ALLEN_RELATIONS
from pipeline.model.synthesis.executions import (
    Demonstration,
    enumerate_executions,
    sample_demonstrations,
)
from pipeline.model.synthesis.taskspec import TaskSpec
from pipeline.model.synthesis.truth import task_truth

SAMPLE = 500
EPS_NS = 100_000_000  # the equality margin, 0.1 s

CONVERSE: dict[str, str] = {
    "before": "after", "meets": "met_by", "overlaps": "overlapped_by",
    "starts": "started_by", "during": "contains", "finishes": "finished_by",
    "equals": "equals",
}  # fmt: skip
CONVERSE |= {v: k for k, v in CONVERSE.items()}


def truth_of(spec: TaskSpec, n: int = 0, seed: int = 0) -> Truth:
    executions = enumerate_executions(spec)
    sample = sample_demonstrations(spec, n, seed, executions, stream=1) if n else ()
    return task_truth(spec, executions, sample)


def as_tuples(truth: Truth) -> list[tuple[str, str, str, str]]:
    return [(c.a1, c.relation, c.a2, c.kind) for c in truth.sttcs]


def chain() -> TaskSpec:
    """a meets b meets c on the left; d on the right, tied to nothing."""
    return make_spec(
        [
            action("a", "left"),
            action("b", "left"),
            action("c", "left"),
            action("d", "right", subtask="t"),
        ],
        [constraint("a", "meets", "b"), constraint("b", "meets", "c")],
    )


def two_subtasks(orders: list[list[str]] | None = None) -> TaskSpec:
    """fetch = a meets b (left), use = c meets d (right); fetch before use unless modes."""
    extra: dict[str, object] = {}
    if orders is None:
        extra["precedences"] = [{"before": "fetch", "after": "use"}]
    else:
        extra["modes"] = [
            {"name": f"m{k}", "weight": 1.0, "order": order} for k, order in enumerate(orders)
        ]
    return make_spec(
        [
            action("a", "left", subtask="fetch"),
            action("b", "left", subtask="fetch"),
            action("c", "right", subtask="use"),
            action("d", "right", subtask="use"),
        ],
        [constraint("a", "meets", "b"), constraint("c", "meets", "d")],
        **extra,
    )


def first_intervals(demo: Demonstration) -> dict[str, tuple[float, float]]:
    """The first observation of each action (left hand first), as the truth takes it."""
    return {a: found[0] for a, found in intervals(demo).items()}


# --- specified and entailed -----------------------------------------------------------


def test_a_meets_chain_entails_before_across_its_middle_and_nothing_across_hands() -> None:
    truth = truth_of(chain())
    assert as_tuples(truth) == [
        ("a", "meets", "b", "specified"),
        ("a", "before", "c", "entailed"),
        ("b", "meets", "c", "specified"),
    ]
    assert truth.actions == ("a", "b", "c", "d")


def test_specified_constraints_are_reported_with_a1_before_a2_by_id() -> None:
    spec = make_spec(
        [action("pour milk", "right", 1.0), action("hold cup", "left", 3.0)],
        [constraint("pour milk", "during", "hold cup")],
    )
    assert as_tuples(truth_of(spec)) == [("hold cup", "contains", "pour milk", "specified")]


def test_a_constraint_every_mode_states_is_specified_and_one_of_a_single_mode_is_not() -> None:
    spec = make_spec(
        [
            action("a", "left", 3.0),
            action("b", "left", subtask="t"),
            action("c", "right", subtask="u"),
        ],
        modes=[
            {
                "name": "m1",
                "weight": 1.0,
                "constraints": [constraint("a", "before", "b"), constraint("c", "during", "a")],
            },
            {"name": "m2", "weight": 1.0, "constraints": [constraint("a", "before", "b")]},
        ],
    )
    assert as_tuples(truth_of(spec)) == [("a", "before", "b", "specified")]


def test_a_relation_every_mode_forces_in_its_own_way_is_entailed() -> None:
    # m1 states a before b; m2 gets it from a meets c and c before b.
    spec = make_spec(
        [action("a", "left"), action("b", "left", subtask="t"), action("c", "right", subtask="u")],
        modes=[
            {"name": "m1", "weight": 1.0, "constraints": [constraint("a", "before", "b")]},
            {
                "name": "m2",
                "weight": 1.0,
                "constraints": [constraint("a", "meets", "c"), constraint("c", "before", "b")],
            },
        ],
    )
    assert ("a", "before", "b", "entailed") in as_tuples(truth_of(spec))
    assert all(c.a1 != "c" and c.a2 != "c" for c in truth_of(spec).sttcs)


@pytest.fixture(scope="module")
def pouring() -> TaskSpec:
    return read_task_spec(POURING)


@pytest.fixture(scope="module")
def pouring_sample(pouring: TaskSpec) -> tuple[Demonstration, ...]:
    return sample_demonstrations(pouring, SAMPLE, 0, stream=1)


@pytest.fixture(scope="module")
def pouring_truth(pouring: TaskSpec, pouring_sample: tuple[Demonstration, ...]) -> Truth:
    return task_truth(pouring, enumerate_executions(pouring), pouring_sample)


def test_pouring_truth_specifies_its_constraints_and_entails_the_chains_across_them(
    pouring_truth: Truth,
) -> None:
    sttcs = as_tuples(pouring_truth)
    assert ("hold cup", "contains", "pour milk", "specified") in sttcs
    assert ("approach cup", "meets", "lift cup", "specified") in sttcs
    # approach cup meets lift cup meets hold cup contains pour milk.
    assert ("approach cup", "before", "pour milk", "entailed") in sttcs
    assert ("lift milk", "meets", "pour milk", "specified") in sttcs
    # Pouring starts at least 0.26 s after lift cup ends (as hold cup starts) and ends
    # at least 0.26 s before place cup starts (as hold cup ends).
    assert ("lift cup", "before", "pour milk", "entailed") in sttcs
    assert ("place cup", "after", "pour milk", "entailed") in sttcs
    # Nothing forces how lift milk starts against hold cup.
    assert not any(c.a1 == "hold cup" and c.a2 == "lift milk" for c in pouring_truth.sttcs)
    kinds = Counter(kind for *_, kind in sttcs)
    assert kinds["specified"] == 9
    assert all(c.a1 < c.a2 for c in pouring_truth.sttcs)
    assert [(c.a1, c.a2) for c in pouring_truth.sttcs] == sorted(
        (c.a1, c.a2) for c in pouring_truth.sttcs
    )


def test_every_true_relation_holds_in_every_sampled_pouring_demonstration(
    pouring_truth: Truth, pouring_sample: tuple[Demonstration, ...]
) -> None:
    bad = []
    for demo in pouring_sample:
        observed = intervals(demo)
        for c in pouring_truth.sttcs:
            for x, y in product(observed[c.a1], observed[c.a2]):
                if (found := allen_relation(x, y, EPS)) != c.relation:
                    bad.append(f"{demo.demo_id}: {c.a1} {c.relation} {c.a2}, found {found}")
    assert bad == []


def test_every_true_relation_of_a_task_with_a_bimanual_action_holds_in_every_demo() -> None:
    spec = make_spec(
        [
            action("grasp", "both", 1.0),
            action("lift", "both", 0.8),
            # One subtask: b starts as lift ends in 97 % of the demonstrations, which
            # ties them together for a learner.
            action("a", "left"),
            action("b", "right", 2.0),
        ],
        [
            constraint("grasp", "meets", "lift"),
            constraint("lift", "before", "a"),
            constraint("b", "finished_by", "a", start_start=(0.5, 0.1)),
        ],
    )
    executions = enumerate_executions(spec)
    sample = sample_demonstrations(spec, SAMPLE, 2, executions, stream=1)
    truth = task_truth(spec, executions, sample)
    assert ("a", "before", "grasp", "entailed") not in as_tuples(truth)
    assert ("a", "after", "grasp", "entailed") in as_tuples(truth)
    for demo in sample:
        observed = intervals(demo)
        for c in truth.sttcs:
            for x, y in product(observed[c.a1], observed[c.a2]):
                assert allen_relation(x, y, EPS) == c.relation, (demo.demo_id, c)


def test_an_entailed_relation_holds_with_the_equality_margin() -> None:
    spec = make_spec(
        [action("x", "both"), action("a", "left", 1.0, 0.0), action("b", "right", 1.05, 0.0)],
        [constraint("x", "meets", "a"), constraint("x", "meets", "b")],
    )
    executions = enumerate_executions(spec)
    sample = sample_demonstrations(spec, 100, 0, executions, stream=1)
    truth = task_truth(spec, executions, sample)
    for demo in sample:
        first = first_intervals(demo)
        for c in truth.sttcs:
            assert allen_relation(first[c.a1], first[c.a2], EPS) == c.relation


# --- ambiguous pairs ------------------------------------------------------------------


def ns_intervals(demo: Demonstration) -> dict[str, list[tuple[int, int]]]:
    """Every observed interval of each action in whole nanoseconds, as labels hold them."""
    found: dict[str, list[tuple[int, int]]] = {}
    for obs in demo.observations:
        found.setdefault(obs.action, []).append((obs.start_ns, obs.end_ns))
    return found


def test_ambiguous_pairs_are_exactly_the_others_whose_commonest_relation_is_frequent(
    pouring_truth: Truth, pouring_sample: tuple[Demonstration, ...]
) -> None:
    # Counted over every observation pair, in exact nanoseconds: 0.1 s apart is equal.
    true_pairs = {(c.a1, c.a2) for c in pouring_truth.sttcs}
    expected = {}
    for a1, a2 in combinations(pouring_truth.actions, 2):
        if (a1, a2) in true_pairs:
            continue
        counts = Counter(
            allen_relation(x, y, EPS_NS)
            for observed in map(ns_intervals, pouring_sample)
            for x, y in product(observed[a1], observed[a2])
        )
        counts.pop(None, None)
        relation, count = counts.most_common(1)[0]
        if count / counts.total() >= 0.8:
            expected[(a1, a2)] = (relation, count / counts.total())
    found = {(a.a1, a.a2): (a.relation, a.frequency) for a in pouring_truth.ambiguous}
    assert found.keys() == expected.keys()
    for pair, (relation, frequency) in found.items():
        assert relation == expected[pair][0]
        assert frequency == pytest.approx(expected[pair][1], abs=1e-6)
        assert 0.8 <= frequency <= 1.0
        assert pair not in true_pairs
        assert pair[0] < pair[1]
    assert found  # pouring has some: e.g. approach cup before lift milk


def test_the_threshold_decides_which_pairs_are_ambiguous(pouring: TaskSpec) -> None:
    executions = enumerate_executions(pouring)
    sample = sample_demonstrations(pouring, 40, 0, executions, stream=1)
    everything = task_truth(pouring, executions, sample, threshold=0.0)
    n = len(pouring.action_ids)
    assert len(everything.ambiguous) == n * (n - 1) // 2 - len(everything.sttcs)
    assert task_truth(pouring, executions, sample, threshold=1.01).ambiguous == ()
    assert task_truth(pouring, executions, ()).ambiguous == ()


def test_the_truth_records_its_parameters(pouring_truth: Truth) -> None:
    assert pouring_truth.parameters is not None
    parameters = pouring_truth.parameters.as_dict()
    assert parameters.pop("noise") == {
        "jitter": 0.015, "fps": 30.0, "boundary": 0.0, "offset": 0.0, "split": 0.0,
        "merge": 0.0, "merge_below": 0.5, "missed": 0.0,
    }  # fmt: skip
    assert parameters == {
        "epsilon": 0.1, "threshold": 0.8, "identifiable": 0.95, "samples": SAMPLE
    }  # fmt: skip
    assert pouring_truth.task == "pouring"


# --- subtasks -------------------------------------------------------------------------


def test_subtasks_and_their_precedence_come_from_the_spec() -> None:
    truth = truth_of(two_subtasks(), n=50)
    assert truth.subtask_names == ("fetch", "use")
    assert truth.subtasks == (("a", "b"), ("c", "d"))
    assert truth.subtask_precedences == ((0, 1),)
    assert as_tuples(truth) == [
        ("a", "meets", "b", "specified"),
        ("a", "before", "c", "entailed"),
        ("a", "before", "d", "entailed"),
        ("b", "before", "c", "entailed"),
        ("b", "before", "d", "entailed"),
        ("c", "meets", "d", "specified"),
    ]


def test_one_order_of_subtasks_in_every_mode_is_a_precedence() -> None:
    truth = truth_of(two_subtasks([["use", "fetch"], ["use", "fetch"]]))
    assert truth.subtask_precedences == ((1, 0),)
    assert ("a", "after", "c", "entailed") in as_tuples(truth)


def test_subtasks_done_in_either_order_have_no_precedence() -> None:
    truth = truth_of(two_subtasks([["fetch", "use"], ["use", "fetch"]]))
    assert truth.subtasks == (("a", "b"), ("c", "d"))
    assert truth.subtask_precedences == ()
    assert as_tuples(truth) == [
        ("a", "meets", "b", "specified"),
        ("c", "meets", "d", "specified"),
    ]


def test_a_subtask_whose_actions_only_a_before_links_is_a_spec_error() -> None:
    spec = make_spec([action("a", "left"), action("b", "right")], [constraint("a", "before", "b")])
    with pytest.raises(SpecError, match=r"subtask 's' is not one .* falls apart into a \| b"):
        truth_of(spec)


def test_two_subtasks_joined_by_a_meets_are_a_spec_error() -> None:
    spec = make_spec(
        [action("a", "left"), action("b", "right", subtask="t")],
        [constraint("a", "meets", "b")],
    )
    with pytest.raises(SpecError, match=r"subtasks 's', 't' are tied .*: a, b form one component"):
        truth_of(spec)


# --- normalise ------------------------------------------------------------------------


def test_normalise_puts_the_smaller_id_first_and_turns_the_relation() -> None:
    assert normalise("pour milk", "during", "hold cup") == ("hold cup", "contains", "pour milk")
    assert normalise("hold cup", "contains", "pour milk") == (
        "hold cup",
        "contains",
        "pour milk",
    )
    for relation in ALLEN_RELATIONS:
        assert normalise("b", relation, "a") == ("a", CONVERSE[relation], "b")
        assert normalise("a", relation, "b") == ("a", relation, "b")


# --- label noise ----------------------------------------------------------------------


def synchronised(noise: dict[str, float] | None = None) -> TaskSpec:
    """b starts a across the hands; c follows a on the left, meeting it."""
    extra: dict[str, object] = {"noise": noise} if noise else {}
    return make_spec(
        [action("a", "left", 2.0), action("b", "right", 1.0), action("c", "left")],
        [constraint("b", "starts", "a"), constraint("a", "meets", "c")],
        **extra,
    )


def test_a_relation_the_noise_hides_is_ambiguous_with_its_share() -> None:
    clean = truth_of(synchronised(), n=200)
    assert ("a", "started_by", "b", "specified") in as_tuples(clean)
    noisy = truth_of(synchronised({"boundary": 0.2}), n=200)
    # The starts of two hands, each moved by N(0, 0.2): their difference is within the
    # 0.1 s margin about 28 % of the time (2 * Phi(0.1 / (0.2 * sqrt 2)) - 1).
    assert ("a", "b") not in {(c.a1, c.a2) for c in noisy.sttcs}
    hidden = {(x.a1, x.relation, x.a2): x for x in noisy.ambiguous if x.kind == "hidden"}
    share = hidden["a", "started_by", "b"].frequency
    assert 0.15 < share < 0.45
    # A cut shared by one hand moves once: a meets c is still seen every time.
    assert ("a", "meets", "c", "specified") in as_tuples(noisy)
    assert noisy.boundary_noise == 0.2


def test_a_subtask_the_noise_cuts_apart_is_required_in_its_parts() -> None:
    # b starts as a ends, on the other hand: under noise that meets is seen in about
    # 28 % of the demonstrations, and nothing else ties the two.
    actions = [action("a", "left", 2.0), action("b", "right", 1.0)]
    constraints = [constraint("a", "meets", "b")]
    clean = truth_of(make_spec(actions, constraints), n=200)
    assert clean.subtasks == (("a", "b"),)
    noisy = truth_of(make_spec(actions, constraints, noise={"boundary": 0.2}), n=200)
    assert noisy.subtask_names == ("s (1)", "s (2)")
    assert noisy.subtasks == (("a",), ("b",))
    assert noisy.subtask_precedences == ()
