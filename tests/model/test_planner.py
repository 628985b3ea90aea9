"""The exhaustive temporal planner against hand counts, brute force and Allen's definitions.

The specs are built here as plain data through :func:`task_spec`. Two references are
written independently of the planner: a crisp Allen classifier from Allen's endpoint
definitions (with the equality margin), and a brute force that encodes a spec's rules as
difference constraints itself and checks every order of every hand with Floyd-Warshall.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Iterable, Mapping, Sequence
from itertools import pairwise, permutations, product
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from pipeline.errors import InfeasibleError, SpecError
from pipeline.io.taskspec import read_task_spec
from pipeline.model.planning.stn import PointIndex
from pipeline.model.synthesis.executions import (
    Demonstration,
    Execution,
    enumerate_executions,
    execution_network,
    sample_demonstrations,
)
from pipeline.model.synthesis.spec_builder import task_spec
from pipeline.model.synthesis.taskspec import TaskSpec

POURING = Path(__file__).parents[2] / "sample_logs" / "specs" / "pouring.toml"
EPS = 0.1  # s: the equality margin of the pipeline's crisp relations
NS = 1e9

RELATIONS = (
    "before", "meets", "overlaps", "starts", "during", "finishes", "equals",
    "after", "met_by", "overlapped_by", "started_by", "contains", "finished_by",
)  # fmt: skip

# --- building specs -------------------------------------------------------------------


def action(
    verb: str, hand: str, mean: float = 1.0, std: float = 0.1, subtask: str = "s"
) -> dict[str, Any]:
    return {
        "verb": verb,
        "hand": hand,
        "duration": {"mean": mean, "std": std},
        "subtask": subtask,
    }


def constraint(a1: str, relation: str, a2: str, **offsets: tuple[float, float]) -> dict[str, Any]:
    """``a1 relation a2``; offsets by keyword, ``start_end=(mean, std)``."""
    gaps = {k.replace("_", "-"): {"mean": m, "std": s} for k, (m, s) in offsets.items()}
    return {"a1": a1, "relation": relation, "a2": a2, "offsets": gaps}


def make_spec(
    actions: Sequence[Mapping[str, Any]],
    constraints: Sequence[Mapping[str, Any]] = (),
    **extra: Any,
) -> TaskSpec:
    subtasks = list(dict.fromkeys(a["subtask"] for a in actions))
    data = {
        "name": "test",
        "actions": list(actions),
        "subtasks": [{"name": s} for s in subtasks],
        "constraints": list(constraints),
        **extra,
    }
    return task_spec(data)


# --- the independent crisp Allen classifier -------------------------------------------


def order(x: float, y: float, eps: float) -> str:
    """Compare two time points with the equality margin: ``<``, ``=`` or ``>``."""
    if abs(x - y) <= eps:
        return "="
    return "<" if x < y else ">"


# Allen (1983): each relation by how the endpoints of X = [s1, e1] and Y = [s2, e2]
# compare, in the order (s1 ? s2, s1 ? e2, e1 ? s2, e1 ? e2).
ENDPOINTS: dict[str, tuple[str, str, str, str]] = {
    "before": ("<", "<", "<", "<"),  # e1 < s2
    "meets": ("<", "<", "=", "<"),  # e1 = s2
    "overlaps": ("<", "<", ">", "<"),  # s1 < s2 < e1 < e2
    "starts": ("=", "<", ">", "<"),  # s1 = s2, e1 < e2
    "during": (">", "<", ">", "<"),  # s2 < s1, e1 < e2
    "finishes": (">", "<", ">", "="),  # s2 < s1, e1 = e2
    "equals": ("=", "<", ">", "="),  # s1 = s2, e1 = e2
    "after": (">", ">", ">", ">"),  # e2 < s1
    "met_by": (">", "=", ">", ">"),  # e2 = s1
    "overlapped_by": (">", "<", ">", ">"),  # s2 < s1 < e2 < e1
    "started_by": ("=", "<", ">", ">"),  # s1 = s2, e2 < e1
    "contains": ("<", "<", ">", ">"),  # s1 < s2, e2 < e1
    "finished_by": ("<", "<", ">", "="),  # s1 < s2, e1 = e2
}


def allen_relation(x: tuple[float, float], y: tuple[float, float], eps: float) -> str | None:
    """The Allen relation of intervals x and y (seconds) with equality margin eps.

    ``None`` when no relation's endpoint conditions all hold (an interval shorter than
    about 2 eps).
    """
    (s1, e1), (s2, e2) = x, y
    key = (order(s1, s2, eps), order(s1, e2, eps), order(e1, s2, eps), order(e1, e2, eps))
    return next((r for r, conditions in ENDPOINTS.items() if conditions == key), None)


def intervals(demo: Demonstration) -> dict[str, list[tuple[float, float]]]:
    """Every observed interval (s) of each action; a bimanual one has one per hand."""
    found: dict[str, list[tuple[float, float]]] = {}
    for obs in demo.observations:
        found.setdefault(obs.action, []).append((obs.start_ns / NS, obs.end_ns / NS))
    return found


def violations(spec: TaskSpec, demos: Iterable[Demonstration]) -> list[str]:
    """The (demo, constraint, found relation) of every constraint that does not hold."""
    modes = {m.name: m for m in spec.modes}
    bad = []
    for demo in demos:
        observed = intervals(demo)
        for c in (*spec.constraints, *modes[demo.mode].constraints):
            for x, y in product(observed[c.a1], observed[c.a2]):
                found = allen_relation(x, y, EPS)
                if found != c.relation:
                    bad.append(f"{demo.demo_id}: {c.label}, found {found} for {x} and {y}")
    return bad


def test_the_reference_classifier_knows_allen_on_hand_examples() -> None:
    assert allen_relation((0, 1), (2, 3), EPS) == "before"
    assert allen_relation((0, 1), (1.05, 3), EPS) == "meets"
    assert allen_relation((0, 2), (1, 3), EPS) == "overlaps"
    assert allen_relation((1, 2), (0, 3), EPS) == "during"
    assert allen_relation((0, 3), (1, 2), EPS) == "contains"
    assert allen_relation((0, 3), (0.05, 2.95), EPS) == "equals"
    assert allen_relation((2, 3), (0, 1), EPS) == "after"
    assert allen_relation((0, 0.15), (0.1, 1), EPS) is None  # too short for the margin
    # Exactly one relation for every configuration of endpoints in 0..5 (eps = 0).
    for s1, e1, s2, e2 in product(range(6), repeat=4):
        if s1 < e1 and s2 < e2:
            assert allen_relation((s1, e1), (s2, e2), 0.0) is not None


# --- the independent brute force -------------------------------------------------------


def support(mean: float, std: float, floor: float) -> tuple[float, float]:
    lo = max(mean - 3 * std, floor)
    return lo, max(mean + 3 * std, lo)


def reference_executions(spec: TaskSpec) -> set[Execution]:
    """Every (mode, left order, right order) whose rules a timing can meet, by brute force."""
    found = set()
    for mode in spec.modes:
        hands = {a.id: mode.hands.get(a.id, a.hand) for a in spec.actions}
        left = [a for a in spec.action_ids if hands[a] in {"left", "both"}]
        right = [a for a in spec.action_ids if hands[a] in {"right", "both"}]
        base = rules(spec, mode.name)
        for lo, ro in product(permutations(left), permutations(right)):
            if feasible(base, lo, ro):
                found.add(Execution(mode.name, lo, ro))
    return found


Rule = tuple[str, str, float, float]  # lo <= t[second] - t[first] <= hi, points by name


def rules(spec: TaskSpec, mode_name: str) -> list[Rule]:
    """The spec's rules for one mode as difference constraints on named time points."""
    gap = spec.min_gap
    mode = next(m for m in spec.modes if m.name == mode_name)
    out: list[Rule] = []
    for a in spec.actions:
        s, e = f"s {a.id}", f"e {a.id}"
        out.append(("origin", s, 0.0, math.inf))
        floor = spec.duration_floor  # durations are truncated at the least duration
        out.append((s, e, *support(a.duration.mean, a.duration.std, floor)))
        out.append((f"first {a.subtask}", s, 0.0, math.inf))
        out.append((e, f"last {a.subtask}", 0.0, math.inf))
    names = {"ss": "start-start", "se": "start-end", "es": "end-start", "ee": "end-end"}
    for c in (*spec.constraints, *mode.constraints):
        offsets = {names[k]: d for k, d in c.offsets.items()}
        points = (("s", "s"), ("s", "e"), ("e", "s"), ("e", "e"))
        for (p, q), sign in zip(points, ENDPOINTS[c.relation], strict=True):
            x, y = f"{p} {c.a1}", f"{q} {c.a2}"
            key = f"{'start' if p == 's' else 'end'}-{'start' if q == 's' else 'end'}"
            dist = offsets.get(key)
            lo, hi = support(dist.mean, dist.std, gap) if dist else (gap, math.inf)
            if sign == "=":
                out.append((x, y, 0.0, 0.0))
            elif sign == "<":
                out.append((x, y, lo, hi))
            else:
                out.append((y, x, lo, hi))
    orders = list(spec.precedences) + list(pairwise(mode.order))
    out += [(f"last {b}", f"first {a}", gap, math.inf) for b, a in orders]
    return out


def feasible(base: list[Rule], left: Sequence[str], right: Sequence[str]) -> bool:
    """Whether the rules and the hands' orders admit a timing (plain Floyd-Warshall)."""
    hand_rules = [
        (f"e {p}", f"s {n}", 0.0, math.inf) for seq in (left, right) for p, n in pairwise(seq)
    ]
    all_rules = base + hand_rules
    points = sorted({p for r in all_rules for p in r[:2]})
    index = {p: k for k, p in enumerate(points)}
    n = len(points)
    d = [[0.0 if i == j else math.inf for j in range(n)] for i in range(n)]
    for first, second, lo, hi in all_rules:
        i, j = index[first], index[second]
        d[i][j] = min(d[i][j], hi)
        d[j][i] = min(d[j][i], -lo)
    for k, i, j in product(range(n), repeat=3):
        d[i][j] = min(d[i][j], d[i][k] + d[k][j])
    return all(d[i][i] >= -1e-9 for i in range(n))


def planned(spec: TaskSpec) -> set[Execution]:
    executions = enumerate_executions(spec)
    assert len(set(executions)) == len(executions), "an execution is listed twice"
    return set(executions)


# --- enumeration: hand counts -----------------------------------------------------------


def test_two_free_actions_per_hand_give_the_four_combinations_of_orders() -> None:
    spec = make_spec(
        [action("a", "left"), action("b", "left"), action("c", "right"), action("d", "right")]
    )
    assert planned(spec) == {
        Execution("default", ("a", "b"), ("c", "d")),
        Execution("default", ("a", "b"), ("d", "c")),
        Execution("default", ("b", "a"), ("c", "d")),
        Execution("default", ("b", "a"), ("d", "c")),
    }


def test_three_free_actions_of_one_hand_give_all_six_orders() -> None:
    spec = make_spec([action("a", "left"), action("b", "left"), action("c", "left")])
    assert planned(spec) == {
        Execution("default", order, ()) for order in permutations(("a", "b", "c"))
    }


def test_a_meets_chain_admits_one_order() -> None:
    spec = make_spec(
        [action("c", "left"), action("a", "left"), action("b", "left")],
        [constraint("a", "meets", "b"), constraint("b", "meets", "c")],
    )
    assert enumerate_executions(spec) == (Execution("default", ("a", "b", "c"), ()),)


def test_one_before_leaves_the_three_orders_that_keep_it() -> None:
    spec = make_spec(
        [action("a", "left"), action("b", "left"), action("c", "left")],
        [constraint("a", "before", "b")],
    )
    assert planned(spec) == {
        Execution("default", ("a", "b", "c"), ()),
        Execution("default", ("a", "c", "b"), ()),
        Execution("default", ("c", "a", "b"), ()),
    }


def test_constraints_across_hands_fix_the_order_of_each_hand() -> None:
    # a contains c, b contains d, c before d: a must come before b on the left.
    spec = make_spec(
        [
            action("b", "left", 3.0),
            action("a", "left", 3.0),
            action("d", "right"),
            action("c", "right"),
        ],
        [
            constraint("a", "contains", "c"),
            constraint("b", "contains", "d"),
            constraint("c", "before", "d"),
        ],
    )
    assert enumerate_executions(spec) == (Execution("default", ("a", "b"), ("c", "d")),)


def test_modes_are_enumerated_apart_with_their_own_hands() -> None:
    # "usual": a, b on the left (2 orders), c on the right (1); "swapped": all three on
    # the right (6 orders), nothing on the left.
    spec = make_spec(
        [action("a", "left"), action("b", "left"), action("c", "right")],
        modes=[
            {"name": "usual", "weight": 1.0},
            {"name": "swapped", "weight": 1.0, "hands": {"a": "right", "b": "right"}},
        ],
    )
    executions = enumerate_executions(spec)
    by_mode = {m: [e for e in executions if e.mode == m] for m in ("usual", "swapped")}
    assert len(by_mode["usual"]) == 2
    assert len(by_mode["swapped"]) == 6
    assert {e.left for e in by_mode["usual"]} == {("a", "b"), ("b", "a")}
    assert {e.right for e in by_mode["usual"]} == {("c",)}
    assert {e.left for e in by_mode["swapped"]} == {()}
    assert {e.right for e in by_mode["swapped"]} == set(permutations("abc"))
    # Modes come in spec order.
    assert [e.mode for e in executions] == ["usual"] * 2 + ["swapped"] * 6


def test_a_bimanual_action_is_in_the_sequences_of_both_hands() -> None:
    spec = make_spec([action("x", "both"), action("a", "left"), action("b", "right")])
    executions = planned(spec)
    assert executions == {
        Execution("default", left, right)
        for left in (("x", "a"), ("a", "x"))
        for right in (("x", "b"), ("b", "x"))
    }
    bound = make_spec(
        [action("x", "both"), action("a", "left"), action("b", "right")],
        [constraint("x", "meets", "a"), constraint("b", "meets", "x")],
    )
    assert enumerate_executions(bound) == (Execution("default", ("x", "a"), ("b", "x")),)


def test_subtask_precedences_order_the_actions_of_different_subtasks() -> None:
    spec = make_spec(
        [
            action("a", "left", subtask="first"),
            action("b", "left", subtask="second"),
            action("c", "right", subtask="second"),
        ],
        precedences=[{"before": "first", "after": "second"}],
    )
    assert planned(spec) == {Execution("default", ("a", "b"), ("c",))}


def test_more_executions_than_the_limit_is_a_spec_error() -> None:
    spec = make_spec([action("a", "left"), action("b", "left"), action("c", "left")])
    with pytest.raises(SpecError, match="more than 5 executions"):
        enumerate_executions(spec, limit=5)
    assert len(enumerate_executions(spec, limit=6)) == 6


# --- enumeration: sound and exhaustive against the brute force -------------------------


HAND_COUNTED = {
    "free": make_spec([action("a", "left"), action("b", "left"), action("c", "right")]),
    "both": make_spec([action("x", "both"), action("a", "left"), action("b", "right")]),
    "overlaps": make_spec(
        [action("a", "left"), action("b", "right"), action("c", "right")],
        [constraint("a", "overlaps", "b", start_start=(0.4, 0.05))],
    ),
    "modes": make_spec(
        [action("a", "left"), action("b", "left", subtask="t"), action("c", "right")],
        modes=[
            {"name": "one", "weight": 1.0, "order": ["s", "t"]},
            {
                "name": "two",
                "weight": 2.0,
                "hands": {"a": "right"},
                "constraints": [constraint("c", "during", "b")],
            },
        ],
    ),
}


@pytest.mark.parametrize("name", sorted(HAND_COUNTED))
def test_enumeration_equals_the_brute_force_and_every_network_is_consistent(name: str) -> None:
    spec = HAND_COUNTED[name]
    executions = enumerate_executions(spec)
    assert set(executions) == reference_executions(spec)
    for execution in executions:
        network = execution_network(spec, execution)  # raises if inconsistent
        for hand in ("left", "right"):
            for prev, nxt in pairwise(execution.sequence(hand)):
                index = PointIndex(spec.action_ids, spec.subtasks)
                assert network.bounds_of(index.end(prev), index.start(nxt))[0] >= 0.0


DURATIONS = [(1.0, 0.1), (0.5, 0.0), (0.6, 0.2), (2.0, 0.3), (3.0, 0.0)]  # 0.6: floored
OFFSETS = [None, (0.3, 0.0), (0.6, 0.1), (1.5, 0.2)]
STRICT_KEYS = {  # the relation's strict necessary conditions, by offset key
    "before": ["end_start"], "meets": [], "overlaps": ["start_start", "end_start", "end_end"],
    "starts": ["end_end"], "during": ["start_start", "end_end"], "finishes": ["start_start"],
    "equals": [], "after": ["start_end"], "met_by": [],
    "overlapped_by": ["start_start", "start_end", "end_end"], "started_by": ["end_end"],
    "contains": ["start_start", "end_end"], "finished_by": ["start_start"],
}  # fmt: skip


@st.composite
def random_specs(draw: st.DrawFn) -> TaskSpec:
    """Up to four actions (at most three per hand), random constraints, maybe two modes."""
    names = ["a", "b", "c", "d"][: draw(st.integers(2, 4))]
    hands = draw(
        st.lists(
            st.sampled_from(["left", "right", "both"]), min_size=len(names), max_size=len(names)
        ).filter(lambda hs: all(sum(h in {k, "both"} for h in hs) <= 3 for k in ("left", "right")))
    )
    actions = []
    for name, hand in zip(names, hands, strict=True):
        mean, std = draw(st.sampled_from(DURATIONS))
        actions.append(action(name, hand, mean, std, draw(st.sampled_from(["s", "t"]))))
    constraints = []
    for _ in range(draw(st.integers(0, 3))):
        a1, a2 = draw(st.lists(st.sampled_from(names), min_size=2, max_size=2, unique=True))
        relation = draw(st.sampled_from(RELATIONS))
        offsets = {}
        for key in STRICT_KEYS[relation]:
            dist = draw(st.sampled_from(OFFSETS))
            if dist is not None:
                offsets[key] = dist
        constraints.append(constraint(a1, relation, a2, **offsets))
    extra: dict[str, Any] = {}
    subtasks = list(dict.fromkeys(a["subtask"] for a in actions))
    if len(subtasks) == 2 and draw(st.booleans()):
        extra["precedences"] = [{"before": subtasks[0], "after": subtasks[1]}]
    if draw(st.booleans()):
        other = draw(st.sampled_from(names))
        extra["modes"] = [
            {"name": "m1", "weight": 1.0},
            {
                "name": "m2",
                "weight": 1.0,
                "hands": {other: draw(st.sampled_from(["left", "right"]))},
                "order": list(reversed(subtasks)),
            },
        ]
    return make_spec(actions, constraints, **extra)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(random_specs())
def test_enumeration_equals_the_brute_force_on_random_specs(spec: TaskSpec) -> None:
    reference = reference_executions(spec)
    modes_without = {m.name for m in spec.modes} - {e.mode for e in reference}
    event("infeasible" if modes_without else f"{len(reference)} executions")
    if modes_without:
        with pytest.raises(InfeasibleError, match="admits no execution"):
            enumerate_executions(spec)
    else:
        assert planned(spec) == reference


# --- enumeration: errors ---------------------------------------------------------------


def test_contradictory_befores_name_both_constraints() -> None:
    spec = make_spec(
        [action("a", "left"), action("b", "right")],
        [constraint("a", "before", "b"), constraint("b", "before", "a")],
    )
    with pytest.raises(
        InfeasibleError, match=r"mode 'default' admits no execution: constraints conflict: "
    ) as err:
        enumerate_executions(spec)
    message = str(err.value)
    assert "a before b" in message
    assert "b before a" in message
    assert {"a before b", "b before a"} <= set(err.value.conflicts)


def test_a_contains_whose_gaps_the_durations_cannot_fit_names_the_contains() -> None:
    # b (1 s) inside a (1 s) with 0.5 s on either side: impossible.
    spec = make_spec(
        [action("a", "left", 1.0, 0.0), action("b", "right", 1.0, 0.0)],
        [constraint("a", "contains", "b", start_start=(0.5, 0.0), end_end=(0.5, 0.0))],
    )
    with pytest.raises(InfeasibleError, match="a contains b") as err:
        enumerate_executions(spec)
    assert set(err.value.conflicts) == {"a contains b", "duration of a", "duration of b"}


def test_actions_of_one_hand_that_must_overlap_admit_no_order() -> None:
    spec = make_spec(
        [action("a", "left"), action("b", "left")], [constraint("a", "overlaps", "b")]
    )
    with pytest.raises(InfeasibleError, match="a overlaps b") as err:
        enumerate_executions(spec)
    assert "the left hand does" in str(err.value)


def test_the_mode_that_admits_no_execution_is_named() -> None:
    spec = make_spec(
        [action("a", "left"), action("b", "right")],
        [constraint("a", "before", "b")],
        modes=[
            {"name": "fine", "weight": 1.0},
            {"name": "broken", "weight": 1.0, "constraints": [constraint("b", "before", "a")]},
        ],
    )
    with pytest.raises(InfeasibleError, match="mode 'broken' admits no execution"):
        enumerate_executions(spec)


@pytest.mark.parametrize(
    ("actions", "constraints", "message"),
    [
        (
            [action("a", "left"), action("b", "right")],
            [constraint("a", "before", "nothing")],
            "constraints: constraint 'a before nothing' names unknown action 'nothing'",
        ),
        (
            [action("a", "left", -1.0), action("b", "right")],
            [],
            "action 'a': duration mean must be positive, got -1.0",
        ),
        (
            [action("a", "left", 0.0), action("b", "right")],
            [],
            "action 'a': duration mean must be positive",
        ),
        (
            [action("a", "left"), action("b", "right")],
            [constraint("a", "before", "b", start_start=(0.5, 0.1))],
            "'a before b' has no gap 'start-start'; its gaps are end-start",
        ),
        (
            [action("a", "left"), action("b", "right")],
            [constraint("a", "meets", "b", end_start=(0.5, 0.1))],
            "'a meets b' has no gap 'end-start'; its gaps are none",
        ),
        (
            [action("a", "left"), action("b", "right")],
            [constraint("a", "before", "b", end_start=(-0.5, 0.1))],
            "gap 'end-start' of 'a before b' must be positive",
        ),
        (
            [action("a", "left"), action("b", "right")],
            [constraint("a", "during", "a")],
            "relates an action to itself",
        ),
        (
            [action("a", "left"), action("a", "right")],
            [],
            "actions given twice: a",
        ),
    ],
)
def test_a_spec_naming_nothing_or_with_a_void_duration_is_a_spec_error(
    actions: list[dict[str, Any]], constraints: list[dict[str, Any]], message: str
) -> None:
    with pytest.raises(SpecError) as err:
        make_spec(actions, constraints)
    assert message in str(err.value)


def test_a_mode_naming_an_unknown_action_is_a_spec_error() -> None:
    with pytest.raises(SpecError, match="mode 'm': hands names unknown action 'z'"):
        make_spec(
            [action("a", "left"), action("b", "right")],
            modes=[{"name": "m", "weight": 1.0, "hands": {"z": "left"}}],
        )
    with pytest.raises(SpecError, match="mode 'm': constraint 'a before z' names unknown"):
        make_spec(
            [action("a", "left"), action("b", "right")],
            modes=[{"name": "m", "weight": 1.0, "constraints": [constraint("a", "before", "z")]}],
        )


# --- sampling ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def pouring() -> TaskSpec:
    return read_task_spec(POURING)


@pytest.fixture(scope="module")
def pouring_sample(pouring: TaskSpec) -> tuple[Demonstration, ...]:
    return sample_demonstrations(pouring, 200, 7)


def test_the_same_seed_gives_the_same_demonstrations_and_another_seed_others(
    pouring: TaskSpec,
) -> None:
    first = sample_demonstrations(pouring, 5, 1)
    assert sample_demonstrations(pouring, 5, 1) == first
    assert sample_demonstrations(pouring, 5, 2) != first
    assert sample_demonstrations(pouring, 5, 1, stream=1) != first
    assert [d.demo_id for d in first] == [f"demo_00{i}" for i in range(1, 6)]


def test_the_first_demonstrations_do_not_change_when_more_are_asked_for(
    pouring: TaskSpec,
) -> None:
    assert sample_demonstrations(pouring, 20, 3)[:5] == sample_demonstrations(pouring, 5, 3)


def test_given_executions_give_the_same_demonstrations_as_enumerated_ones(
    pouring: TaskSpec,
) -> None:
    executions = enumerate_executions(pouring)
    assert sample_demonstrations(pouring, 3, 4, executions) == sample_demonstrations(pouring, 3, 4)


def test_observations_lie_on_frames_and_never_overlap_within_a_hand(
    pouring: TaskSpec, pouring_sample: tuple[Demonstration, ...]
) -> None:
    coarse = make_spec(
        [
            action("x", "both"),
            action("a", "left", 0.6, 0.2),
            action("b", "right", 0.5, 0.1),
            action("c", "right"),
        ],
        [constraint("x", "meets", "a")],
        noise={"jitter": 0.04, "fps": 25},
    )
    for spec, demos in (
        (pouring, pouring_sample),
        (coarse, sample_demonstrations(coarse, 100, 0)),
    ):
        for demo in demos:
            for hand in ("left", "right"):
                mine = sorted(
                    (o for o in demo.observations if o.hand == hand), key=lambda o: o.start_ns
                )
                for obs in mine:
                    assert obs.end_ns > obs.start_ns
                    for t in (obs.start_ns, obs.end_ns):
                        frames = t * spec.fps / NS
                        assert abs(frames - round(frames)) < 1e-6, (demo.demo_id, obs)
                for prev, nxt in pairwise(mine):
                    assert prev.end_ns <= nxt.start_ns, (demo.demo_id, prev, nxt)


def test_each_demonstration_follows_its_mode_and_execution() -> None:
    spec = HAND_COUNTED["modes"]
    executions = enumerate_executions(spec)
    for demo in sample_demonstrations(spec, 60, 5, executions):
        execution = executions[demo.execution]
        assert demo.mode == execution.mode
        for hand in ("left", "right"):
            done = [o.action for o in demo.observations if o.hand == hand]
            assert tuple(done) == execution.sequence(hand)


def test_modes_are_drawn_by_weight() -> None:
    spec = make_spec(
        [action("a", "left"), action("b", "right")],
        modes=[
            {"name": "often", "weight": 3.0, "constraints": [constraint("a", "before", "b")]},
            {"name": "rarely", "weight": 1.0, "constraints": [constraint("b", "before", "a")]},
        ],
    )
    demos = sample_demonstrations(spec, 200, 11)
    share = sum(d.mode == "often" for d in demos) / len(demos)
    assert share == pytest.approx(0.75, abs=0.1)  # 3 binomial standard deviations
    assert violations(spec, demos) == []


def test_every_pouring_demonstration_meets_every_specified_constraint(
    pouring: TaskSpec, pouring_sample: tuple[Demonstration, ...]
) -> None:
    assert violations(pouring, pouring_sample) == []


@pytest.mark.parametrize("relation", RELATIONS)
@pytest.mark.parametrize("with_offsets", [False, True], ids=["min_gap", "offsets"])
def test_every_demonstration_meets_a_constraint_of_each_relation(
    relation: str, with_offsets: bool
) -> None:
    offsets = dict.fromkeys(STRICT_KEYS[relation], (0.4, 0.05)) if with_offsets else {}
    spec = make_spec(
        [
            action("a", "left", 2.0, 0.3),
            action("b", "right", 1.2, 0.2),
            action("c", "left"),
            action("x", "both", 0.8, 0.1),
        ],
        [constraint("a", relation, "b", **offsets), constraint("c", "meets", "x")],
    )
    demos = sample_demonstrations(spec, 30, RELATIONS.index(relation))
    assert violations(spec, demos) == []


def test_pouring_gaps_of_hold_cup_and_pour_milk_follow_the_offsets(
    pouring_sample: tuple[Demonstration, ...],
) -> None:
    starts, ends = [], []
    for demo in pouring_sample:
        (hold,) = intervals(demo)["hold cup"]
        (pour,) = intervals(demo)["pour milk"]
        starts.append(pour[0] - hold[0])
        ends.append(hold[1] - pour[1])
    # The spec: mean 0.5 s, std 0.08 s, each; labels add jitter and 1/30 s frames.
    for gaps in (starts, ends):
        assert statistics.fmean(gaps) == pytest.approx(0.5, abs=0.05)
        assert statistics.stdev(gaps) < 0.15
        assert min(gaps) > 0.25 - 0.1
