"""Simple temporal networks against hand-computed chains and a plain Floyd-Warshall."""

from __future__ import annotations

import math
from itertools import product

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.errors import InfeasibleError
from pipeline.model.planning.stn import Bound, PointIndex, TemporalNetwork, point_bound

INF = math.inf


def floyd_warshall(n: int, bounds: list[Bound]) -> list[list[float]]:
    """All-pairs shortest paths of the distance graph, with plain loops.

    ``d[i][j]`` is the least upper bound on ``t[j] - t[i]``; a negative ``d[i][i]``
    means a negative cycle (an inconsistent network).
    """
    d = [[0.0 if i == j else INF for j in range(n)] for i in range(n)]
    for b in bounds:
        d[b.i][b.j] = min(d[b.i][b.j], b.hi)
        d[b.j][b.i] = min(d[b.j][b.i], -b.lo)
    for k, i, j in product(range(n), repeat=3):
        d[i][j] = min(d[i][j], d[i][k] + d[k][j])
    return d


def consistent(n: int, bounds: list[Bound]) -> bool:
    d = floyd_warshall(n, bounds)
    return all(d[i][i] >= 0 for i in range(n))


# --- tightening -----------------------------------------------------------------------


def chain() -> TemporalNetwork:
    """t1 - t0 in [1, 2], t2 - t1 in [0.5, 1], t3 - t2 in [0, 3]."""
    return TemporalNetwork(
        4,
        [
            Bound(0, 1, 1.0, 2.0, "a"),
            Bound(1, 2, 0.5, 1.0, "b"),
            Bound(2, 3, 0.0, 3.0, "c"),
        ],
    )


def test_a_fresh_network_bounds_nothing_but_each_point_to_itself() -> None:
    network = TemporalNetwork(3)
    assert network.bounds_of(0, 2) == (-INF, INF)
    assert network.bounds_of(1, 1) == (0.0, 0.0)


def test_bounds_add_up_along_a_chain() -> None:
    network = chain()
    assert network.bounds_of(0, 1) == (1.0, 2.0)
    assert network.bounds_of(0, 2) == (1.5, 3.0)
    assert network.bounds_of(0, 3) == (1.5, 6.0)
    assert network.bounds_of(1, 3) == (0.5, 4.0)
    # The converse difference: t0 - t3 in [-6, -1.5].
    assert network.bounds_of(3, 0) == (-6.0, -1.5)


def test_a_bound_across_the_chain_tightens_the_links_it_spans() -> None:
    network = chain()
    network.add(Bound(0, 3, 2.0, 2.5, "d"))
    # t3 - t2 = (t3 - t0) - (t2 - t0) in [2 - 3, 2.5 - 1.5], within [0, 3]: [0, 1].
    assert network.bounds_of(2, 3) == (0.0, 1.0)
    # t2 - t0 = (t3 - t0) - (t3 - t2) in [2 - 1, 2.5 - 0], within [1.5, 3]: [1.5, 2.5].
    assert network.bounds_of(0, 2) == (1.5, 2.5)
    # t2 - t1 and t1 - t0 keep their bounds: each still fits with the others.
    assert network.bounds_of(1, 2) == (0.5, 1.0)
    assert network.bounds_of(0, 1) == (1.0, 2.0)
    assert network.bounds_of(0, 3) == (2.0, 2.5)


def test_equality_bounds_make_points_coincide() -> None:
    network = TemporalNetwork(3, [Bound(0, 1, 0.0, 0.0, "same"), Bound(1, 2, 1.0, 1.0, "one")])
    assert network.bounds_of(0, 2) == (1.0, 1.0)
    assert network.bounds_of(2, 0) == (-1.0, -1.0)


def test_a_looser_bound_changes_nothing() -> None:
    network = chain()
    before = network.distance.copy()
    network.add(Bound(0, 2, 0.0, 10.0, "loose"))
    assert np.array_equal(network.distance, before)
    assert [b.label for b in network.bounds] == ["a", "b", "c", "loose"]


def test_a_copy_is_independent_of_its_original() -> None:
    network = chain()
    other = network.copy()
    other.add(Bound(0, 3, 2.0, 2.5, "d"))
    assert network.bounds_of(0, 3) == (1.5, 6.0)
    assert [b.label for b in network.bounds] == ["a", "b", "c"]
    assert other.bounds_of(0, 3) == (2.0, 2.5)


# --- conflicts ------------------------------------------------------------------------


def test_a_bound_whose_lower_end_exceeds_its_upper_one_is_infeasible_alone() -> None:
    network = TemporalNetwork(2)
    with pytest.raises(InfeasibleError, match=r"^backwards: lower bound 2\.0 exceeds") as err:
        network.add(Bound(0, 1, 2.0, 1.0, "backwards"))
    assert err.value.conflicts == ("backwards",)
    assert network.bounds == []


def test_a_conflicting_bound_names_exactly_the_negative_cycle_and_changes_nothing() -> None:
    # t2 - t0 >= 2 through a and b; "d" asks for at most 1.5. "c" and "e" are not on the
    # negative cycle 0 -> 2 -> 1 -> 0.
    network = TemporalNetwork(
        5,
        [
            Bound(0, 1, 1.0, 2.0, "a"),
            Bound(1, 2, 1.0, 2.0, "b"),
            Bound(2, 3, 0.0, 1.0, "c"),
            Bound(3, 4, 0.0, 0.0, "e"),
        ],
    )
    distance, bounds = network.distance.copy(), list(network.bounds)
    with pytest.raises(InfeasibleError, match=r"^constraints conflict: a; b; d$") as err:
        network.add(Bound(0, 2, 0.0, 1.5, "d"))
    assert err.value.conflicts == ("a", "b", "d")
    assert np.array_equal(network.distance, distance)
    assert network.bounds == bounds
    # The network still works: a bound that fits is added as usual.
    network.add(Bound(0, 2, 0.0, 2.5, "fits"))
    assert network.bounds_of(0, 2) == (2.0, 2.5)


def test_a_conflict_through_equalities_names_the_whole_cycle() -> None:
    # Equalities make zero-weight cycles (0 <-> 1 <-> 2); the only negative cycle is
    # 0 -> 3 -> 2 -> 1 -> 0.
    network = TemporalNetwork(
        4,
        [
            Bound(0, 1, 0.0, 0.0, "t0 = t1"),
            Bound(1, 2, 0.0, 0.0, "t1 = t2"),
            Bound(2, 3, 1.0, 2.0, "t3 after t2"),
        ],
    )
    distance = network.distance.copy()
    with pytest.raises(InfeasibleError) as err:
        network.add(Bound(3, 0, 0.0, INF, "t0 not before t3"))
    assert err.value.conflicts == ("t0 = t1", "t0 not before t3", "t1 = t2", "t3 after t2")
    assert np.array_equal(network.distance, distance)


def test_a_conflict_next_to_zero_weight_cycles_names_one_of_its_negative_cycles() -> None:
    # networkx's find_negative_cycle fails here ("Negative cycle is detected but not
    # found", networkx issue #5916): t3 = t4 and t0 = t1 make zero-weight cycles.
    network = TemporalNetwork(
        5,
        [
            Bound(3, 4, 0.0, 0.0, "b0"),
            Bound(0, 4, 2.0, 4.0, "b1"),
            Bound(3, 1, 1.0, 2.0, "b2"),
            Bound(4, 1, 2.0, 2.0, "b3"),
        ],
    )
    with pytest.raises(InfeasibleError) as err:
        network.add(Bound(1, 0, 0.0, 0.0, "b4"))
    # t4 >= t0 + 2 (b1), t0 = t1 (b4), and t4 = t1 - 2 (b3), or t4 = t3 <= t1 - 1 (b0, b2).
    assert set(err.value.conflicts) in ({"b1", "b3", "b4"}, {"b0", "b1", "b2", "b4"})


def test_a_lower_end_beyond_the_implied_upper_bound_names_the_bounds_implying_it() -> None:
    # t2 - t0 <= 4 through a and b; "c" asks for at least 5 (its upper end, 6, is looser
    # than the implied 4 and changes nothing).
    network = TemporalNetwork(3, [Bound(0, 1, 1.0, 2.0, "a"), Bound(1, 2, 1.0, 2.0, "b")])
    distance = network.distance.copy()
    with pytest.raises(InfeasibleError, match=r"^constraints conflict: a; b; c$") as err:
        network.add(Bound(0, 2, 5.0, 6.0, "c"))
    assert err.value.conflicts == ("a", "b", "c")
    assert np.array_equal(network.distance, distance)


# --- against Floyd-Warshall on random consistent networks ------------------------------

# Quarter seconds are exact in binary: sums of bounds compare exactly.
QUARTERS = st.integers(-12, 12).map(lambda k: k / 4)
SLACK = st.one_of(st.just(0.0), st.integers(0, 8).map(lambda k: k / 4), st.just(INF))


@st.composite
def consistent_networks(draw: st.DrawFn) -> tuple[int, list[float], list[Bound]]:
    """A network with a known solution ``times``: every bound holds for it."""
    n = draw(st.integers(2, 7))
    times = draw(st.lists(QUARTERS, min_size=n, max_size=n))
    bounds = []
    for k in range(draw(st.integers(0, 14))):
        i, j = draw(st.lists(st.integers(0, n - 1), min_size=2, max_size=2, unique=True))
        gap = times[j] - times[i]
        bounds.append(Bound(i, j, gap - draw(SLACK), gap + draw(SLACK), f"b{k}"))
    return n, times, bounds


@settings(max_examples=150, deadline=None)
@given(consistent_networks())
def test_bounds_of_equal_floyd_warshall_on_consistent_networks(
    case: tuple[int, list[float], list[Bound]],
) -> None:
    n, times, bounds = case
    network = TemporalNetwork(n, bounds)
    reference = floyd_warshall(n, bounds)
    for i, j in product(range(n), repeat=2):
        lo, hi = network.bounds_of(i, j)
        assert (lo, hi) == (-reference[j][i], reference[i][j])
        # Tightest bounds still admit the known solution.
        assert lo <= times[j] - times[i] <= hi


@settings(max_examples=150, deadline=None)
@given(consistent_networks(), st.data())
def test_a_bound_beyond_the_tightest_ones_is_rejected_with_an_inconsistent_set(
    case: tuple[int, list[float], list[Bound]], data: st.DataObject
) -> None:
    n, _, bounds = case
    network = TemporalNetwork(n, bounds)
    finite = [
        (i, j)
        for i, j in product(range(n), repeat=2)
        if i != j and network.bounds_of(i, j)[1] < INF
    ]
    if not finite:
        return
    i, j = data.draw(st.sampled_from(finite))
    hi = network.bounds_of(i, j)[1]
    late = Bound(i, j, hi + data.draw(st.sampled_from([0.25, 1.0])), INF, "late")
    distance = network.distance.copy()
    with pytest.raises(InfeasibleError) as err:
        network.add(late)
    # The named bounds alone already contradict each other, and the new one is among them.
    assert "late" in err.value.conflicts
    named = [b for b in [*bounds, late] if b.label in err.value.conflicts]
    assert not consistent(n, named)
    assert np.array_equal(network.distance, distance)
    assert network.bounds == bounds


def test_the_point_index_numbers_origin_actions_then_spans() -> None:
    index = PointIndex(["a", "b"], ["s"])
    assert (index.origin, index.start("a"), index.end("a"), index.start("b")) == (0, 1, 2, 3)
    assert index.span("s") == (5, 6)
    assert index.size == 7
    assert index.keypoints("a", "b", "es") == (2, 3)
    assert index.keypoints("b", "a", "se") == (3, 2)


def test_a_point_bound_keeps_the_difference_in_its_relations_region() -> None:
    # Bound(i, j, lo, hi) is lo <= t_j - t_i <= hi; the condition is on t_x - t_y.
    assert point_bound(1, 2, "before", (0.1, INF), (-0.1, 0.1), "c") == Bound(1, 2, 0.1, INF, "c")
    assert point_bound(1, 2, "after", (0.1, INF), (-0.1, 0.1), "c") == Bound(2, 1, 0.1, INF, "c")
    assert point_bound(1, 2, "equals", (0.1, INF), (-0.1, 0.1), "c") == Bound(2, 1, -0.1, 0.1, "c")
    network = TemporalNetwork(3, [point_bound(1, 2, "before", (0.5, 1.0), (0.0, 0.0), "c")])
    assert network.bounds_of(1, 2) == (0.5, 1.0)
