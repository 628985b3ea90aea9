"""Fuzzy point and Allen relations against the normal CDF worked out independently."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.model.allen import KEYPOINTS, RELATIONS, Keypoints, PointRelation, Relation
from pipeline.model.apkm import PairModel, fit_apkm
from pipeline.model.fuzzy import allen_degrees, point_degrees
from pipeline.model.mixture import Mixture

B: PointRelation = "before"
E: PointRelation = "equals"
A: PointRelation = "after"

# The paper's equations ("Estimating Degrees of Memberships"), (ss, se, es, ee), with the
# inverses worked out by hand on the swapped intervals (as in test_allen.py).
CONDITIONS: dict[Relation, tuple[PointRelation, ...]] = {
    "before": (B, B, B, B),
    "meets": (B, B, E, B),
    "overlaps": (B, B, A, B),
    "starts": (E, B, A, B),
    "during": (A, B, A, B),
    "finishes": (A, B, A, E),
    "equals": (E, B, A, E),
    "after": (A, A, A, A),
    "met_by": (A, E, A, A),
    "overlapped_by": (A, B, A, A),
    "started_by": (E, B, A, A),
    "contains": (B, B, A, A),
    "finished_by": (B, B, A, E),
}


def phi(x: float) -> float:
    """Standard normal CDF from the error function, independent of scipy."""
    return 0.5 * (1.0 + math.erf(x / math.sqrt(2.0)))


def mixture(*components: tuple[float, float, float]) -> Mixture:
    """A mixture from (weight, mean, std) triples, sorted by mean as fit_mixture does."""
    w, mu, sd = (np.array(sorted(components, key=lambda c: c[1])).T[i] for i in range(3))
    return Mixture(w, mu, sd, 10)


def reference(components: list[tuple[float, float, float]], eps: float) -> dict[str, float]:
    before = after = 0.0
    for w, mu, sd in components:
        if abs(mu) <= eps:
            continue
        before += w * phi((-eps - mu) / sd)
        after += w * (1.0 - phi((eps - mu) / sd))
    return {"before": before, "equals": 1.0 - before - after, "after": after}


def test_point_degrees_of_one_gaussian_are_its_tail_masses() -> None:
    got = point_degrees(mixture((1.0, -1.0, 0.5)), 0.1)
    assert got["before"] == pytest.approx(phi(1.8), abs=1e-12)
    assert got["after"] == pytest.approx(1.0 - phi(2.2), abs=1e-12)
    assert got["equals"] == pytest.approx(phi(2.2) - phi(1.8), abs=1e-12)


def test_point_degrees_drop_components_in_the_margin_without_renormalising() -> None:
    components = [(0.3, -1.0, 0.2), (0.4, 0.05, 0.1), (0.3, 2.0, 0.5)]
    got = point_degrees(mixture(*components), 0.1)
    expected = reference(components, 0.1)
    assert got == pytest.approx(expected, abs=1e-12)
    # The dropped component's 0.4 stays in equals: before + after is at most 0.6.
    assert got["before"] + got["after"] < 0.6
    assert got["equals"] > 0.4
    assert got["before"] == pytest.approx(0.3 * phi(4.5) + 0.3 * phi(-4.2), abs=1e-12)


def test_a_component_on_the_margin_boundary_counts_as_equal() -> None:
    got = point_degrees(mixture((0.5, -0.1, 0.01), (0.5, 0.1, 0.01)), 0.1)
    assert got == {"before": 0.0, "equals": 1.0, "after": 0.0}


def test_without_a_margin_only_a_zero_mean_is_dropped() -> None:
    components = [(0.5, 0.0, 1.0), (0.5, 0.05, 0.1)]
    got = point_degrees(mixture(*components), 0.0)
    assert got == pytest.approx(reference(components, 0.0), abs=1e-12)
    assert got["after"] == pytest.approx(0.5 * phi(0.5), abs=1e-12)


@pytest.mark.parametrize("eps", [-0.1, math.nan])
def test_point_degrees_reject_a_bad_margin(eps: float) -> None:
    with pytest.raises(ValueError, match="equality margin eps must be >= 0"):
        point_degrees(mixture((1.0, 0.0, 1.0)), eps)


components_strategy = st.lists(
    st.tuples(
        st.floats(0.01, 1.0),
        st.floats(-3.0, 3.0),
        st.floats(0.01, 2.0),
    ),
    min_size=1,
    max_size=5,
)


@settings(max_examples=50, deadline=None)
@given(components_strategy, st.sampled_from([0.0, 0.05, 0.1, 0.5]))
def test_point_degrees_match_the_reference_and_negation_swaps_before_and_after(
    raw: list[tuple[float, float, float]], eps: float
) -> None:
    total = sum(w for w, _, _ in raw)
    components = [(w / total, mu, sd) for w, mu, sd in raw]
    got = point_degrees(mixture(*components), eps)
    assert got == pytest.approx(reference(components, eps), abs=1e-9)
    assert all(0.0 <= d <= 1.0 for d in got.values())
    assert sum(got.values()) == pytest.approx(1.0)
    negated = point_degrees(mixture(*[(w, -mu, sd) for w, mu, sd in components]), eps)
    assert negated["before"] == pytest.approx(got["after"], abs=1e-12)
    assert negated["after"] == pytest.approx(got["before"], abs=1e-12)


def pair_of(mixtures: dict[Keypoints, Mixture]) -> PairModel:
    samples = {k: np.zeros(3) for k in KEYPOINTS}
    return PairModel("a", "b", samples, mixtures)


def direct_min(pair: PairModel, r: Relation, eps: float) -> float:
    points = {k: reference(_triples(pair.mixtures[k]), eps) for k in KEYPOINTS}
    return min(points[k][c] for k, c in zip(KEYPOINTS, CONDITIONS[r], strict=True))


def _triples(m: Mixture) -> list[tuple[float, float, float]]:
    return list(zip(m.weights.tolist(), m.means.tolist(), m.stds.tolist(), strict=True))


@settings(max_examples=40, deadline=None)
@given(st.lists(components_strategy, min_size=4, max_size=4))
def test_allen_degrees_are_the_min_of_the_paper_conditions_for_all_13(
    sets: list[list[tuple[float, float, float]]],
) -> None:
    mixtures = {}
    for k, raw in zip(KEYPOINTS, sets, strict=True):
        total = sum(w for w, _, _ in raw)
        mixtures[k] = mixture(*[(w / total, mu, sd) for w, mu, sd in raw])
    pair = pair_of(mixtures)
    got = allen_degrees(pair, 0.1)
    assert tuple(got) == RELATIONS
    for r in RELATIONS:
        # The module takes the inverses through the mirrored APKM, as the paper defines
        # them; applying the inverse's own conditions to the unmirrored APKM agrees,
        # because mirroring negates each GMM (swapping before and after) and swaps se
        # and es, which is how the inverse conditions arise from the base ones.
        assert got[r] == pytest.approx(direct_min(pair, r, 0.1), abs=1e-9), r
    mirrored = allen_degrees(pair.mirrored(), 0.1)
    inverses: list[tuple[Relation, Relation]] = [
        ("before", "after"),
        ("during", "contains"),
        ("meets", "met_by"),
    ]
    for r, r_inv in inverses:
        assert mirrored[r_inv] == pytest.approx(got[r], abs=1e-12)
        assert mirrored[r] == pytest.approx(got[r_inv], abs=1e-12)


def test_allen_degrees_of_a_hand_made_overlap() -> None:
    one: dict[Keypoints, Mixture] = {
        "ss": mixture((1.0, -1.0, 0.5)),
        "se": mixture((1.0, -3.0, 0.5)),
        "es": mixture((0.8, 0.5, 0.5), (0.2, 0.0, 0.1)),
        "ee": mixture((1.0, -1.0, 0.5)),
    }
    got = allen_degrees(pair_of(one), 0.1)
    es_after = 0.8 * (1.0 - phi((0.1 - 0.5) / 0.5))
    assert es_after < phi(1.8)  # es is the weakest condition of overlaps
    assert got["overlaps"] == pytest.approx(es_after, abs=1e-12)
    es_equals = 1.0 - es_after - 0.8 * phi((-0.1 - 0.5) / 0.5)
    assert got["meets"] == pytest.approx(min(es_equals, phi(1.8)), abs=1e-12)
    assert got["after"] == pytest.approx(1.0 - phi((0.1 + 3.0) / 0.5), abs=1e-12)


def test_allen_degrees_of_a_fitted_meets_demonstration() -> None:
    apkm = fit_apkm(["d", "d"], ["a", "b"], np.array([0.0, 1.0]), np.array([1.0, 2.0]))
    got = allen_degrees(apkm.pairs["a", "b"])
    assert got["meets"] == pytest.approx(1.0, abs=1e-9)
    assert max(d for r, d in got.items() if r != "meets") < 1e-9
