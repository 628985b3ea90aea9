"""Allen's interval algebra against expectations worked out by hand and brute force."""

from __future__ import annotations

import itertools
import time

import pytest
from hypothesis import given
from hypothesis import strategies as st

from pipeline.model.relations import allen
from pipeline.model.relations.allen import (
    ALL,
    COMPOSITION,
    KEYPOINTS,
    RELATIONS,
    Keypoints,
    PointRelation,
    Relation,
    classify,
    compose,
    compose_masks,
    converse,
    converse_mask,
    mask,
    mirror,
    necessary_conditions,
    point_conditions,
    point_relation,
    relations_of,
)

B: PointRelation = "before"
E: PointRelation = "equals"
A: PointRelation = "after"

# Written out independently of the module, from Allen (1983) and the paper's Table II.
INVERSE_PAIRS: list[tuple[Relation, Relation]] = [
    ("before", "after"),
    ("meets", "met_by"),
    ("overlaps", "overlapped_by"),
    ("starts", "started_by"),
    ("during", "contains"),
    ("finishes", "finished_by"),
    ("equals", "equals"),
]
CONVERSE_OF: dict[Relation, Relation] = dict(INVERSE_PAIRS) | {b: a for a, b in INVERSE_PAIRS}

# The paper's equations of the fuzzy relations ("Estimating Degrees of Memberships"),
# in (ss, se, es, ee) order, and the black conditions of Table II.
PAPER_CONDITIONS: dict[Relation, tuple[PointRelation, ...]] = {
    "before": (B, B, B, B),
    "meets": (B, B, E, B),
    "overlaps": (B, B, A, B),
    "starts": (E, B, A, B),
    "during": (A, B, A, B),
    "finishes": (A, B, A, E),
    "equals": (E, B, A, E),
    # The inverses, worked out by hand on the swapped intervals.
    "after": (A, A, A, A),
    "met_by": (A, E, A, A),
    "overlapped_by": (A, B, A, A),
    "started_by": (E, B, A, A),
    "contains": (B, B, A, A),
    "finished_by": (B, B, A, E),
}
NECESSARY: dict[Relation, tuple[Keypoints, ...]] = {
    "before": ("es",),
    "meets": ("es",),
    "overlaps": ("ss", "es", "ee"),
    "starts": ("ss", "ee"),
    "during": ("ss", "ee"),
    "finishes": ("ss", "ee"),
    "equals": ("ss", "ee"),
    "after": ("se",),
    "met_by": ("se",),
    "overlapped_by": ("ss", "se", "ee"),
    "started_by": ("ss", "ee"),
    "contains": ("ss", "ee"),
    "finished_by": ("ss", "ee"),
}

# One hand-built pair of intervals per relation: (s1, e1, s2, e2).
EXAMPLES: dict[Relation, tuple[float, float, float, float]] = {
    "before": (0.0, 1.5, 2.5, 4.0),
    "meets": (0.0, 2.0, 2.0, 4.0),
    "overlaps": (0.0, 2.5, 1.5, 4.0),
    "starts": (0.0, 2.0, 0.0, 4.0),
    "during": (1.0, 3.0, 0.0, 4.0),
    "finishes": (2.0, 4.0, 0.0, 4.0),
    "equals": (0.0, 4.0, 0.0, 4.0),
    "after": (5.0, 6.0, 1.0, 2.0),
    "met_by": (3.0, 5.0, -1.0, 3.0),
    "overlapped_by": (1.0, 5.0, 0.0, 2.0),
    "started_by": (-2.0, 7.0, -2.0, 0.5),
    "contains": (0.0, 10.0, 3.0, 4.0),
    "finished_by": (0.0, 10.0, 9.0, 10.0),
}

SOME: frozenset[Relation] = frozenset(RELATIONS)
SHARE_INTERIOR: frozenset[Relation] = SOME - {"before", "meets", "met_by", "after"}
# Composition entries worked out by hand (a r1 b, b r2 c -> a ? c), checked against
# Allen (1983), Fig. 4.
KNOWN_COMPOSITIONS: list[tuple[Relation, Relation, frozenset[Relation]]] = [
    ("before", "before", frozenset({"before"})),
    ("during", "before", frozenset({"before"})),
    ("meets", "meets", frozenset({"before"})),
    ("overlaps", "overlaps", frozenset({"before", "meets", "overlaps"})),
    ("before", "after", SOME),
    ("after", "before", SOME),
    ("starts", "finishes", frozenset({"during"})),
    ("during", "during", frozenset({"during"})),
    ("starts", "starts", frozenset({"starts"})),
    ("finishes", "finishes", frozenset({"finishes"})),
    ("meets", "during", frozenset({"overlaps", "starts", "during"})),
    ("overlaps", "during", frozenset({"overlaps", "starts", "during"})),
    ("before", "during", frozenset({"before", "meets", "overlaps", "starts", "during"})),
    ("during", "contains", SOME),
    ("contains", "during", SHARE_INTERIOR),
    ("overlaps", "overlapped_by", SHARE_INTERIOR),
    ("overlaps", "meets", frozenset({"before"})),
    ("meets", "overlaps", frozenset({"before"})),
    ("starts", "during", frozenset({"during"})),
    ("finishes", "met_by", frozenset({"after"})),
    ("during", "after", frozenset({"after"})),
    ("starts", "met_by", frozenset({"met_by"})),
    ("finished_by", "meets", frozenset({"meets"})),
    ("meets", "met_by", frozenset({"finishes", "finished_by", "equals"})),
    ("met_by", "meets", frozenset({"starts", "started_by", "equals"})),
]

# Endpoints: arbitrary reals, and a few fixed values so that ties (meets, starts, ...)
# are drawn often.
endpoint = st.one_of(
    st.sampled_from([-1.0, 0.0, 0.5, 1.0, 2.0]),
    st.floats(min_value=-1e3, max_value=1e3, allow_nan=False),
)
interval = st.tuples(endpoint, endpoint).filter(lambda p: p[0] < p[1])


def holds(r: Relation, a: tuple[float, float], b: tuple[float, float], eps: float = 0.0) -> bool:
    """Whether all four point conditions of ``r`` hold for intervals a and b."""
    (s1, e1), (s2, e2) = a, b
    diffs = dict(zip(KEYPOINTS, (s1 - s2, s1 - e2, e1 - s2, e1 - e2), strict=True))
    return all(point_relation(diffs[k], eps) == p for k, p in point_conditions(r).items())


def test_relations_are_the_13_names_in_order() -> None:
    assert RELATIONS == (
        "before",
        "meets",
        "overlaps",
        "starts",
        "during",
        "finishes",
        "equals",
        "after",
        "met_by",
        "overlapped_by",
        "started_by",
        "contains",
        "finished_by",
    )


def test_converse_matches_the_intuitive_pairs_and_is_an_involution() -> None:
    for r, inverse in INVERSE_PAIRS:
        assert converse(r) == inverse
        assert converse(inverse) == r
    for r in RELATIONS:
        assert converse(converse(r)) == r
    assert {r for r in RELATIONS if converse(r) == r} == {"equals"}


def test_point_conditions_match_the_paper() -> None:
    for r in RELATIONS:
        assert point_conditions(r) == dict(zip(KEYPOINTS, PAPER_CONDITIONS[r], strict=True))


def test_point_conditions_of_the_converse_are_the_mirror() -> None:
    flip: dict[PointRelation, PointRelation] = {B: A, E: E, A: B}
    for r in RELATIONS:
        mirrored = {k: flip[point_conditions(r)[mirror(k)]] for k in KEYPOINTS}
        assert point_conditions(converse(r)) == mirrored


def test_point_conditions_are_distinct_and_a_copy() -> None:
    rows = {tuple(point_conditions(r).values()) for r in RELATIONS}
    assert len(rows) == len(RELATIONS)
    point_conditions("before")["ss"] = "after"
    assert point_conditions("before")["ss"] == "before"


def test_mirror_swaps_se_and_es_only() -> None:
    assert [mirror(k) for k in KEYPOINTS] == ["ss", "es", "se", "ee"]


def test_necessary_conditions_are_the_black_ones_of_table_ii() -> None:
    for r in RELATIONS:
        assert necessary_conditions(r) == NECESSARY[r]
        assert set(necessary_conditions(r)) <= set(point_conditions(r))


@given(interval, interval)
def test_the_necessary_conditions_alone_decide_the_relation(
    a: tuple[float, float], b: tuple[float, float]
) -> None:
    # The grey conditions are redundant given s < e: the black ones suffice (eps = 0).
    (s1, e1), (s2, e2) = a, b
    diffs = dict(zip(KEYPOINTS, (s1 - s2, s1 - e2, e1 - s2, e1 - e2), strict=True))
    for r in RELATIONS:
        conditions = point_conditions(r)
        black = all(point_relation(diffs[k], 0.0) == conditions[k] for k in NECESSARY[r])
        assert black == (classify(s1, e1, s2, e2) == r)


def test_point_relation_uses_a_closed_equality_margin() -> None:
    assert point_relation(-0.3, 0.1) == "before"
    assert point_relation(0.3, 0.1) == "after"
    assert point_relation(0.1, 0.1) == "equals"
    assert point_relation(-0.1, 0.1) == "equals"
    assert point_relation(0.0, 0.0) == "equals"
    assert point_relation(1e-12, 0.0) == "after"


def test_point_relation_rejects_bad_margins_and_nan() -> None:
    with pytest.raises(ValueError, match="eps must be >= 0"):
        point_relation(0.0, -0.1)
    with pytest.raises(ValueError, match="eps must be >= 0"):
        point_relation(0.0, float("nan"))
    with pytest.raises(ValueError, match="NaN"):
        point_relation(float("nan"), 0.1)


@pytest.mark.parametrize("r", RELATIONS)
def test_classify_gives_each_relation_and_its_converse_when_swapped(r: Relation) -> None:
    s1, e1, s2, e2 = EXAMPLES[r]
    assert classify(s1, e1, s2, e2) == r
    assert classify(s2, e2, s1, e1) == CONVERSE_OF[r]


def test_classify_applies_the_equality_margin() -> None:
    assert classify(0.0, 1.0, 1.05, 2.0, eps=0.1) == "meets"
    assert classify(0.0, 1.0, 1.05, 2.0) == "before"
    assert classify(1.05, 2.0, 0.0, 1.0, eps=0.1) == "met_by"
    assert classify(0.0, 1.0, 0.08, 0.95, eps=0.1) == "equals"
    assert classify(0.0, 1.0, 0.08, 0.95) == "contains"
    assert classify(0.0, 1.0, 0.5, 1.02, eps=0.1) == "finished_by"


def test_classify_rejects_empty_or_reversed_intervals() -> None:
    with pytest.raises(ValueError, match=r"first interval \[1.0, 1.0\] must have start < end"):
        classify(1.0, 1.0, 0.0, 2.0)
    with pytest.raises(ValueError, match=r"second interval \[3.0, 2.0\] must have start < end"):
        classify(0.0, 1.0, 3.0, 2.0)
    with pytest.raises(ValueError, match="must have start < end"):
        classify(float("nan"), 1.0, 0.0, 2.0)
    with pytest.raises(ValueError, match="eps must be >= 0"):
        classify(0.0, 1.0, 0.0, 2.0, eps=-1.0)


def test_classify_rejects_intervals_too_short_for_the_margin() -> None:
    # ss = -0.1 and es = 0.05 are both "equals": no row of Table II has that.
    with pytest.raises(ValueError, match=r"no Allen relation .* eps=0.1 \(ss equals, se before"):
        classify(0.0, 0.15, 0.1, 1.0, eps=0.1)


@given(interval, interval)
def test_exactly_one_relation_holds_without_margin(
    a: tuple[float, float], b: tuple[float, float]
) -> None:
    matching = [r for r in RELATIONS if holds(r, a, b)]
    assert len(matching) == 1
    assert classify(*a, *b) == matching[0]


@given(
    st.floats(min_value=0.0, max_value=10.0),
    endpoint,
    endpoint,
    st.floats(min_value=0.0, max_value=50.0),
    st.floats(min_value=0.0, max_value=50.0),
)
def test_some_relation_holds_when_both_intervals_exceed_twice_the_margin(
    eps: float, s1: float, s2: float, extra1: float, extra2: float
) -> None:
    # Shorter intervals may fit no row (see the rejection test above); longer ones always
    # do. The 0.1 % and 1e-6 keep float rounding of the differences off the boundary.
    shortest = 2.002 * eps + 1e-6
    a, b = (s1, s1 + shortest + extra1), (s2, s2 + shortest + extra2)
    r = classify(*a, *b, eps=eps)
    assert holds(r, a, b, eps=eps)
    assert classify(*b, *a, eps=eps) == converse(r)


def test_composition_has_known_entries_of_allens_table() -> None:
    for r1, r2, expected in KNOWN_COMPOSITIONS:
        assert compose(r1, r2) == expected, (r1, r2)


def test_equals_is_the_identity_of_composition() -> None:
    for r in RELATIONS:
        assert compose("equals", r) == {r}
        assert compose(r, "equals") == {r}


def test_composition_commutes_with_converse() -> None:
    # (r1 ; r2)^-1 = r2^-1 ; r1^-1
    for r1, r2 in itertools.product(RELATIONS, repeat=2):
        assert compose(converse(r2), converse(r1)) == {converse(r) for r in compose(r1, r2)}


def test_every_composition_is_non_empty_and_a_13_by_13_table() -> None:
    assert len(COMPOSITION) == 13
    assert all(len(row) == 13 for row in COMPOSITION)
    assert all(0 < m <= ALL for row in COMPOSITION for m in row)
    # Allen's table has 409 relations in its 169 entries (a known count, cf. Allen 1983).
    assert sum(len(relations_of(m)) for row in COMPOSITION for m in row) == 409


def test_a_finer_grid_finds_no_further_compositions() -> None:
    # Half-integer endpoints in 0..4 give 9 values: more than the 6 the table is built
    # from. If 6 were not enough this would find relations the table lacks.
    values = [x / 2 for x in range(9)]
    intervals = list(itertools.combinations(values, 2))
    rel = {(x, y): classify(*x, *y) for x, y in itertools.product(intervals, repeat=2)}
    found: dict[tuple[Relation, Relation], set[Relation]] = {}
    for a, b, c in itertools.product(intervals, repeat=3):
        found.setdefault((rel[a, b], rel[b, c]), set()).add(rel[a, c])
    for r1, r2 in itertools.product(RELATIONS, repeat=2):
        assert found[r1, r2] == compose(r1, r2)


@given(interval, interval, interval)
def test_the_relation_of_a_and_c_is_in_the_composition(
    a: tuple[float, float], b: tuple[float, float], c: tuple[float, float]
) -> None:
    assert classify(*a, *c) in compose(classify(*a, *b), classify(*b, *c))


def test_compose_masks_is_the_union_over_members() -> None:
    m1 = mask(["before", "during", "met_by"])
    m2 = mask(["overlaps", "equals"])
    expected: set[Relation] = set()
    for r1, r2 in itertools.product(relations_of(m1), relations_of(m2)):
        expected |= compose(r1, r2)
    assert set(relations_of(compose_masks(m1, m2))) == expected
    assert compose_masks(ALL, ALL) == ALL
    assert compose_masks(0, ALL) == 0
    for i, j in itertools.product(range(13), repeat=2):
        assert compose_masks(1 << i, 1 << j) == COMPOSITION[i][j]


def test_compose_masks_rejects_masks_out_of_range() -> None:
    with pytest.raises(ValueError, match=r"relation masks must be in 0\.\.8191"):
        compose_masks(ALL + 1, 1)
    with pytest.raises(ValueError, match=r"relation masks must be in 0\.\.8191"):
        compose_masks(1, -1)


@given(st.integers(min_value=0, max_value=ALL))
def test_masks_round_trip(m: int) -> None:
    assert mask(relations_of(m)) == m
    assert converse_mask(converse_mask(m)) == m
    assert relations_of(converse_mask(m)) == tuple(
        r for r in RELATIONS if converse(r) in relations_of(m)
    )


def test_mask_bits_follow_the_relations_order() -> None:
    assert ALL == 0b1_1111_1111_1111
    for i, r in enumerate(RELATIONS):
        assert mask([r]) == 1 << i
        assert relations_of(1 << i) == (r,)
    assert relations_of(ALL) == RELATIONS
    assert mask(["before", "before"]) == 1


def test_unknown_names_and_masks_are_rejected() -> None:
    with pytest.raises(ValueError, match="unknown Allen relation 'inside'; expected one of"):
        mask(["inside"])  # type: ignore[list-item]
    with pytest.raises(ValueError, match="unknown Allen relation 'inside'"):
        converse("inside")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown Allen relation"):
        compose("before", "inside")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"relation mask must be in 0\.\.8191, got 8192"):
        relations_of(ALL + 1)
    with pytest.raises(ValueError, match=r"relation mask must be in 0\.\.8191, got -1"):
        relations_of(-1)


def test_composition_table_is_fast_to_build() -> None:
    start = time.perf_counter()
    allen._composition_table()  # noqa: SLF001 - timing the private builder on purpose
    assert time.perf_counter() - start < 0.05
