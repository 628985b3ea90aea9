"""Annotation noise: one hand's labels against hand-built segments, then in the planner.

Structure (shared cuts, order, what a merge covers) is checked as properties on random
segmentations; the random parts (how far a cut moves, how many segments are split,
merged or missed) as statistics of many seeded draws, each with a tolerance of at least
four standard errors of its sample size.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from itertools import pairwise
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_planner import action, constraint, make_spec

from pipeline.model.planning.stn import best_timing
from pipeline.model.synthesis import executions
from pipeline.model.synthesis.annotation import Segment, annotate
from pipeline.model.synthesis.executions import Demonstration, sample_demonstrations
from pipeline.model.synthesis.taskspec import AnnotationNoise, TaskSpec

TRUNCATED_STD = 0.9866  # std of a standard normal truncated at +-3, in units of sigma
# The module clips at 3 std rather than truncating (see the test of it below): the std
# is then 0.9975 sigma, 1.1 % more. The tolerances on stds admit both but that test.

# --- building segmentations -----------------------------------------------------------


def segmentation(parts: Sequence[tuple[float, float]]) -> list[Segment]:
    """Segments a0, a1, ... from (gap before, length) pairs; a zero gap shares the cut."""
    segments: list[Segment] = []
    t = 0.0
    for k, (gap, length) in enumerate(parts):
        start = t + gap  # gap 0: the very float that ended the previous segment
        t = start + length
        segments.append((f"a{k}", start, t))
    return segments


GRID = st.integers(0, 40).map(lambda i: i * 0.05)
parts_strategy = st.lists(
    st.tuples(st.one_of(st.just(0.0), GRID), GRID.map(lambda x: x + 0.05)),
    min_size=1,
    max_size=8,
)
seeds = st.integers(0, 2**32 - 1)


def assert_in_order(segments: Sequence[Segment]) -> None:
    for _, start, end in segments:
        assert start <= end
    for (_, _, end), (_, start, _) in pairwise(segments):
        assert end <= start


def covered(segments: Sequence[Segment]) -> float:
    """Total time (s) that the union of the segments covers."""
    total, reach = 0.0, -math.inf
    for _, start, end in sorted(segments, key=lambda s: s[1]):
        if end > reach:
            total += end - max(start, reach)
            reach = end
    return total


# --- no noise ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "noise", [AnnotationNoise(), AnnotationNoise(merge_below=5.0)], ids=["default", "threshold"]
)
def test_without_noise_the_labels_are_the_true_segments(noise: AnnotationNoise) -> None:
    assert not noise.active
    segments = segmentation([(0.0, 1.0), (0.0, 0.2), (0.5, 2.0), (0.0, 0.1)])
    rng = np.random.default_rng(0)
    for _ in range(20):
        assert annotate(segments, noise, rng) == segments
    assert annotate([], noise, rng) == []


# --- boundary and offset: structure ----------------------------------------------------


@settings(max_examples=150, deadline=None)
@given(
    parts_strategy,
    st.sampled_from([0.02, 0.1, 0.5, 2.0]),
    st.sampled_from([0.0, 0.1, 1.0]),
    seeds,
)
def test_moved_cuts_stay_shared_in_order_and_within_three_stds(
    parts: list[tuple[float, float]], boundary: float, offset: float, seed: int
) -> None:
    segments = segmentation(parts)
    noise = AnnotationNoise(boundary=boundary, offset=offset)
    labels = annotate(segments, noise, np.random.default_rng(seed))
    assert [a for a, _, _ in labels] == [a for a, _, _ in segments]
    assert_in_order(labels)
    for (_, _, true_end), (_, true_start, _), (_, _, end), (_, start, _) in zip(
        segments, segments[1:], labels, labels[1:], strict=False
    ):
        if true_end == true_start:
            assert end == start  # one cut, moved once for both segments
    # Putting the moved cuts back in order moves none of them further than its draw.
    most = 3 * boundary + 3 * offset + 1e-9
    for (_, s0, e0), (_, s1, e1) in zip(segments, labels, strict=True):
        assert abs(s1 - s0) <= most
        assert abs(e1 - e0) <= most


def test_a_shared_cut_moves_once_for_both_segments_and_apart_ones_move_apart() -> None:
    segments = segmentation([(0.0, 1.0), (0.0, 1.0), (1.0, 1.0)])  # a0|a1 share 1.0
    rng = np.random.default_rng(5)
    apart = 0
    for _ in range(200):
        (_, _, e0), (_, s1, e1), (_, s2, _) = annotate(
            segments, AnnotationNoise(boundary=0.1), rng
        )
        assert e0 == s1
        apart += e1 != s2 - 1.0  # a1 ends at 2.0, a2 starts at 3.0: two cuts
    assert apart == 200


# --- boundary and offset: distributions ------------------------------------------------


def moves(noise: AnnotationNoise, calls: int, seed: int) -> np.ndarray:
    """(calls, 4) moves of the cuts of two segments far apart (nothing to reorder)."""
    segments = segmentation([(0.0, 10.0), (10.0, 10.0)])
    truth = np.array([t for _, s, e in segments for t in (s, e)])
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(calls):
        labels = annotate(segments, noise, rng)
        out.append(np.array([t for _, s, e in labels for t in (s, e)]) - truth)
    return np.array(out)


def test_an_isolated_cut_moves_by_a_normal_truncated_at_three_stds() -> None:
    sigma = 0.1
    found = moves(AnnotationNoise(boundary=sigma), 1500, seed=11).ravel()  # 6000 moves
    n = found.size
    assert abs(found.mean()) < 4 * sigma / math.sqrt(n)
    # The std of a sample std is about std / sqrt(2 n) (0.9 % here); 5 % is ~5 of them.
    assert found.std() == pytest.approx(TRUNCATED_STD * sigma, rel=0.05)
    assert np.abs(found).max() <= 3 * sigma + 1e-12
    beyond_two = float(np.mean(np.abs(found) > 2 * sigma))
    assert beyond_two == pytest.approx(0.044, abs=0.012)  # P(|Z| > 2) ~ 0.043-0.046
    # Independent cuts: the moves of different cuts do not correlate.
    grid = found.reshape(-1, 4)
    assert abs(np.corrcoef(grid[:, 0], grid[:, 3])[0, 1]) < 4 / math.sqrt(grid.shape[0])


def clipped_std(a: float) -> float:
    """Std of a standard normal clipped to [-a, a] (draws beyond put on the bound)."""
    inside = math.erf(a / math.sqrt(2))  # P(|Z| < a)
    density = math.exp(-a * a / 2) / math.sqrt(2 * math.pi)
    return math.sqrt(inside - 2 * a * density + a * a * (1 - inside))


def test_the_truncation_clips_draws_beyond_three_stds_onto_the_bound() -> None:
    # As for every distribution of a task spec, "truncated at 3 std" is np.clip: the
    # 0.27 % of draws beyond sit on +-3 std (std 0.9975 sigma) instead of being drawn
    # again (a truncated normal proper has std 0.9866 sigma and no mass on the bound).
    sigma = 0.1
    segments = segmentation([(10.0, 10.0)] * 500)  # 1000 cuts far apart per call
    truth = np.array([t for _, s, e in segments for t in (s, e)])
    rng = np.random.default_rng(14)
    noise = AnnotationNoise(boundary=sigma)
    found = np.concatenate(
        [
            np.array([t for _, s, e in annotate(segments, noise, rng) for t in (s, e)]) - truth
            for _ in range(150)
        ]
    )  # 150 000 moves
    assert clipped_std(3.0) == pytest.approx(0.9975, abs=1e-4)
    # SE of the std: 1 / sqrt(2 n) = 0.18 %; SE of the share on the bound: 0.013 %.
    assert found.std() / sigma == pytest.approx(clipped_std(3.0), abs=0.0075)
    on_bound = float(np.mean(np.isclose(np.abs(found), 3 * sigma, rtol=0.0, atol=1e-9)))
    assert on_bound == pytest.approx(1 - math.erf(3 / math.sqrt(2)), abs=0.0006)  # 0.27 %


def test_the_offset_moves_every_cut_of_a_call_by_one_amount() -> None:
    sigma = 0.2
    found = moves(AnnotationNoise(offset=sigma), 2000, seed=12)
    lag = found[:, 0]
    assert np.allclose(found, lag[:, None], rtol=0.0, atol=1e-12)
    assert len(np.unique(np.round(lag, 12))) > 1900  # a new lag in every call
    assert abs(lag.mean()) < 4 * sigma / math.sqrt(lag.size)
    assert lag.std() == pytest.approx(TRUNCATED_STD * sigma, rel=0.07)  # SE 1.6 %
    assert np.abs(lag).max() <= 3 * sigma + 1e-12


def test_offset_and_boundary_add_up() -> None:
    found = moves(AnnotationNoise(boundary=0.1, offset=0.2), 2000, seed=13)
    # The lag is common to the four cuts: the cuts of one call correlate by
    # var(lag) / (var(lag) + var(cut)) = 0.04 / 0.05.
    correlation = np.corrcoef(found[:, 0], found[:, 3])[0, 1]
    assert correlation == pytest.approx(0.8, abs=0.04)
    # The four cuts of a call are not independent: SE of the std about 1.4 %.
    expected = TRUNCATED_STD * math.hypot(0.1, 0.2)
    assert found.ravel().std() == pytest.approx(expected, rel=0.06)


# --- split ---------------------------------------------------------------------------


def test_a_split_gives_two_meeting_halves_of_the_action_cut_in_its_middle_half() -> None:
    p = 0.3
    segments = segmentation([(0.5, 1.0 + 0.3 * k) for k in range(10)])
    rng = np.random.default_rng(21)
    split, total, positions = 0, 0, []
    for _ in range(500):
        labels = annotate(segments, AnnotationNoise(split=p), rng)
        assert_in_order(labels)
        by_action: dict[str, list[Segment]] = {}
        for label in labels:
            by_action.setdefault(label[0], []).append(label)
        assert list(by_action) == [a for a, _, _ in segments]  # in order, none lost
        for name, start, end in segments:
            found = by_action[name]
            total += 1
            if len(found) == 1:
                assert found == [(name, start, end)]
                continue
            split += 1
            (_, s0, cut), (_, cut_again, e1) = found
            assert (s0, e1) == (start, end)
            assert cut == cut_again  # the halves meet
            position = (cut - start) / (end - start)
            assert 0.25 <= position <= 0.75
            positions.append(position)
    # 5000 segments: the share split has SE sqrt(0.21 / 5000) = 0.65 %.
    assert split / total == pytest.approx(p, abs=0.03)
    # Uniform on [0.25, 0.75]: mean 0.5, std 0.5 / sqrt(12) = 0.144.
    assert np.mean(positions) == pytest.approx(0.5, abs=4 * 0.144 / math.sqrt(len(positions)))
    assert np.std(positions) == pytest.approx(0.5 / math.sqrt(12), rel=0.06)
    assert min(positions) < 0.27
    assert max(positions) > 0.73


def test_split_halves_share_their_cut_when_boundary_noise_moves_it() -> None:
    segments = [("a", 0.0, 4.0)]
    rng = np.random.default_rng(22)
    for _ in range(50):
        labels = annotate(segments, AnnotationNoise(split=0.99, boundary=0.1), rng)
        if len(labels) == 2:
            assert labels[0][0] == labels[1][0] == "a"
            assert labels[0][2] == labels[1][1]


# --- merge ---------------------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(parts_strategy, st.sampled_from([0.3, 0.9]), st.sampled_from([0.2, 0.5, 1.0]), seeds)
def test_only_short_segments_are_merged_and_what_absorbs_one_covers_it(
    parts: list[tuple[float, float]], p: float, below: float, seed: int
) -> None:
    segments = segmentation(parts)
    labels = annotate(
        segments, AnnotationNoise(merge=p, merge_below=below), np.random.default_rng(seed)
    )
    assert_in_order(labels)
    true = {a: (s, e) for a, s, e in segments}
    kept = [a for a, _, _ in labels]
    assert kept == [a for a, _, _ in segments if a in kept]  # survivors keep their order
    for name, start, end in segments:
        if name not in kept:
            assert end - start < below  # only a short segment disappears
        # ... and it lies inside a label that absorbed it (perhaps through a chain).
        assert any(s <= start and end <= e for _, s, e in labels), name
    for name, start, end in labels:
        s0, e0 = true[name]
        assert start <= s0
        assert e0 <= end  # a label only grows
    assert covered(labels) >= covered(segments) - 1e-9
    if len(segments) == 1:
        assert labels == segments  # a hand's only segment has no neighbour to join


def test_a_short_segment_between_long_ones_is_merged_with_its_probability() -> None:
    p, below = 0.4, 0.5
    # long, short, long, short, ... with gaps: only the short ones (0.3 s) can go.
    parts = [(0.2, 2.0 if k % 2 == 0 else 0.3) for k in range(11)]
    segments = segmentation(parts)
    rng = np.random.default_rng(31)
    merged = shorts = 0
    for _ in range(600):
        labels = annotate(segments, AnnotationNoise(merge=p, merge_below=below), rng)
        kept = {a for a, _, _ in labels}
        assert all(f"a{k}" in kept for k in range(0, 11, 2))  # long ones stay
        shorts += 5
        merged += 5 - len(kept & {f"a{k}" for k in range(1, 11, 2)})
        assert_in_order(labels)
    # 3000 short segments: SE sqrt(0.24 / 3000) = 0.9 %.
    assert merged / shorts == pytest.approx(p, abs=0.04)


def test_a_merged_segment_is_covered_by_the_neighbour_that_took_it() -> None:
    segments = [("a", 0.0, 2.0), ("b", 2.2, 2.4), ("c", 2.6, 5.0)]
    rng = np.random.default_rng(32)
    seen = Counter[str]()
    for _ in range(200):
        labels = annotate(segments, AnnotationNoise(merge=0.99, merge_below=0.5), rng)
        if len(labels) == 3:
            continue
        assert len(labels) == 2
        assert [a for a, _, _ in labels] == ["a", "c"]
        if labels[0] == ("a", 0.0, 2.4):
            assert labels[1] == ("c", 2.6, 5.0)
            seen["left"] += 1
        else:
            assert labels == [("a", 0.0, 2.0), ("c", 2.2, 5.0)]
            seen["right"] += 1
    # Either neighbour, evenly: about 100 each of ~198.
    assert 70 < seen["left"] < 130
    assert 70 < seen["right"] < 130


# --- missed --------------------------------------------------------------------------


def test_a_missed_segment_is_dropped_with_its_probability_and_the_rest_kept() -> None:
    p = 0.2
    segments = segmentation([(0.0 if k % 2 else 0.4, 1.0) for k in range(10)])
    rng = np.random.default_rng(41)
    dropped = 0
    for _ in range(500):
        labels = annotate(segments, AnnotationNoise(missed=p), rng)
        assert labels == [s for s in segments if s in labels]  # unchanged, in order
        dropped += len(segments) - len(labels)
    # 5000 segments: SE sqrt(0.16 / 5000) = 0.57 %.
    assert dropped / 5000 == pytest.approx(p, abs=0.025)


noises = st.builds(
    AnnotationNoise,
    boundary=st.sampled_from([0.0, 0.05, 0.3]),
    offset=st.sampled_from([0.0, 0.2]),
    split=st.sampled_from([0.0, 0.3]),
    merge=st.sampled_from([0.0, 0.5]),
    missed=st.sampled_from([0.0, 0.2]),
)


@settings(max_examples=150, deadline=None)
@given(parts_strategy, noises, seeds)
def test_all_noise_together_keeps_labels_in_order_and_of_known_actions(
    parts: list[tuple[float, float]], noise: AnnotationNoise, seed: int
) -> None:
    segments = segmentation(parts)
    labels = annotate(segments, noise, np.random.default_rng(seed))
    assert_in_order(labels)
    names = [a for a, _, _ in segments]
    order = [names.index(a) for a, _, _ in labels]
    assert order == sorted(order)
    assert all(order.count(k) <= 2 for k in order)  # split into two at most


# --- in the planner ------------------------------------------------------------------


def spec_with(**noise: float) -> TaskSpec:
    extra: dict[str, Any] = {"noise": noise} if noise else {}
    return make_spec(
        [
            action("a", "left"),
            action("b", "left", mean=0.8),
            action("c", "right", mean=2.0),
            action("d", "right", mean=0.6),
        ],
        [constraint("a", "meets", "b"), constraint("c", "contains", "a")],
        **extra,
    )


def test_explicit_zeros_in_the_noise_table_change_no_demonstration() -> None:
    plain = sample_demonstrations(spec_with(), 15, seed=4)
    zeros = sample_demonstrations(spec_with(boundary=0.0), 15, seed=4)
    all_zeros = sample_demonstrations(
        spec_with(boundary=0.0, offset=0.0, split=0.0, merge=0.0, missed=0.0), 15, seed=4
    )
    assert zeros == plain
    assert all_zeros == plain


def true_times(
    spec: TaskSpec, monkeypatch: pytest.MonkeyPatch, n: int, seed: int
) -> tuple[tuple[Demonstration, ...], list[np.ndarray]]:
    """The demonstrations, and the true timing the planner chose for each (a spy)."""
    times: list[np.ndarray] = []

    def spy(*args: Any, **kwargs: Any) -> Any:
        result = best_timing(*args, **kwargs)
        times.append(np.array(result[0]))
        return result

    with monkeypatch.context() as patch:
        patch.setattr(executions, "best_timing", spy)
        demos = sample_demonstrations(spec, n, seed)
    return demos, times


def test_boundary_noise_moves_the_labels_but_not_the_true_timing(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    sigma = 0.1
    clean, clean_times = true_times(spec_with(), monkeypatch, 12, seed=7)
    noisy_spec = spec_with(boundary=sigma)
    noisy, noisy_times = true_times(noisy_spec, monkeypatch, 12, seed=7)
    assert len(clean_times) == len(noisy_times) == 12
    for before, after in zip(clean_times, noisy_times, strict=True):
        np.testing.assert_array_equal(before, after)
    assert [(d.mode, d.execution) for d in noisy] == [(d.mode, d.execution) for d in clean]
    assert noisy != clean
    moved = 0
    # Same jitter draws in both (same cuts, same stream); the cut moves by at most
    # 3 sigma, and rounding to frames or keeping a hand's labels apart adds a frame or two.
    most = 3 * sigma + 2 / noisy_spec.fps + 1e-9
    for d0, d1 in zip(clean, noisy, strict=True):
        assert len(d0.observations) == len(d1.observations)
        for o0, o1 in zip(d0.observations, d1.observations, strict=True):
            assert (o0.hand, o0.action) == (o1.hand, o1.action)
            for t0, t1 in ((o0.start_ns, o1.start_ns), (o0.end_ns, o1.end_ns)):
                assert abs(t1 - t0) / 1e9 <= most
                moved += t1 != t0
    assert moved > 0.5 * sum(2 * len(d.observations) for d in clean)


def test_split_noise_labels_some_action_twice_on_one_hand() -> None:
    def repeated(demos: Sequence[Demonstration]) -> int:
        return sum(
            count > 1
            for demo in demos
            for count in Counter((o.hand, o.action) for o in demo.observations).values()
        )

    assert repeated(sample_demonstrations(spec_with(), 20, seed=9)) == 0
    demos = sample_demonstrations(spec_with(split=0.3), 20, seed=9)
    assert repeated(demos) > 0
    for demo in demos:
        for hand in ("left", "right"):
            mine = [o for o in demo.observations if o.hand == hand]
            for first, second in pairwise(mine):
                assert first.end_ns <= second.start_ns
