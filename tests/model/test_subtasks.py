"""Subtasks and their precedences: hand-worked partitions, and a reference on random input.

The reference is written here without networkx: components by union-find, the order of
components by a transitive closure, subtasks as the classes of components that reach
each other both ways, and a depth-first search for cycles. On noisy demonstrations the
whole of inference (:func:`infer_constraints`, both methods) must leave the subtask
precedences acyclic.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from itertools import product

import numpy as np
from hypothesis import event, given, settings
from hypothesis import strategies as st

from pipeline.model.apkm import fit_apkm
from pipeline.model.constraints.inference import infer_constraints
from pipeline.model.constraints.subtasks import (
    Merge,
    find_partition,
    non_separating,
    subtask_precedences,
)
from pipeline.model.constraints.task import Method
from pipeline.model.mixture.batched import fit_mixtures
from pipeline.model.relations.allen import RELATIONS, Relation

Constraint = tuple[str, Relation, str]

# --- an independent reference -----------------------------------------------------------


def components(actions: Iterable[str], edges: Iterable[tuple[str, str]]) -> list[list[str]]:
    """Connected components by union-find, each sorted, the list sorted."""
    parent = {a: a for a in actions}

    def root(a: str) -> str:
        while parent[a] != a:
            a = parent[a]
        return a

    for x, y in edges:
        parent[root(x)] = root(y)
    groups: dict[str, list[str]] = {}
    for a in parent:
        groups.setdefault(root(a), []).append(a)
    return sorted(sorted(g) for g in groups.values())


def ordered(relation: str, a1: str, a2: str) -> tuple[str, str] | None:
    """(earlier, later) of a before/after relation, None for any other."""
    return {"before": (a1, a2), "after": (a2, a1)}.get(relation)


def precedences_of(
    subtasks: Sequence[Sequence[str]], relations: Iterable[Constraint]
) -> set[tuple[int, int]]:
    where = {a: i for i, s in enumerate(subtasks) for a in s}
    found = set()
    for a1, r, a2 in relations:
        if (pair := ordered(r, a1, a2)) and where[pair[0]] != where[pair[1]]:
            found.add((where[pair[0]], where[pair[1]]))
    return found


def reference_partition(
    actions: Iterable[str], relations: Sequence[Constraint], linked: Iterable[tuple[str, str]]
) -> tuple[list[tuple[str, ...]], set[tuple[int, int]], list[list[tuple[str, ...]]]]:
    """(subtasks, precedences, parts of each merged subtask)."""
    names = set(actions) | {a for a1, _, a2 in relations for a in (a1, a2)}
    names |= {a for pair in linked for a in pair}
    edges = [(a1, a2) for a1, r, a2 in relations if r not in {"before", "after"}]
    parts = components(names, [*edges, *linked])
    n = len(parts)
    reach = [[i == j for j in range(n)] for i in range(n)]
    for i, j in precedences_of(parts, relations):
        reach[i][j] = True
    for k, i, j in product(range(n), repeat=3):  # k outermost: Warshall's closure
        reach[i][j] = reach[i][j] or (reach[i][k] and reach[k][j])
    classes = components(
        [str(i) for i in range(n)],
        [(str(i), str(j)) for i in range(n) for j in range(n) if reach[i][j] and reach[j][i]],
    )
    merged: list[list[tuple[str, ...]]] = []
    subtasks = []
    for cls in classes:
        members = sorted(int(i) for i in cls)
        subtasks.append(tuple(sorted(a for i in members for a in parts[i])))
        if len(members) > 1:
            merged.append(sorted(tuple(parts[i]) for i in members))
    subtasks.sort()
    return subtasks, precedences_of(subtasks, relations), sorted(merged)


def acyclic(n: int, edges: Iterable[tuple[int, int]]) -> bool:
    """Whether the directed graph on 0..n-1 has no cycle (depth-first, three colours)."""
    successors: dict[int, list[int]] = {i: [] for i in range(n)}
    for i, j in edges:
        successors[i].append(j)
    colour = dict.fromkeys(range(n), 0)  # 0 new, 1 on the path, 2 done

    def visit(i: int) -> bool:
        colour[i] = 1
        for j in successors[i]:
            if colour[j] == 1 or (colour[j] == 0 and not visit(j)):
                return False
        colour[i] = 2
        return True

    return all(colour[i] != 0 or visit(i) for i in range(n))


def test_the_cycle_check_of_the_reference_finds_cycles() -> None:
    assert acyclic(3, [(0, 1), (1, 2), (0, 2)])
    assert not acyclic(3, [(0, 1), (1, 2), (2, 0)])
    assert not acyclic(2, [(1, 1)])
    assert acyclic(0, [])


# --- hand-worked partitions ------------------------------------------------------------


def test_non_separating_relations_make_components_and_before_after_do_not() -> None:
    p = find_partition(
        "abcdefg",
        [
            ("a", "overlaps", "b"),
            ("b", "met_by", "c"),
            ("d", "equals", "e"),
            ("c", "before", "d"),
            ("f", "after", "e"),
        ],
    )
    assert p.subtasks == (("a", "b", "c"), ("d", "e"), ("f",), ("g",))
    assert p.precedences == ((0, 1), (1, 2))
    assert p.merged == ()


def test_each_of_the_eleven_non_separating_relations_joins_a_pair() -> None:
    for relation in RELATIONS:
        p = find_partition("ab", [("a", relation, "b")])
        if relation in {"before", "after"}:
            assert p.subtasks == (("a",), ("b",))
            assert p.precedences == (((0, 1),) if relation == "before" else ((1, 0),))
        else:
            assert p.subtasks == (("a", "b"),), relation
            assert p.precedences == ()


def test_linked_pairs_join_components_and_a_before_inside_one_orders_nothing() -> None:
    p = find_partition("abcd", [("a", "before", "c")], linked=[("a", "b"), ("d", "c")])
    assert p.subtasks == (("a", "b"), ("c", "d"))
    assert p.precedences == ((0, 1),)
    p = find_partition("ab", [("a", "before", "b")], linked=[("b", "a")])
    assert p.subtasks == (("a", "b"),)
    assert p.precedences == ()
    assert p.merged == ()


def test_subtasks_are_sorted_and_precedences_index_the_sorted_list() -> None:
    p = find_partition(["z", "y", "b", "a"], [("z", "during", "a"), ("y", "before", "b")])
    assert p.subtasks == (("a", "z"), ("b",), ("y",))
    assert p.precedences == ((2, 1),)


def test_actions_named_only_by_a_relation_or_a_link_are_subtasks_too() -> None:
    p = find_partition(["a"], [("a", "before", "b")], linked=[("c", "d")])
    assert p.subtasks == (("a",), ("b",), ("c", "d"))
    assert p.precedences == ((0, 1),)
    assert find_partition([], []).subtasks == ()


def test_two_components_ordered_both_ways_are_merged_and_the_rest_reindexed() -> None:
    relations: list[Constraint] = [
        ("a", "meets", "b"),
        ("c", "meets", "d"),
        ("a", "before", "c"),
        ("b", "after", "d"),  # d before b: c, d lie between a and b
        ("e", "during", "f"),
        ("b", "before", "e"),
        ("a", "before", "b"),  # inside one part: not a reason for the merge
    ]
    p = find_partition("abcdef", relations)
    assert p.subtasks == (("a", "b", "c", "d"), ("e", "f"))
    assert p.precedences == ((0, 1),)
    assert p.merged == (
        Merge(parts=(("a", "b"), ("c", "d")), because=(("a", "before", "c"), ("b", "after", "d"))),
    )


def test_a_cycle_through_three_components_merges_all_three_and_leaves_the_others() -> None:
    relations: list[Constraint] = [
        ("a", "before", "b"),
        ("b", "before", "c"),
        ("c", "before", "a"),
        ("x", "starts", "y"),
        ("y", "before", "a"),
        ("p", "meets", "q"),
        ("q", "after", "p"),  # ordered both ways, but inside one component
    ]
    p = find_partition("abcpqxy", relations)
    assert p.subtasks == (("a", "b", "c"), ("p", "q"), ("x", "y"))
    assert p.precedences == ((2, 0),)
    assert p.merged == (
        Merge(
            parts=(("a",), ("b",), ("c",)),
            because=(("a", "before", "b"), ("b", "before", "c"), ("c", "before", "a")),
        ),
    )


def test_two_separate_merges_are_both_recorded_in_order_of_their_parts() -> None:
    relations: list[Constraint] = [
        ("c", "before", "d"),
        ("d", "before", "c"),
        ("a", "after", "b"),
        ("b", "after", "a"),
    ]
    p = find_partition("abcd", relations)
    assert p.subtasks == (("a", "b"), ("c", "d"))
    assert p.precedences == ()
    assert [m.parts for m in p.merged] == [(("a",), ("b",)), (("c",), ("d",))]
    assert p.merged[0].because == (("a", "after", "b"), ("b", "after", "a"))


def test_non_separating_pairs_by_the_mass_not_ordered_apart() -> None:
    degrees: list[tuple[str, str, dict[Relation, float]]] = [
        ("a", "b", {"contains": 0.86, "started_by": 0.13}),  # 0.99 not apart
        ("a", "c", {"before": 0.04, "overlaps": 0.96}),  # 0.96
        ("b", "c", {"after": 0.2, "met_by": 0.8}),  # 0.8
        ("c", "d", {}),  # nothing observed apart: 1.0
    ]
    assert non_separating(degrees, 0.95) == [("a", "b"), ("a", "c"), ("c", "d")]
    assert non_separating(degrees, 0.8) == [("a", "b"), ("a", "c"), ("b", "c"), ("c", "d")]


def test_subtask_precedences_read_after_the_other_way_and_skip_inner_pairs() -> None:
    subtasks = [("a", "b"), ("c",), ("d",)]
    relations: list[Constraint] = [
        ("a", "before", "b"),  # inside subtask 0
        ("c", "after", "a"),
        ("b", "before", "c"),  # the same precedence again
        ("d", "during", "a"),  # not an order
        ("d", "before", "c"),
    ]
    assert subtask_precedences(subtasks, relations) == ((0, 1), (2, 1))


def test_the_reference_agrees_on_the_docstring_example() -> None:
    relations: list[Constraint] = [
        ("a", "meets", "b"),
        ("c", "meets", "d"),
        ("a", "before", "c"),
        ("d", "before", "b"),
    ]
    assert reference_partition("abcd", relations, []) == (
        [("a", "b", "c", "d")],
        set(),
        [[("a", "b"), ("c", "d")]],
    )


# --- random relations ------------------------------------------------------------------


ORDERS: tuple[Relation, ...] = ("before", "after")
METHODS: tuple[Method, ...] = ("apkm", "symbolic")


@st.composite
def relation_sets(
    draw: st.DrawFn,
) -> tuple[list[str], list[Constraint], list[tuple[str, str]]]:
    names = [f"a{i}" for i in range(draw(st.integers(1, 8)))]
    pairs = st.lists(st.sampled_from(names), min_size=2, max_size=2, unique=True)
    relations: list[Constraint] = []
    if len(names) > 1:
        # Before/after weigh more than 2 of 13, so that orders, and cycles, are common.
        relation = st.one_of(st.sampled_from(ORDERS), st.sampled_from(RELATIONS))
        for a1, a2 in draw(st.lists(pairs, max_size=12)):
            relations.append((a1, draw(relation), a2))
    linked = [(x, y) for x, y in draw(st.lists(pairs, max_size=3))] if len(names) > 1 else []
    return names, relations, linked


@settings(max_examples=300, deadline=None)
@given(relation_sets())
def test_partitions_of_random_relations_are_acyclic_partitions_that_keep_ties(
    given_input: tuple[list[str], list[Constraint], list[tuple[str, str]]],
) -> None:
    actions, relations, linked = given_input
    p = find_partition(actions, relations, linked)
    event(f"{len(p.merged)} merged" if p.merged else "no merge")
    # A partition: every action in exactly one subtask; sorted tuples sorted by first.
    members = [a for s in p.subtasks for a in s]
    assert sorted(members) == sorted(set(actions))
    assert len(members) == len(set(members))
    assert all(list(s) == sorted(s) and s for s in p.subtasks)
    assert [s[0] for s in p.subtasks] == sorted(s[0] for s in p.subtasks)
    # Precedences: sorted, distinct, between distinct subtasks, and acyclic.
    assert list(p.precedences) == sorted(set(p.precedences))
    assert all(i != j and max(i, j) < len(p.subtasks) for i, j in p.precedences)
    assert acyclic(len(p.subtasks), p.precedences)
    # Every non-separating relation and every linked pair lies inside one subtask.
    where = {a: k for k, s in enumerate(p.subtasks) for a in s}
    for a1, r, a2 in relations:
        if r not in {"before", "after"}:
            assert where[a1] == where[a2], (a1, r, a2)
    for x, y in linked:
        assert where[x] == where[y]
    # Each merge's parts make up one subtask, and its reasons are orders between parts.
    for merge in p.merged:
        assert len(merge.parts) > 1
        whole = tuple(sorted(a for part in merge.parts for a in part))
        assert whole in p.subtasks
        part_of = {a: k for k, part in enumerate(merge.parts) for a in part}
        assert merge.because
        for a1, r, a2 in merge.because:
            assert (a1, r, a2) in relations
            assert r in {"before", "after"}
            assert part_of[a1] != part_of[a2]
    # All of it as the reference, which merges exactly what is ordered both ways.
    subtasks, precedences, merged = reference_partition(actions, relations, linked)
    assert list(p.subtasks) == subtasks
    assert set(p.precedences) == precedences
    assert sorted(sorted(m.parts) for m in p.merged) == merged


# --- noisy demonstrations through the whole inference ----------------------------------


GAP = st.sampled_from([-0.5, 0.0, 0.0, 1.0, 1.0])  # overlap, meet or pause
LENGTH = st.integers(1, 6).map(lambda i: i * 0.5)


Timeline = dict[str, tuple[float, float]]

# Two modes that order two components both ways when they are told apart (see the test
# after the property): p1 | q1 meets q2 | p2, and p1 meets p3 meets p2.
PLANTED: tuple[Timeline, Timeline] = (
    {"p1": (0.0, 1.0), "q1": (2.0, 3.0), "q2": (3.0, 4.0), "p2": (5.0, 6.0)},
    {"p1": (0.0, 1.0), "p3": (1.0, 5.0), "p2": (5.0, 6.0)},
)


@st.composite
def mode_timeline(draw: st.DrawFn, n: int) -> Timeline:
    """Some of actions a0..a{n-1}, one after the other in a random order."""
    order = draw(st.permutations(range(n)))
    done = [i for i in order if draw(st.integers(0, 3))]  # each left out a quarter of the time
    timeline: Timeline = {}
    t = 0.0
    for i in done:
        start = max(0.0, t + draw(GAP)) if timeline else 0.0
        t = start + draw(LENGTH)
        timeline[f"a{i}"] = (start, t)
    return timeline


@st.composite
def noisy_demonstrations(
    draw: st.DrawFn,
) -> tuple[list[str], list[str], np.ndarray, np.ndarray]:
    """Demos of up to 11 actions done in one of two modes, jittered, some labels missed.

    Each mode does some of 1-6 actions in a random order; actions never done together
    are never related, which is one way components get ordered both ways. Half of the
    examples add the planted modes, whose components are ordered both ways unless the
    jitter blurs them.
    """
    n = draw(st.integers(1, 6))
    modes = [draw(mode_timeline(n)) for _ in range(2)]
    if draw(st.booleans()):
        shift = draw(st.sampled_from([0.0, 2.0, 20.0]))  # overlapping the others, or not
        for mode, planted in zip(modes, PLANTED, strict=True):
            mode |= {a: (s + shift, e + shift) for a, (s, e) in planted.items()}
    jitter = draw(st.sampled_from([0.0, 0.05, 0.2, 0.5]))
    missed = draw(st.sampled_from([0.0, 0.1]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    demo: list[str] = []
    action: list[str] = []
    start: list[float] = []
    end: list[float] = []
    for d in range(draw(st.integers(2, 8))):
        for name, (s, e) in modes[draw(st.integers(0, 1))].items():
            if rng.random() < missed:
                continue
            ds, de = rng.normal(0.0, jitter, 2) if jitter else (0.0, 0.0)
            demo.append(f"d{d}")
            action.append(name)
            start.append(max(0.0, s + float(ds)))
            end.append(max(start[-1] + 0.2, e + float(de)))
    if not demo:  # nothing observed at all: one action alone
        demo, action, start, end = ["d0"], ["a0"], [0.0], [1.0]
    return demo, action, np.array(start), np.array(end)


@settings(max_examples=60, deadline=None)
@given(noisy_demonstrations())
def test_inferred_precedences_of_noisy_demonstrations_are_acyclic(
    observations: tuple[list[str], list[str], np.ndarray, np.ndarray],
) -> None:
    apkm = fit_apkm(*observations, fitter=fit_mixtures)
    for method in METHODS:
        model = infer_constraints(apkm, method=method)
        event(f"{method}: {'merged' if model.merged_subtasks else 'no merge'}")
        members = sorted(a for s in model.subtasks for a in s)
        assert members == sorted(apkm.actions)
        assert acyclic(len(model.subtasks), model.subtask_precedences)
        sttcs = [(c.a1, c.relation, c.a2) for c in model.sttcs]
        assert set(model.subtask_precedences) == precedences_of(model.subtasks, sttcs)


def test_actions_never_seen_together_can_order_two_subtasks_both_ways() -> None:
    # Demos of one kind: p1 | q1 meets q2 | p2; of the other: p1 meets p3 meets p2. p3 and
    # q1, q2 never co-occur, so nothing ties them, and p1 before q1, q2 before p2 order
    # the two components both ways: they are merged.
    demo, action, start, end = [], [], [], []
    for d in range(4):
        for name, (s, e) in PLANTED[d % 2].items():
            demo.append(f"d{d}")
            action.append(name)
            start.append(s + 0.01 * d)
            end.append(e + 0.01 * d)
    apkm = fit_apkm(demo, action, np.array(start), np.array(end), fitter=fit_mixtures)
    for method in METHODS:
        model = infer_constraints(apkm, method=method)
        assert model.subtasks == (("p1", "p2", "p3", "q1", "q2"),)
        assert model.subtask_precedences == ()
        assert model.merged_subtasks == (
            Merge(
                parts=(("p1", "p2", "p3"), ("q1", "q2")),
                because=(
                    ("p1", "before", "q1"),
                    ("p1", "before", "q2"),
                    ("p2", "after", "q1"),
                    ("p2", "after", "q2"),
                ),
            ),
        )
