"""Fuzzy point and Allen relations against the normal CDF worked out independently."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import truncnorm

from pipeline.model.apkm import PairModel, fit_apkm
from pipeline.model.constraints.baseline import frequencies, relation_counts
from pipeline.model.mixture import Mixture
from pipeline.model.mixture.batched import MixtureTable
from pipeline.model.relations.allen import KEYPOINTS, RELATIONS, Keypoints, PointRelation, Relation
from pipeline.model.relations.fuzzy import (
    Components,
    allen_degrees,
    allen_degrees_of,
    allen_degrees_of_components,
    counted_margin,
    point_degrees,
)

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


Support = tuple[float, float]
WHOLE_LINE: Support = (-math.inf, math.inf)


def reference(
    components: list[tuple[float, float, float]], eps: float, support: Support = WHOLE_LINE
) -> dict[str, float]:
    """Each component's mass below -eps and above eps, cut to ``support`` and renormalised.

    Written from the definition of a truncated normal, term by term.
    """
    lo, hi = support
    before = after = 0.0
    for w, mu, sd in components:
        cdf = [phi((x - mu) / sd) for x in (lo, min(hi, -eps), max(lo, eps), hi)]
        inside = cdf[3] - cdf[0]
        if inside <= 1e-12:  # no mass in the support: a point mass at its nearest end
            point = min(max(mu, lo), hi)
            before += w * (point < -eps)
            after += w * (point > eps)
            continue
        before += w * max(0.0, cdf[1] - cdf[0]) / inside
        after += w * max(0.0, cdf[3] - cdf[2]) / inside
    return {"before": before, "equals": 1.0 - before - after, "after": after}


def test_point_degrees_of_one_gaussian_are_its_tail_masses() -> None:
    got = point_degrees(mixture((1.0, -1.0, 0.5)), 0.1)
    assert got["before"] == pytest.approx(phi(1.8), abs=1e-12)
    assert got["after"] == pytest.approx(1.0 - phi(2.2), abs=1e-12)
    assert got["equals"] == pytest.approx(phi(2.2) - phi(1.8), abs=1e-12)


def test_a_component_centred_in_the_margin_gives_its_tails_to_before_and_after() -> None:
    # The paper drops it and gives all its 0.4 to equals; its tails count here.
    components = [(0.3, -1.0, 0.2), (0.4, 0.05, 0.1), (0.3, 2.0, 0.5)]
    got = point_degrees(mixture(*components), 0.1)
    assert got == pytest.approx(reference(components, 0.1), abs=1e-12)
    middle = 0.4 * (phi(0.5) - phi(-1.5))  # the middle component's mass within +-0.1
    tails = 0.3 * (phi(5.5) - phi(4.5)) + 0.3 * (phi(-3.8) - phi(-4.2))  # the others'
    assert got["equals"] == pytest.approx(middle + tails, abs=1e-12)
    before = 0.3 * phi(4.5) + 0.4 * phi(-1.5) + 0.3 * phi(-4.2)
    assert got["before"] == pytest.approx(before, abs=1e-12)


def test_a_narrow_component_in_the_margin_is_all_equals() -> None:
    got = point_degrees(mixture((1.0, 0.02, 0.0136)), 0.1)
    assert got["equals"] == pytest.approx(1.0, abs=1e-8)


def test_a_component_on_the_margin_boundary_is_half_inside() -> None:
    got = point_degrees(mixture((0.5, -0.1, 0.01), (0.5, 0.1, 0.01)), 0.1)
    assert got == pytest.approx({"before": 0.25, "equals": 0.5, "after": 0.25}, abs=1e-12)


def test_without_a_margin_nothing_is_equal() -> None:
    components = [(0.5, 0.0, 1.0), (0.5, 0.05, 0.1)]
    got = point_degrees(mixture(*components), 0.0)
    assert got == pytest.approx(reference(components, 0.0), abs=1e-12)
    assert got["after"] == pytest.approx(0.25 + 0.5 * phi(0.5), abs=1e-12)
    assert got["equals"] == pytest.approx(0.0, abs=1e-12)


# --- the support: no mass beyond the observations -------------------------------------


def test_a_tail_beyond_every_observation_costs_no_relation() -> None:
    # The end-end difference of two actions of one hand that meet: minus a duration,
    # never above -0.2 s here; one normal fitted to it spills over the margin.
    wide = mixture((1.0, -0.51, 0.32))
    assert point_degrees(wide, 0.1)["before"] == pytest.approx(phi(0.41 / 0.32), abs=1e-12)
    assert point_degrees(wide, 0.1, (-1.4, -0.2))["before"] == 1.0


def test_the_support_cuts_and_renormalises_each_component() -> None:
    components = [(0.6, -0.3, 0.2), (0.4, 0.4, 0.3)]
    support = (-0.7, 0.9)
    got = point_degrees(mixture(*components), 0.1, support)
    assert got == pytest.approx(reference(components, 0.1, support), abs=1e-12)
    # scipy's truncated normal, as a second reference for one component's share.
    lo, hi = ((x + 0.3) / 0.2 for x in support)
    share = truncnorm.cdf(-0.1, lo, hi, loc=-0.3, scale=0.2)
    first_only = point_degrees(mixture((1.0, -0.3, 0.2)), 0.1, support)["before"]
    assert first_only == pytest.approx(share, abs=1e-12)


@pytest.mark.parametrize(
    ("value", "relation"), [(-0.5, "before"), (0.05, "equals"), (2.0, "after")]
)
def test_one_observed_value_is_a_point_mass_there(value: float, relation: PointRelation) -> None:
    got = point_degrees(mixture((1.0, value, 0.0136)), 0.1, (value, value))
    assert got[relation] == 1.0
    assert sum(got.values()) == 1.0


def test_a_support_wider_than_the_mixture_changes_nothing() -> None:
    components = [(0.5, -1.0, 0.3), (0.5, 0.5, 0.2)]
    whole = point_degrees(mixture(*components), 0.1)
    assert point_degrees(mixture(*components), 0.1, (-1e3, 1e3)) == pytest.approx(whole)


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
@given(
    components_strategy,
    st.sampled_from([0.0, 0.05, 0.1, 0.5]),
    st.one_of(st.none(), st.tuples(st.floats(-3.0, 3.0), st.floats(0.0, 3.0))),
)
def test_point_degrees_match_the_reference_and_negation_swaps_before_and_after(
    raw: list[tuple[float, float, float]], eps: float, cut: tuple[float, float] | None
) -> None:
    total = sum(w for w, _, _ in raw)
    components = [(w / total, mu, sd) for w, mu, sd in raw]
    # A support as EM leaves it: the component means lie within the observed range.
    means = [mu for _, mu, _ in components]
    support = None if cut is None else (min(*means, cut[0]), max(means) + cut[1])
    got = point_degrees(mixture(*components), eps, support)
    assert got == pytest.approx(reference(components, eps, support or WHOLE_LINE), abs=1e-9)
    assert all(0.0 <= d <= 1.0 for d in got.values())
    assert sum(got.values()) == pytest.approx(1.0)
    flipped = None if support is None else (-support[1], -support[0])
    negated = point_degrees(mixture(*[(w, -mu, sd) for w, mu, sd in components]), eps, flipped)
    assert negated["before"] == pytest.approx(got["after"], abs=1e-12)
    assert negated["after"] == pytest.approx(got["before"], abs=1e-12)


# Observations far beyond every component: the support cuts nothing off that counts.
FAR: Support = (-50.0, 50.0)


def pair_of(mixtures: dict[Keypoints, Mixture]) -> PairModel:
    samples = {k: np.array(FAR) for k in KEYPOINTS}
    return PairModel.of("a", "b", samples, mixtures)


def direct_min(pair: PairModel, r: Relation, eps: float) -> float:
    points = {k: reference(_triples(pair.mixtures[k]), eps, FAR) for k in KEYPOINTS}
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
    # The module takes the inverses through the mirrored APKM, as the paper defines
    # them; applying the inverse's own conditions to the unmirrored APKM agrees,
    # because mirroring negates each GMM (swapping before and after) and swaps se
    # and es, which is how the inverse conditions arise from the base ones.
    minima = {r: direct_min(pair, r, 0.1) for r in RELATIONS}
    # Mass on patterns no relation has is left out: degrees summing to 1/2 .. 1 are scaled.
    total = sum(minima.values())
    scale = total if 0.5 <= total < 1.0 else 1.0
    for r in RELATIONS:
        assert got[r] == pytest.approx(minima[r] / scale, abs=1e-9), r
        assert got[r] >= minima[r] - 1e-12
    mirrored = allen_degrees(pair.mirrored(), 0.1)
    inverses: list[tuple[Relation, Relation]] = [
        ("before", "after"),
        ("during", "contains"),
        ("meets", "met_by"),
    ]
    for r, r_inv in inverses:
        assert mirrored[r_inv] == pytest.approx(got[r], abs=1e-12)
        assert mirrored[r] == pytest.approx(got[r_inv], abs=1e-12)


def test_an_action_labelled_shorter_than_the_margin_is_left_out_as_the_baseline_does() -> None:
    # Six demonstrations of a meeting b; in one, a is labelled 2 frames long, so its
    # start and end both equal b's start under the margin: no relation has that pattern.
    durations = np.array([1.0, 0.9, 1.2, 0.8, 1.1, 1.0 / 15])
    demos = [f"d{i}" for i in range(6) for _ in range(2)]
    starts = np.ravel([(5.0 - d, 5.0) for d in durations])
    ends = np.ravel([(5.0, 7.0) for _ in durations])
    actions = ["a", "b"] * 6
    apkm = fit_apkm(demos, actions, starts, ends)
    counts = relation_counts(apkm.pairs["a", "b"].samples, 0.1)
    assert frequencies(counts)["meets"] == 1.0  # 5 of the 5 classified pairs
    assert counts.sum() == 5  # the sixth fits no relation
    ss = apkm.pairs["a", "b"].samples["ss"]
    unscaled = point_degrees(apkm.pairs["a", "b"].mixtures["ss"], 0.1, (ss.min(), ss.max()))
    assert unscaled["before"] == pytest.approx(5 / 6, abs=0.01)  # meets, were it not scaled
    got = allen_degrees(apkm.pairs["a", "b"], 0.1)
    assert got["meets"] == pytest.approx(1.0)
    assert sum(got.values()) == pytest.approx(1.0)


def test_allen_degrees_of_a_hand_made_overlap() -> None:
    one: dict[Keypoints, Mixture] = {
        "ss": mixture((1.0, -1.0, 0.5)),
        "se": mixture((1.0, -3.0, 0.5)),
        "es": mixture((0.8, 0.5, 0.5), (0.2, 0.0, 0.1)),
        "ee": mixture((1.0, -1.0, 0.5)),
    }
    got = allen_degrees(pair_of(one), 0.1)
    es_after = 0.8 * (1.0 - phi((0.1 - 0.5) / 0.5)) + 0.2 * (1.0 - phi(1.0))
    assert es_after < phi(1.8)  # es is the weakest condition of overlaps
    assert got["overlaps"] == pytest.approx(es_after, abs=1e-12)
    es_equals = 1.0 - es_after - 0.8 * phi((-0.1 - 0.5) / 0.5) - 0.2 * phi(-1.0)
    assert got["meets"] == pytest.approx(min(es_equals, phi(1.8)), abs=1e-12)
    assert got["after"] == pytest.approx(1.0 - phi((0.1 + 3.0) / 0.5), abs=1e-12)


def test_allen_degrees_of_a_fitted_meets_demonstration() -> None:
    apkm = fit_apkm(["d", "d"], ["a", "b"], np.array([0.0, 1.0]), np.array([1.0, 2.0]))
    got = allen_degrees(apkm.pairs["a", "b"])
    assert got["meets"] == pytest.approx(1.0, abs=1e-9)
    assert max(d for r, d in got.items() if r != "meets") < 1e-9


# --- labels on frames -------------------------------------------------------------------


def test_on_a_frame_grid_the_margin_reaches_half_a_frame_past_its_last_frame() -> None:
    # 0.1 s is 3 frames at 30 fps: a difference of 3 frames is equal, 4 frames is not.
    assert counted_margin(0.1, 1 / 30) == pytest.approx(3.5 / 30)
    assert counted_margin(0.1, 1 / 25) == pytest.approx(2.5 / 25)  # 0.1 s is 2.5 frames
    assert counted_margin(0.1, 0.0) == 0.1


def test_a_component_on_the_last_frame_inside_the_margin_counts_as_equal() -> None:
    # Differences at -3 frames, noise of a frame: the crisp classifier calls them equal.
    m = mixture((1.0, -0.1, 1 / 30))
    on_grid = point_degrees(m, 0.1, resolution=1 / 30)
    assert on_grid["before"] == pytest.approx(phi(-0.5), abs=1e-12)
    assert point_degrees(m, 0.1)["before"] == pytest.approx(0.5, abs=1e-12)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.lists(components_strategy, min_size=4, max_size=4), min_size=1, max_size=5))
def test_degrees_of_a_mixture_table_are_those_of_the_pair_models_to_the_last_bit(
    pairs: list[list[list[tuple[float, float, float]]]],
) -> None:
    # The learner's path (one (4P, K) table, no objects) against the pair models'.
    models: list[PairModel] = []
    mixtures: list[Mixture] = []
    for sets in pairs:
        four = {}
        for k, raw in zip(KEYPOINTS, sets, strict=True):
            total = sum(w for w, _, _ in raw)
            four[k] = mixture(*[(w / total, mu, sd) for w, mu, sd in raw])
        models.append(pair_of(four))
        mixtures.extend(four[k] for k in KEYPOINTS)
    table = MixtureTable.of(mixtures, max(m.components for m in mixtures) + 1)
    support = np.array([p.support[k] for p in models for k in KEYPOINTS])
    components = Components.of_table(table.weights, table.means, table.stds, table.k)
    for resolution in (0.0, 1 / 30):
        expected = allen_degrees_of(models, 0.1, resolution)
        got = allen_degrees_of_components(components, support, 0.1, resolution)
        assert got.tobytes() == expected.tobytes()
