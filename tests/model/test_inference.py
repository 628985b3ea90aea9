"""Constraint inference: crisp demonstrations, the baseline, and consistency by brute force.

Consistency is checked independently of the module: a composition table built here
from integer intervals, a naive fixpoint path consistency over relation-name sets, and,
for few actions, a search for integer endpoints that realise the chosen relations.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.errors import InfeasibleError
from pipeline.model.apkm import APKM, DurationStats, PairModel, fit_apkm
from pipeline.model.constraints.baseline import (
    relation_counts,
    relation_counts_of,
    symbolic_degrees,
)
from pipeline.model.constraints.inference import (
    DEFAULT_TAU,
    GreedyAssigner,
    assign_sttcs,
    find_ssttcs,
    find_subtasks,
    infer_constraints,
    pair_degrees,
)
from pipeline.model.constraints.task import STTC, PairDegrees
from pipeline.model.mixture import Mixture
from pipeline.model.relations.allen import (
    ALL,
    KEYPOINTS,
    RELATIONS,
    Keypoints,
    Relation,
    classify,
    converse,
    mask,
    relations_of,
)
from pipeline.model.relations.network import closure, path_consistent

Interval = tuple[float, float]

# One configuration per relation of (a, b), all gaps and durations 1 s >> eps = 0.1 s.
CRISP: dict[Relation, tuple[Interval, Interval]] = {
    "before": ((0, 1), (2, 3)),
    "meets": ((0, 1), (1, 2)),
    "overlaps": ((0, 2), (1, 3)),
    "starts": ((0, 1), (0, 2)),
    "during": ((1, 2), (0, 3)),
    "finishes": ((1, 2), (0, 2)),
    "equals": ((0, 1), (0, 1)),
    "after": ((2, 3), (0, 1)),
    "met_by": ((1, 2), (0, 1)),
    "overlapped_by": ((1, 3), (0, 2)),
    "started_by": ((0, 2), (0, 1)),
    "contains": ((0, 3), (1, 2)),
    "finished_by": ((0, 2), (1, 2)),
}
CONVERSE_OF: dict[Relation, Relation] = {
    "before": "after",
    "meets": "met_by",
    "overlaps": "overlapped_by",
    "starts": "started_by",
    "during": "contains",
    "finishes": "finished_by",
    "equals": "equals",
}
CONVERSE_OF |= {v: k for k, v in CONVERSE_OF.items()}


def fit(demos: Sequence[dict[str, Interval]]) -> APKM:
    """Fit an APKM of demonstrations given as action -> (start, end), 100 s apart."""
    demo, action, start, end = [], [], [], []
    for i, intervals in enumerate(demos):
        for a, (s, e) in intervals.items():
            demo.append(f"d{i}")
            action.append(a)
            start.append(100.0 * i + s)
            end.append(100.0 * i + e)
    return fit_apkm(demo, action, np.array(start), np.array(end))


# --- An independent Allen algebra ------------------------------------------------------


def crisp(x: tuple[int, int], y: tuple[int, int]) -> Relation:  # noqa: PLR0911 - a table
    """The relation of integer intervals x, y, from endpoint comparisons written out."""
    (s1, e1), (s2, e2) = x, y
    if e1 < s2:
        return "before"
    if e1 == s2:
        return "meets"
    if s1 < s2 < e1 < e2:
        return "overlaps"
    if s1 == s2 and e1 < e2:
        return "starts"
    if s1 > s2 and e1 < e2:
        return "during"
    if s1 > s2 and e1 == e2:
        return "finishes"
    if s1 == s2 and e1 == e2:
        return "equals"
    return CONVERSE_OF[crisp(y, x)]


_SMALL = list(itertools.combinations(range(6), 2))
COMPOSE: dict[tuple[Relation, Relation], set[Relation]] = {}
for _a, _b, _c in itertools.product(_SMALL, repeat=3):
    COMPOSE.setdefault((crisp(_a, _b), crisp(_b, _c)), set()).add(crisp(_a, _c))

Network = dict[tuple[str, str], set[Relation]]


def naive_pc(actions: Sequence[str], sttcs: Sequence[STTC]) -> bool:
    """Path consistency to a fixpoint over all triangles; False if a set empties."""
    return all(naive_closure(actions, sttcs).values())


def naive_closure(actions: Sequence[str], sttcs: Sequence[STTC]) -> Network:
    """The relation sets of every ordered pair at the fixpoint (some empty if none)."""
    rel: Network = {(x, y): set(RELATIONS) for x in actions for y in actions if x != y}
    for c in sttcs:
        rel[c.a1, c.a2] &= {c.relation}
        rel[c.a2, c.a1] &= {CONVERSE_OF[c.relation]}
    changed = True
    while changed:
        changed = False
        for x, y, z in itertools.permutations(actions, 3):
            allowed = set().union(*(COMPOSE[p, q] for p in rel[x, z] for q in rel[z, y]))
            if not rel[x, y] <= allowed:
                rel[x, y] &= allowed
                changed = True
    return rel


def realisable(actions: Sequence[str], sttcs: Sequence[STTC]) -> bool:
    """Whether integer endpoints in 0 .. 2n - 1 satisfy every STTC (backtracking)."""
    grid = list(itertools.combinations(range(2 * len(actions)), 2))
    placed: dict[str, tuple[int, int]] = {}

    def extend(i: int) -> bool:
        if i == len(actions):
            return True
        a = actions[i]
        for interval in grid:
            placed[a] = interval
            if all(
                crisp(placed[c.a1], placed[c.a2]) == c.relation
                for c in sttcs
                if a in {c.a1, c.a2} and c.a1 in placed and c.a2 in placed
            ) and extend(i + 1):
                return True
            del placed[a]
        return False

    return extend(0)


def test_the_independent_composition_table_agrees_with_known_entries() -> None:
    assert COMPOSE["before", "before"] == {"before"}
    assert COMPOSE["meets", "during"] == {"overlaps", "starts", "during"}
    assert len(COMPOSE["before", "after"]) == 13


# --- Crisp demonstrations --------------------------------------------------------------


@pytest.mark.parametrize("relation", RELATIONS)
def test_one_crisp_demonstration_gives_its_relation_and_swapped_its_converse(
    relation: Relation,
) -> None:
    x, y = CRISP[relation]
    assert classify(*x, *y, eps=0.1) == relation
    for (ia, ib), expected in (((x, y), relation), ((y, x), converse(relation))):
        model = infer_constraints(fit([{"a": ia, "b": ib}]))
        assert [(c.a1, c.relation, c.a2) for c in model.sttcs] == [("a", expected, "b")]
        assert model.sttcs[0].degree == pytest.approx(1.0, abs=1e-9)
        assert model.dropped == ()
        others = [d for r, d in model.relations[0].degrees.items() if r != expected]
        assert max(others) < 1e-9


def test_infer_constraints_records_actions_durations_and_parameters() -> None:
    model = infer_constraints(fit([{"b": (0, 1), "a": (2, 4), "c": (3, 5)}]), epsilon=0.2, tau=0.6)
    assert model.actions == ("a", "b", "c")
    assert [(p.a1, p.a2) for p in model.relations] == [("a", "b"), ("a", "c"), ("b", "c")]
    assert model.durations["a"] == DurationStats(1, 2.0, 0.0, 2.0, 2.0, start=2.0)
    assert (model.parameters.epsilon, model.parameters.tau, model.parameters.method) == (
        0.2,
        0.6,
        "apkm",
    )
    assert model.parameters.fit is not None
    assert model.parameters.fit.mixture.max_components == 10
    assert model.subtasks == (("a", "c"), ("b",))
    assert model.subtask_precedences == ((1, 0),)  # b before a and b before c


def test_infer_constraints_rejects_bad_parameters() -> None:
    apkm = fit([{"a": (0, 1), "b": (2, 3)}])
    with pytest.raises(ValueError, match="unknown inference method 'fuzzy'"):
        infer_constraints(apkm, method="fuzzy")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"tau must be in \[0, 1\]"):
        infer_constraints(apkm, tau=1.5)
    with pytest.raises(ValueError, match="equality margin eps must be >= 0"):
        infer_constraints(apkm, epsilon=-1.0)
    assert infer_constraints(apkm).parameters.tau == DEFAULT_TAU


# --- The pure-symbolic baseline --------------------------------------------------------


def test_symbolic_degrees_are_relative_frequencies_of_crisp_relations() -> None:
    before: dict[str, Interval] = {"a": (0, 1), "b": (2, 3)}
    meets: dict[str, Interval] = {"a": (0, 1), "b": (1, 2)}
    apkm = fit([before, meets, before])
    (degrees,) = pair_degrees(apkm, method="symbolic")
    assert degrees.degrees["before"] == pytest.approx(2 / 3)
    assert degrees.degrees["meets"] == pytest.approx(1 / 3)
    assert sum(degrees.degrees.values()) == pytest.approx(1.0)
    model = infer_constraints(apkm, tau=0.5, method="symbolic")
    assert [(c.a1, c.relation, c.a2) for c in model.sttcs] == [("a", "before", "b")]
    assert model.sttcs[0].degree == pytest.approx(2 / 3)
    assert model.parameters.method == "symbolic"


def test_symbolic_degrees_skip_observation_pairs_that_match_no_relation() -> None:
    # [0, 0.15] against [0.1, 1] with eps 0.1: ss and es are both equals, no relation.
    apkm = fit([{"a": (0, 0.15), "b": (0.1, 1)}, {"a": (0, 1), "b": (2, 3)}])
    assert symbolic_degrees(apkm.pairs["a", "b"], 0.1)["before"] == 1.0
    only_short = fit([{"a": (0, 0.15), "b": (0.1, 1)}])
    assert set(symbolic_degrees(only_short.pairs["a", "b"], 0.1).values()) == {0.0}
    assert infer_constraints(only_short, method="symbolic").sttcs == ()


ends = st.integers(0, 12).map(lambda i: i * 0.05)


@settings(max_examples=60, deadline=None)
@given(ends, ends, ends, ends)
def test_symbolic_degrees_classify_each_row_as_classify_does(
    s1: float, d1: float, s2: float, d2: float
) -> None:
    e1, e2 = s1 + d1 + 0.05, s2 + d2 + 0.05
    diffs = {"ss": s1 - s2, "se": s1 - e2, "es": e1 - s2, "ee": e1 - e2}
    pair = PairModel.of("a", "b", {k: np.array([diffs[k]]) for k in KEYPOINTS}, {})
    got = symbolic_degrees(pair, 0.1)
    try:
        expected = classify(s1, e1, s2, e2, eps=0.1)
    except ValueError:
        assert set(got.values()) == {0.0}
    else:
        assert got[expected] == 1.0


@settings(max_examples=40, deadline=None)
@given(st.lists(st.lists(st.tuples(ends, ends, ends, ends), max_size=6), max_size=5))
def test_counts_of_many_blocks_are_each_blocks_own_counts(
    blocks: list[list[tuple[float, float, float, float]]],
) -> None:
    # Rows in frames of 0.05 s around the margin 0.1 s, some matching no relation.
    arrays = [np.array(rows, dtype=np.float64).reshape(-1, 4).T - 0.3 for rows in blocks]
    got = relation_counts_of(arrays, 0.1)
    assert got.shape == (len(arrays), len(RELATIONS))
    for block, row in zip(arrays, got, strict=True):
        expected = relation_counts(dict(zip(KEYPOINTS, block, strict=True)), 0.1)
        assert row.tolist() == expected.tolist()
    with pytest.raises(ValueError, match="eps"):
        relation_counts_of(arrays, -1.0)


# --- STTC assignment -------------------------------------------------------------------


def test_a_candidate_contradicting_two_chosen_ones_is_dropped_naming_them() -> None:
    degrees = [
        PairDegrees("a", "b", {"before": 0.9, "meets": 0.1}),
        PairDegrees("b", "c", {"during": 0.8}),
        PairDegrees("a", "c", {"after": 0.7}),
        PairDegrees("c", "d", {"before": 0.4}),  # below tau
    ]
    chosen, dropped = assign_sttcs(degrees, 0.5)
    assert chosen == (STTC("a", "before", "b", 0.9), STTC("b", "during", "c", 0.8))
    assert len(dropped) == 1
    assert dropped[0].candidate == STTC("a", "after", "c", 0.7)
    assert dropped[0].conflicts_with == chosen


def test_assign_sttcs_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="distinct pairs"):
        assign_sttcs([PairDegrees("a", "b", {}), PairDegrees("b", "a", {})], 0.5)
    with pytest.raises(ValueError, match="distinct pairs"):
        assign_sttcs([PairDegrees("a", "a", {})], 0.5)
    with pytest.raises(ValueError, match=r"degree of a before b must be in \[0, 1\]"):
        assign_sttcs([PairDegrees("a", "b", {"before": math.nan})], 0.5)
    with pytest.raises(ValueError, match="tau"):
        assign_sttcs([], -0.1)


def test_ties_go_to_the_earlier_pair_and_the_earlier_relation() -> None:
    degrees = [
        PairDegrees("b", "c", {"after": 0.8, "before": 0.8}),
        PairDegrees("a", "b", {"before": 0.8}),
        PairDegrees("a", "c", {"before": 0.8}),
    ]
    chosen, _ = assign_sttcs(degrees, 0.5)
    assert [(c.a1, c.relation, c.a2) for c in chosen] == [
        ("a", "before", "b"),
        ("a", "before", "c"),
        ("b", "before", "c"),
    ]


DEGREE = st.one_of(st.sampled_from([0.5, 0.75, 1.0]), st.floats(0.0, 1.0))


@st.composite
def degree_graphs(draw: st.DrawFn, most: int = 6) -> tuple[list[str], list[PairDegrees]]:
    n = draw(st.integers(2, most))
    actions = [f"a{i}" for i in range(n)]
    degrees = []
    for a1, a2 in itertools.combinations(actions, 2):
        if draw(st.integers(0, 5)) == 0:
            continue  # never co-occurred
        r1, r2 = draw(st.sampled_from(RELATIONS)), draw(st.sampled_from(RELATIONS))
        d1 = draw(DEGREE)
        degrees.append(PairDegrees(a1, a2, {r2: draw(st.floats(0.0, d1)), r1: d1}))
    return actions, degrees


def expected_candidates(degrees: Sequence[PairDegrees], tau: float) -> list[STTC]:
    found = []
    for pd in degrees:
        best = max(pd.degrees.get(r, 0.0) for r in RELATIONS)
        first = next(r for r in RELATIONS if pd.degrees.get(r, 0.0) == best)
        if best > 0.0 and best >= tau:
            found.append(STTC(pd.a1, first, pd.a2, best))
    return sorted(found, key=lambda c: (-c.degree, c.a1, c.a2, c.relation))


@settings(max_examples=80, deadline=None)
@given(degree_graphs(), st.sampled_from([0.0, 0.3, DEFAULT_TAU, 0.8]))
def test_assignment_is_consistent_and_every_dropped_candidate_conflicts(
    graph: tuple[list[str], list[PairDegrees]], tau: float
) -> None:
    actions, degrees = graph
    chosen, dropped = assign_sttcs(degrees, tau)
    # Atomic networks: path consistency decides consistency.
    assert naive_pc(actions, chosen)
    candidates = expected_candidates(degrees, tau)
    decided = {c.a1 + c.a2: c for c in chosen} | {
        d.candidate.a1 + d.candidate.a2: d.candidate for d in dropped
    }
    assert sorted(decided.values(), key=candidates.index) == candidates
    assert list(chosen) == [c for c in candidates if c in chosen]
    for d in dropped:
        position = candidates.index(d.candidate)
        before_it = [c for c in chosen if candidates.index(c) < position]
        assert not naive_pc(actions, [*before_it, d.candidate])
        assert d.conflicts_with
        assert set(d.conflicts_with) <= set(before_it)
        assert not naive_pc(actions, [*d.conflicts_with, d.candidate])


@st.composite
def degree_series(draw: st.DrawFn) -> list[list[PairDegrees]]:
    """Degrees after each step of a learner: each step rescales some of the last ones
    (so that the candidates keep a prefix, or reorder), now and then another graph."""
    _, degrees = draw(degree_graphs())
    series = [degrees]
    for _ in range(draw(st.integers(1, 5))):
        if draw(st.integers(0, 4)) == 0:
            series.append(draw(degree_graphs())[1])
            continue
        factor = st.sampled_from([1.0, 1.0, 1.0, 0.95, 0.5])
        series.append(
            [
                PairDegrees(p.a1, p.a2, {r: d * draw(factor) for r, d in p.degrees.items()})
                for p in series[-1]
            ]
        )
    return series


@settings(max_examples=80, deadline=None)
@given(degree_series(), st.sampled_from([0.0, 0.3, DEFAULT_TAU]))
def test_an_assigner_called_step_after_step_chooses_as_a_fresh_assignment(
    series: list[list[PairDegrees]], tau: float
) -> None:
    assigner = GreedyAssigner()
    for degrees in series:
        assert assigner.assign(degrees, tau) == assign_sttcs(degrees, tau)


@settings(max_examples=40, deadline=None)
@given(degree_graphs(most=4), st.sampled_from([0.0, DEFAULT_TAU]))
def test_the_chosen_sttcs_have_integer_endpoints_that_realise_them(
    graph: tuple[list[str], list[PairDegrees]], tau: float
) -> None:
    actions, degrees = graph
    chosen, _ = assign_sttcs(degrees, tau)
    assert realisable(actions, chosen)


# Networks of single relations on up to 5 actions: (x, y) with x < y -> its relation.
ATOMIC_NETWORKS = st.integers(2, 5).flatmap(
    lambda n: st.dictionaries(
        st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)).filter(lambda e: e[0] < e[1]),
        st.sampled_from(RELATIONS),
    )
)


@settings(max_examples=80, deadline=None)
@given(ATOMIC_NETWORKS)
def test_path_consistent_agrees_with_the_naive_fixpoint(
    edges: dict[tuple[int, int], Relation],
) -> None:
    sttcs = [STTC(f"a{x}", r, f"a{y}", 1.0) for (x, y), r in edges.items()]
    actions = sorted({a for c in sttcs for a in (c.a1, c.a2)})
    masks = {(c.a1, c.a2): mask([c.relation]) for c in sttcs}
    assert path_consistent(masks) == naive_pc(actions, sttcs)


@settings(max_examples=80, deadline=None)
@given(ATOMIC_NETWORKS)
def test_the_closure_is_the_naive_fixpoint_or_names_the_contradiction(
    edges: dict[tuple[int, int], Relation],
) -> None:
    sttcs = [STTC(f"a{x}", r, f"a{y}", 1.0) for (x, y), r in edges.items()]
    actions = [f"a{i}" for i in range(6)]
    expected = naive_closure(actions, sttcs)
    triples = [(c.a1, c.relation, c.a2) for c in sttcs]
    if not all(expected.values()):
        with pytest.raises(InfeasibleError, match="contradict each other") as info:
            closure(actions, triples)
        assert set(info.value.conflicts) <= {" ".join(t) for t in triples}
        return
    got = closure(actions, triples)
    assert set(got) == {(x, y) for x, y in itertools.combinations(actions, 2)}
    for (x, y), m in got.items():
        assert set(relations_of(m)) == expected[x, y]


def test_path_consistent_takes_unions_and_rejects_bad_masks() -> None:
    b_or_m = mask(["before", "meets"])
    assert path_consistent({("a", "b"): b_or_m, ("b", "c"): b_or_m, ("a", "c"): ALL})
    assert not path_consistent(
        {("a", "b"): b_or_m, ("b", "c"): b_or_m, ("a", "c"): mask(["after", "equals"])}
    )
    assert not path_consistent({("a", "b"): mask(["before"]), ("b", "a"): mask(["before"])})
    assert path_consistent({})
    with pytest.raises(ValueError, match="distinct actions"):
        path_consistent({("a", "a"): ALL})
    with pytest.raises(ValueError, match="mask in 0"):
        path_consistent({("a", "b"): ALL + 1})


# --- Subtasks --------------------------------------------------------------------------


def test_subtasks_are_components_of_non_separating_sttcs_with_precedences() -> None:
    sttcs = [
        STTC("cut", "overlaps", "hold knife", 1.0),
        STTC("hold knife", "during", "hold board", 1.0),
        STTC("pour", "equals", "hold bowl", 1.0),
        STTC("cut", "before", "pour", 1.0),
        STTC("stir", "after", "hold bowl", 1.0),
        STTC("hold board", "meets", "wipe", 1.0),
        STTC("cut", "before", "hold knife", 0.1),  # inside one subtask: no precedence
    ]
    actions = ["cut", "hold board", "hold bowl", "hold knife", "idle", "pour", "stir", "wipe"]
    partition = find_subtasks(actions, sttcs)
    assert partition.subtasks == (
        ("cut", "hold board", "hold knife", "wipe"),
        ("hold bowl", "pour"),
        ("idle",),
        ("stir",),
    )
    assert partition.precedences == ((0, 1), (1, 3))


# --- SSTTCs ----------------------------------------------------------------------------


def test_contains_with_half_a_second_at_both_ends_gives_ssttcs_with_signs() -> None:
    jitter = [-0.03, -0.01, 0.0, 0.01, 0.02, 0.03]
    demos = [{"hold cup": (0.0, 3.0 + j), "pour milk": (0.5 - j, 2.5 + 2 * j)} for j in jitter]
    apkm = fit(demos)
    model = infer_constraints(apkm)
    assert [(c.a1, c.relation, c.a2) for c in model.sttcs] == [
        ("hold cup", "contains", "pour milk")
    ]
    ss, ee = model.ssttcs
    assert (ss.keypoints, ee.keypoints) == ("start-start", "end-end")
    assert ss.mean == pytest.approx(-0.5, abs=0.02)  # s_hold - s_pour
    assert ee.mean == pytest.approx(0.5, abs=0.02)  # e_hold - e_pour
    assert (ss.n, ee.n) == (6, 6)
    assert ss.relation == "contains"
    assert ss.weight == pytest.approx(1.0)
    # Read the other way round: pour milk during hold cup, signs flipped.
    during = find_ssttcs(apkm, [STTC("pour milk", "during", "hold cup", 1.0)])
    assert [(s.keypoints, round(s.mean, 1)) for s in during] == [
        ("start-start", 0.5),
        ("end-end", -0.5),
    ]


def _mix(weights: list[float], means: list[float]) -> Mixture:
    return Mixture(np.array(weights), np.array(means), np.full(len(means), 0.05), 20)


def test_ssttcs_take_the_heaviest_component_of_the_expected_sign() -> None:
    samples = {k: np.zeros(20) for k in KEYPOINTS}
    mixtures: dict[Keypoints, Mixture] = {
        "ss": _mix([0.1, 0.2, 0.7], [-0.5, -0.05, 0.8]),
        "se": _mix([1.0], [-2.0]),
        "es": _mix([0.6, 0.4], [-0.2, 0.05]),  # no component above eps
        "ee": _mix([0.3, 0.3, 0.4], [-0.6, -0.08, 0.3]),
    }
    pair = PairModel.of("a", "b", samples, mixtures)
    apkm = APKM(("a", "b"), {("a", "b"): pair}, {})
    overlaps = find_ssttcs(apkm, [STTC("a", "overlaps", "b", 1.0)])
    # overlaps: ss before, es after, ee before. es has no component above eps.
    assert [(s.keypoints, s.mean, s.weight, s.n) for s in overlaps] == [
        ("start-start", -0.5, 0.1, 20),
        ("end-end", -0.6, 0.3, 20),
    ]
    # equals: ss and ee inside the margin.
    equals = find_ssttcs(apkm, [STTC("a", "equals", "b", 1.0)])
    assert [(s.keypoints, s.mean) for s in equals] == [
        ("start-start", -0.05),
        ("end-end", -0.08),
    ]
    assert find_ssttcs(apkm, [STTC("a", "before", "c", 1.0)]) == ()
