"""Held-out checks of learned constraints (pipeline.model.evaluation.validation), by hand.

The blocks of keypoint differences are made by the pipeline's own
:func:`~pipeline.model.evaluation.learning.prepare` from intervals written out here, so each
expected figure can be read off the intervals.
"""

from __future__ import annotations

import itertools
from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.model.apkm import APKM, PairModel
from pipeline.model.constraints.inference import find_ssttcs
from pipeline.model.constraints.task import SSTTC, STTC
from pipeline.model.evaluation.learning import prepare
from pipeline.model.evaluation.validation import (
    ONE_STD,
    TWO_STD,
    Calibration,
    FoldResult,
    RelationCheck,
    Violations,
    assign_folds,
    check_gaussians,
    check_relations,
    groups_of,
    summarise,
    training_subset,
)
from pipeline.model.mixture import Mixture
from pipeline.model.relations.allen import KEYPOINTS, Relation

Interval = tuple[str, str, float, float]  # demo, action, start, end


def blocks(intervals: list[Interval]) -> dict[str, dict[tuple[str, str], np.ndarray]]:
    """demo -> its keypoint differences, as the stage computes them."""
    p = prepare(
        [i[0] for i in intervals],
        [i[1] for i in intervals],
        np.array([i[2] for i in intervals]),
        np.array([i[3] for i in intervals]),
    )
    return dict(zip(p.demos, p.blocks, strict=True))


# --- STTCs ---------------------------------------------------------------------------


THREE_DEMOS = [
    # d1, d2: a ends 1 s before b starts (before); d3: b starts while a runs (overlaps)
    ("d1", "a", 0.0, 1.0),
    ("d1", "b", 2.0, 3.0),
    ("d2", "a", 0.0, 1.0),
    ("d2", "b", 2.0, 3.5),
    ("d3", "a", 0.0, 1.0),
    ("d3", "b", 0.5, 3.0),
]


Key = tuple[str, Relation, str]
BEFORE: Key = ("a", "before", "b")


def fold_of(checks: list[RelationCheck], sttcs: tuple[Key, ...]) -> FoldResult:
    return FoldResult(0, ("d1", "d2", "d3"), 3, sttcs, (), tuple(checks), ())


def test_one_demonstration_of_three_breaking_a_before_gives_a_rate_of_one_third() -> None:
    demos = blocks(THREE_DEMOS)
    checks = [c for d, b in demos.items() for c in check_relations([BEFORE], b, 0.1, d)]
    assert [(c.demo, c.violations) for c in checks] == [
        ("d1", Violations(1, 0, 0)),
        ("d2", Violations(1, 0, 0)),
        ("d3", Violations(1, 1, 0)),
    ]
    summary = summarise([fold_of(checks, (BEFORE,))])
    assert summary.violations.rate == pytest.approx(1 / 3)
    [sttc] = summary.sttcs
    assert (sttc.a1, sttc.relation, sttc.a2, sttc.demos, sttc.violating) == (
        "a",
        "before",
        "b",
        3,
        ("d3",),
    )


def test_a_relation_read_the_other_way_round_is_the_same_check() -> None:
    demos = blocks(THREE_DEMOS)
    forward = [check_relations([BEFORE], b, 0.1, d) for d, b in demos.items()]
    backward = [check_relations([("b", "after", "a")], b, 0.1, d) for d, b in demos.items()]
    assert forward == backward  # reported as a before b, with the same counts


def test_the_equality_margin_decides_what_keeps_a_meets() -> None:
    # b starts 0.08 s after a ends: meets within a margin of 0.1 s, before within 0.05 s
    block = blocks([("d", "a", 0.0, 1.0), ("d", "b", 1.08, 2.0)])["d"]
    assert check_relations([("a", "meets", "b")], block, 0.1)[0].violations == Violations(1, 0)
    assert check_relations([("a", "meets", "b")], block, 0.05)[0].violations == Violations(1, 1)


def test_every_observation_pair_of_a_demonstration_is_checked() -> None:
    # a twice, b once: two observation pairs, the second a comes after b
    block = blocks([("d", "a", 0.0, 1.0), ("d", "b", 2.0, 3.0), ("d", "a", 4.0, 5.0)])["d"]
    [check] = check_relations([("a", "before", "b")], block, 0.1, "d")
    assert check.violations == Violations(checked=2, violated=1, unclassified=0)


def test_observation_pairs_that_fit_no_relation_under_the_margin_are_left_out() -> None:
    # a lasts 0.15 s, less than twice the margin: its start and end both "equal" b's start
    block = blocks([("d", "a", 0.0, 0.15), ("d", "b", 0.1, 1.0)])["d"]
    [check] = check_relations([("a", "overlaps", "b")], block, 0.1, "d")
    assert check.violations == Violations(checked=0, violated=0, unclassified=1)
    assert check.violations.rate is None


def test_an_sttc_whose_actions_a_held_out_demonstration_lacks_does_not_count() -> None:
    demos = blocks([*THREE_DEMOS, ("d4", "a", 0.0, 1.0), ("d4", "c", 0.0, 1.0)])
    checks = [c for d, b in demos.items() for c in check_relations([BEFORE], b, 0.1, d)]
    assert [c.demo for c in checks] == ["d1", "d2", "d3"]
    summary = summarise([fold_of(checks, (BEFORE, ("a", "equals", "c")))])
    assert summary.violations == Violations(3, 1, 0)
    never = [s for s in summary.sttcs if s.a2 == "c"]
    assert [(s.demos, s.violations.rate) for s in never] == [(0, None)]  # learned, not checked


def test_per_fold_and_overall_figures_add_the_checks_up_before_dividing() -> None:
    demos = blocks(THREE_DEMOS)
    sttc = (BEFORE,)
    first = FoldResult(
        0, ("d1",), 2, sttc, (), tuple(check_relations(sttc, demos["d1"], 0.1, "d1")), ()
    )
    second = FoldResult(
        1,
        ("d2", "d3"),
        1,
        sttc,
        (),
        tuple(c for d in ("d2", "d3") for c in check_relations(sttc, demos[d], 0.1, d)),
        (),
    )
    summary = summarise([first, second])
    assert [f.violations.rate for f in summary.folds] == [0.0, 0.5]
    assert summary.violations.rate == pytest.approx(1 / 3)  # not the mean of 0 and 0.5
    assert summary.sttcs[0].folds == 2
    assert summary.mean_training == 1.5


# --- SSTTCs --------------------------------------------------------------------------


def one_pair_apkm(es: Mixture) -> APKM:
    """An APKM of (a, b) whose end-start GMM is ``es`` (the others: one wide component)."""
    wide = Mixture(np.array([1.0]), np.array([-5.0]), np.array([1.0]), 10)
    mixtures = {k: es if k == "es" else wide for k in KEYPOINTS}
    samples = {k: np.array([-5.0]) for k in KEYPOINTS}
    return APKM(("a", "b"), {("a", "b"): PairModel.of("a", "b", samples, mixtures)}, {})


def held_out(es: list[float]) -> dict[tuple[str, str], np.ndarray]:
    """One demonstration's block with the end-start differences ``es`` of (a, b)."""
    rows = np.array([[-9.0] * len(es), [-9.0] * len(es), es, [-9.0] * len(es)])
    return {("a", "b"): rows}


def test_a_gaussian_against_known_samples_gives_their_shares_within_one_and_two_stds() -> None:
    # N(-5, 1): offsets -2.5 .. 3 from the mean, 5 within 1 std, 8 within 2
    offsets = [-2.5, -1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0, 3.0]
    ssttc = SSTTC("a", "b", "before", "end-start", -5.0, 1.0, 1.0, 10)
    [check] = check_gaussians([ssttc], None, held_out([-5.0 + o for o in offsets]), 0.1, "d")
    assert check.calibration == Calibration(10, 5, 8)
    assert (check.calibration.share_1, check.calibration.share_2) == (0.5, 0.8)
    assert check.component == Calibration()  # no GMM given: no component figures


def test_samples_of_the_gaussian_itself_come_out_calibrated() -> None:
    d = np.random.default_rng(0).normal(-5.0, 1.0, 20_000)
    ssttc = SSTTC("a", "b", "before", "end-start", -5.0, 1.0, 1.0, 10)
    [check] = check_gaussians([ssttc], None, held_out(d.tolist()), 0.1)
    assert check.calibration.share_1 == pytest.approx(ONE_STD, abs=0.01)
    assert check.calibration.share_2 == pytest.approx(TWO_STD, abs=0.01)


def test_the_own_component_counts_the_differences_the_gmm_gives_the_ssttc_component() -> None:
    # Two ways of doing it: b starts 5 s after a ends, or a ends 5 s after b starts. The
    # SSTTC of "a before b" is the component at -5 (the one of the right sign).
    two_ways = Mixture(np.array([0.5, 0.5]), np.array([-5.0, 5.0]), np.array([1.0, 1.0]), 10)
    apkm = one_pair_apkm(two_ways)
    [ssttc] = find_ssttcs(apkm, [STTC("a", "before", "b", 1.0)], 0.1)
    assert (ssttc.keypoints, ssttc.mean) == ("end-start", -5.0)
    block = held_out([-5.5, -4.0, -7.5, 5.0, 5.2])
    [check] = check_gaussians([ssttc], apkm, block, 0.1, "d")
    assert check.calibration == Calibration(5, 2, 2)  # the other way's two are far off
    assert check.component == Calibration(3, 2, 2)  # -7.5 is still nearer -5 than +5


def test_an_ssttc_read_from_the_greater_action_takes_the_mirrored_differences() -> None:
    # (b, a) start-end is -(a, b) end-start
    ssttc = SSTTC("b", "a", "after", "start-end", 5.0, 1.0, 1.0, 10)
    [check] = check_gaussians([ssttc], None, held_out([-5.5, -4.0, -7.5, 5.0]), 0.1)
    assert check.calibration == Calibration(4, 2, 2)


def test_calibration_adds_up_over_folds_before_dividing() -> None:
    ssttc = SSTTC("a", "b", "before", "end-start", -5.0, 1.0, 1.0, 10)
    key: tuple[tuple[str, str, Relation, str], ...] = (("a", "b", "before", "end-start"),)
    results = [
        FoldResult(
            f,
            (f"d{f}",),
            1,
            (),
            key,
            (),
            tuple(check_gaussians([ssttc], None, held_out(es), 0.1, f"d{f}")),
        )
        for f, es in enumerate([[-5.0], [-5.0, -3.5, -9.0]])
    ]
    summary = summarise(results)
    assert summary.calibration == Calibration(4, 2, 3)
    assert [f.calibration.share_1 for f in summary.folds] == [1.0, pytest.approx(1 / 3)]
    assert summary.ssttcs[0].folds == 2


# --- folds and groups ----------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(
    st.dictionaries(
        st.text("abcdefgh", min_size=1, max_size=4), st.sampled_from("PQRSTUV"), min_size=2
    ),
    st.integers(2, 7),
)
def test_every_demonstration_is_held_out_once_and_no_group_is_split(
    groups: dict[str, str], folds: int
) -> None:
    if folds > len(set(groups.values())):
        with pytest.raises(ValueError, match="folds need 2 to"):
            assign_folds(groups, folds)
        return
    split = assign_folds(groups, folds)
    assert len(split) == folds
    assert all(split)  # no empty fold
    assert Counter(d for fold in split for d in fold) == Counter(groups.keys())
    fold_of_group = {groups[d]: i for i, fold in enumerate(split) for d in fold}
    assert all(fold_of_group[groups[d]] == i for i, fold in enumerate(split) for d in fold)
    assert split == assign_folds(dict(reversed(groups.items())), folds)  # input order


@settings(max_examples=100, deadline=None)
@given(st.lists(st.text("abcdef", min_size=1, max_size=5), min_size=2, unique=True), st.data())
def test_demonstrations_without_groups_are_dealt_out_evenly(
    demos: list[str], data: st.DataObject
) -> None:
    folds = data.draw(st.integers(2, len(demos)))
    sizes = [len(f) for f in assign_folds({d: d for d in demos}, folds)]
    assert max(sizes) - min(sizes) <= 1


def test_groups_come_from_the_named_group_else_the_first_else_the_match() -> None:
    demos = ["2024_s01_take3", "2024_s02_take1"]
    assert groups_of(demos, r"(\d{4})_(?P<group>s\d+)") == {
        "2024_s01_take3": "s01",
        "2024_s02_take1": "s02",
    }
    assert groups_of(demos, r"(\d+)_(s\d+)") == dict.fromkeys(demos, "2024")
    assert groups_of(demos, r"s\d+") == {"2024_s01_take3": "s01", "2024_s02_take1": "s02"}


def test_a_demonstration_the_pattern_misses_is_named() -> None:
    with pytest.raises(ValueError, match="demonstration 'b_2' does not match"):
        groups_of(["c_9", "a_1", "b_2", "subject_1"], r"^(?:a|c|subject)_")
    with pytest.raises(ValueError, match="demonstration 'x' does not match"):
        groups_of(["xs", "x"], r"x(?P<group>s)?")  # matches, but the group took no part


def test_training_subsets_are_nested_deterministic_and_of_the_share_asked() -> None:
    training = [f"d{i:02d}" for i in range(10)]
    subsets = [training_subset(training, f, fold=2) for f in (0.25, 0.5, 0.75, 1.0)]
    assert [len(s) for s in subsets] == [3, 5, 8, 10]
    assert all(set(a) < set(b) for a, b in itertools.pairwise(subsets))
    assert subsets[0] == training_subset(list(reversed(training)), 0.25, fold=2)
    assert len(training_subset(training, 0.01, fold=0)) == 1  # never none
    with pytest.raises(ValueError, match=r"in \(0, 1\]"):
        training_subset(training, 0.0, 0)


def test_a_calibrated_gaussian_holds_the_normal_shares() -> None:
    assert pytest.approx(0.682689, abs=1e-6) == ONE_STD
    assert pytest.approx(0.954500, abs=1e-6) == TWO_STD
