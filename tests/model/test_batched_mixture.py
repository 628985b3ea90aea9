"""The batched GMM fitter against scikit-learn (fit_mixture) and closed forms."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from pipeline.io.keypoints import read_keypoints
from pipeline.model.differences import keypoint_differences
from pipeline.model.mixture import Mixture, MixtureConfig, bic, fit_mixture
from pipeline.model.mixture import kernel as em_kernel
from pipeline.model.mixture.batched import (
    MixtureTable,
    SweepFits,
    _contending,
    fit_mixture_batched,
    fit_mixtures,
    fit_sweep_table,
    fit_sweeps,
)
from pipeline.model.mixture.em import _Sweep
from pipeline.model.mixture.groups import _Reduced
from pipeline.model.mixture.sweeps import _REFIT_WITHIN, _fit_group
from pipeline.model.relations.allen import KEYPOINTS
from pipeline.model.relations.fuzzy import point_degrees
from pipeline.model.timebase import NS_PER_S
from pipeline.stages.extract import extract
from pipeline.stages.fit import DEFAULT_IGNORE

SAMPLE_LOGS = Path(__file__).parents[2] / "sample_logs"
BENCHMARKS = ("pouring", "muesli", "motor_disassembly")
DEMO_COUNTS = (1, 2, 5, 20, 60)
SETS_PER_DRAW = 20  # of each benchmark at each demonstration count
FRAME = 1 / 30

Samples = NDArray[np.float64]


@dataclass(frozen=True)
class Compared:
    """Each corpus set fitted by both fitters."""

    sets: list[Samples]
    reference: list[Mixture]
    batched: list[Mixture]


def benchmark_sets(keypoints: Path, rng: np.random.Generator) -> list[Samples]:
    """Keypoint differences of random draws of 1, 2, 5, 20, 60 demonstrations."""
    table = read_keypoints(keypoints)
    table = table[~(table["verb"].isin(DEFAULT_IGNORE) | table["action"].isin(DEFAULT_IGNORE))]
    origin = table.groupby("demo_id")["start_ns"].transform("min")
    start = (table["start_ns"] - origin).to_numpy(np.int64) / NS_PER_S
    end = (table["end_ns"] - origin).to_numpy(np.int64) / NS_PER_S
    demo = table["demo_id"].astype(str).to_numpy()
    action = table["action"].astype(str).to_numpy()
    demos = sorted(set(demo))
    sets: list[Samples] = []
    for count in DEMO_COUNTS:
        drawn = rng.choice(demos, min(count, len(demos)), replace=False)
        keep = np.isin(demo, drawn)
        differences = keypoint_differences(
            list(demo[keep]), list(action[keep]), start[keep], end[keep]
        )
        every = [s[k] for s in differences.values() for k in KEYPOINTS]
        sets.extend(every[i] for i in rng.choice(len(every), SETS_PER_DRAW, replace=False))
    return sets


def random_sets(rng: np.random.Generator, count: int) -> list[Samples]:
    """Seeded multimodal sets: 1..5 components of mixed widths, half on a frame grid."""
    sets = []
    for i in range(count):
        k = int(rng.integers(1, 6))
        n = int(rng.choice([3, 8, 20, 60, 150]))
        means = rng.uniform(-15.0, 15.0, k)
        stds = rng.choice([0.01, 0.05, 0.3, 1.5], k)
        which = rng.choice(k, n, p=rng.dirichlet(np.ones(k)))
        x = rng.normal(means[which], stds[which])
        sets.append(np.round(x / FRAME) * FRAME if i % 2 else x)
    return sets


EDGE_CASES: list[Samples] = [
    np.array([1.5]),
    np.array([-0.4, -0.4]),
    np.full(12, 2.0),
    np.array([0.0, 1.0]),
    np.repeat(np.array([-1, 0, 1, 30, 31]) * FRAME, [20, 30, 15, 5, 10]),
    np.round(np.random.default_rng(3).normal(0.0, 0.02, 80) / FRAME) * FRAME,
]


# Fits a corpus with both fitters (most of a minute on 2 cores): its users are marked slow.
@pytest.fixture(scope="module")
def compared(tmp_path_factory: pytest.TempPathFactory) -> Compared:
    root = tmp_path_factory.mktemp("benchmarks")
    rng = np.random.default_rng(20240517)
    sets: list[Samples] = []
    for name in BENCHMARKS:
        keypoints = root / f"{name}.parquet"
        # The draws need at most max(DEMO_COUNTS) demonstrations (one recording each).
        recordings = sorted((SAMPLE_LOGS / name / "mcap").glob("*.mcap"))[: max(DEMO_COUNTS)]
        extract(recordings, keypoints, show_progress=False)
        sets.extend(benchmark_sets(keypoints, rng))
    sets.extend(random_sets(rng, 60))
    sets.extend(EDGE_CASES)
    config = MixtureConfig()
    return Compared(sets, [fit_mixture(x, config) for x in sets], fit_mixtures(sets, config))


@pytest.mark.slow
def test_corpus_spans_small_large_tied_and_single_valued_sets(compared: Compared) -> None:
    sizes = np.array([len(x) for x in compared.sets])
    distinct = np.array([len(np.unique(x)) for x in compared.sets])
    assert len(compared.sets) >= 300
    assert sizes.min() == 1
    assert sizes.max() >= 100
    assert np.sum(distinct == 1) >= 3
    assert np.sum(distinct < sizes / 2) >= 10  # heavily tied


@pytest.mark.slow
def test_batched_bic_is_no_worse_than_sklearn_on_95_percent_and_on_average(
    compared: Compared,
) -> None:
    ours = np.array([bic(x, m) for x, m in zip(compared.sets, compared.batched, strict=True)])
    theirs = np.array([bic(x, m) for x, m in zip(compared.sets, compared.reference, strict=True)])
    no_worse = ours <= theirs + 1e-6 * np.abs(theirs)
    assert no_worse.mean() >= 0.95
    assert np.mean(ours - theirs) <= 0.0


@pytest.mark.slow
def test_point_degrees_of_both_fitters_differ_by_under_002_on_99_percent(
    compared: Compared,
) -> None:
    def gap(a: Mixture, b: Mixture) -> float:
        da, db = point_degrees(a, 0.1), point_degrees(b, 0.1)
        return max(abs(da[r] - db[r]) for r in da)

    gaps = np.array([gap(a, b) for a, b in zip(compared.batched, compared.reference, strict=True)])
    assert np.mean(gaps < 0.02) >= 0.99


@pytest.mark.slow
def test_every_fit_is_a_valid_sorted_mixture_with_its_bic_sweep(compared: Compared) -> None:
    config = MixtureConfig()
    for x, m in zip(compared.sets, compared.batched, strict=True):
        tried = min(config.max_components, len(np.unique(x)))
        assert m.n == len(x)
        assert len(m.bic) == tried
        assert 1 <= m.components <= tried
        assert m.weights.shape == m.means.shape == m.stds.shape == (m.components,)
        assert math.isclose(float(m.weights.sum()), 1.0, rel_tol=1e-12)
        assert np.all(m.weights > 0)
        assert np.all(m.stds >= config.min_std * (1 - 1e-12))
        assert np.all(np.diff(m.means) >= 0)
        # The chosen model's BIC is mixture.bic's (up to rounding: the batch sums over
        # centred distinct values), and the least of the sweep.
        assert m.bic[m.components - 1] == pytest.approx(bic(x, m), rel=1e-9, abs=1e-9)
        assert min(m.bic) == m.bic[m.components - 1]


def test_one_distinct_value_gives_one_floor_wide_component_there() -> None:
    config = MixtureConfig(min_std=0.02)
    for x in (np.array([3.25]), np.array([-0.4, -0.4]), np.full(7, 1.0)):
        m = fit_mixture_batched(x, config)
        reference = fit_mixture(x, config)
        assert m.weights.tolist() == [1.0]
        assert m.means.tolist() == [x[0]]
        assert m.stds.tolist() == [0.02]
        assert m.n == len(x)
        assert m.bic == reference.bic == (bic(x, m),)


def test_two_well_separated_clusters_give_two_components_at_their_means() -> None:
    rng = np.random.default_rng(11)
    x = np.concatenate([rng.normal(-4.0, 0.1, 60), rng.normal(2.5, 0.2, 40)])
    m = fit_mixture_batched(x)
    assert m.components == 2
    assert m.means == pytest.approx([x[:60].mean(), x[60:].mean()], abs=1e-6)
    assert m.weights == pytest.approx([0.6, 0.4], abs=1e-6)
    assert m.converged


def test_one_component_bic_is_the_closed_form_gaussian_with_the_floor() -> None:
    x = np.array([0.1, 0.3, 0.35, 0.8, 1.4])
    config = MixtureConfig(min_std=0.05)
    variance = float(np.var(x)) + 0.05**2
    log_l = float(
        np.sum(-0.5 * (x - x.mean()) ** 2 / variance - 0.5 * np.log(2 * np.pi * variance))
    )
    m = fit_mixture_batched(x, config)
    assert m.bic[0] == pytest.approx(-2 * log_l + 2 * math.log(5), rel=1e-12)


def test_separated_tie_groups_give_floor_wide_components_at_the_tied_values() -> None:
    x = np.repeat(np.array([0.0, 5.0, 10.0]), [4, 2, 6])
    m = fit_mixture_batched(x, MixtureConfig(min_std=0.02))
    assert m.components == 3
    assert m.means == pytest.approx([0.0, 5.0, 10.0], abs=1e-12)
    assert m.stds == pytest.approx([0.02] * 3, rel=1e-9)
    assert m.weights == pytest.approx([4 / 12, 2 / 12, 6 / 12], rel=1e-9)


@pytest.mark.slow
def test_fits_are_deterministic(compared: Compared) -> None:
    again = fit_mixtures(compared.sets)
    for a, b in zip(again, compared.batched, strict=True):
        assert a.weights.tolist() == b.weights.tolist()
        assert a.means.tolist() == b.means.tolist()
        assert a.stds.tolist() == b.stds.tolist()
        assert a.bic == b.bic
        assert a.converged == b.converged


def test_sets_with_many_distinct_values_fit_beside_small_ones() -> None:
    """Past 64 distinct values the starts are searched over runs of equal count."""
    rng = np.random.default_rng(2)
    sets = [
        np.concatenate([rng.normal(-3.0, 0.5, n // 2), rng.normal(3.0, 0.3, n - n // 2)])
        for n in (40, 300, 900)
    ]
    for x, m in zip(sets, fit_mixtures(sets), strict=True):
        assert m.components == 2
        assert m.means == pytest.approx([-3.0, 3.0], abs=0.1)
        assert bic(x, m) <= bic(x, fit_mixture(x)) + 1e-6 * abs(bic(x, m))


def test_the_sweep_stops_at_max_components() -> None:
    x = np.arange(30, dtype=np.float64)
    assert len(fit_mixture_batched(x, MixtureConfig(max_components=3)).bic) == 3
    assert len(fit_mixture_batched(x[:4]).bic) == 4


def test_em_stopped_by_max_iter_is_reported_unconverged() -> None:
    rng = np.random.default_rng(5)
    x = np.concatenate([rng.normal(0.0, 1.0, 50), rng.normal(3.0, 1.0, 50)])
    assert not fit_mixture_batched(x, MixtureConfig(max_iter=1)).converged
    assert fit_mixture_batched(x, MixtureConfig(max_iter=200)).converged


def test_empty_sets_are_rejected() -> None:
    with pytest.raises(ValueError, match="at least one sample"):
        fit_mixtures([np.array([1.0]), np.array([])])


def test_non_finite_samples_are_rejected() -> None:
    with pytest.raises(ValueError, match="all finite"):
        fit_mixture_batched(np.array([0.0, np.nan]))


def test_a_config_without_a_floor_is_rejected() -> None:
    with pytest.raises(ValueError, match="min_std > 0"):
        fit_mixture_batched(np.array([0.0, 1.0]), MixtureConfig(min_std=0.0))


def test_no_sets_give_no_mixtures() -> None:
    assert fit_mixtures([]) == []


def test_a_mixture_table_holds_each_set_s_mixture_as_fit_sweeps_gives_it() -> None:
    rng = np.random.default_rng(3)
    sets = [np.round(rng.normal(0, 1, n) * 30) / 30 for n in (1, 5, 40, 200)] + [np.ones(4)]
    mixtures, _ = fit_sweeps(sets)
    table, _ = fit_sweep_table(sets)
    assert table.k.tolist() == [m.components for m in mixtures]
    for row, m in enumerate(mixtures):
        # From the fitter's table and from the mixtures alike (the reference fitter's path).
        for again in (table.mixture(row), MixtureTable.of(mixtures, 10).mixture(row)):
            assert again.weights.tobytes() == m.weights.tobytes()
            assert again.means.tobytes() == m.means.tobytes()
            assert again.stds.tobytes() == m.stds.tobytes()
            assert (again.n, again.bic, again.converged) == (m.n, m.bic, m.converged)


@pytest.mark.parametrize(
    "frames",
    [
        [-62, -79, -57, -48, -101, -48, -69, -53, -65, -69, -65, -49, -70],
        [-99, -125, -98, -124, -96, -95, -122, -114, -133, -96, -144, -109, -134],
    ],
)
def test_small_frame_rounded_sets_in_sklearns_optimum_are_no_worse_than_sklearn(
    frames: list[int],
) -> None:
    # A noisy benchmark's sets of 13 samples, where both fitters end in the same optimum:
    # stopped where EM gains less than tol, ours was 1e-4 short of sklearn, 5 times the
    # bar's tolerance (the best N's fit now goes on, out of that slack).
    x = np.array(frames) / 30
    ours, theirs = bic(x, fit_mixture_batched(x)), bic(x, fit_mixture(x))
    assert ours <= theirs + 1e-6 * abs(theirs)


needs_numba = pytest.mark.skipif(not em_kernel.available(), reason="numba is not installed")


@pytest.mark.slow
@needs_numba
def test_the_compiled_kernels_give_the_numpy_fits(compared: Compared) -> None:
    config = MixtureConfig()
    numpy_fits, _ = fit_sweeps(compared.sets, config)
    compiled, _ = fit_sweeps(compared.sets, config, compiled=True)
    for a, b in zip(numpy_fits, compiled, strict=True):
        assert a.components == b.components
        assert b.bic == pytest.approx(a.bic, rel=1e-9, abs=1e-9)
        assert b.means == pytest.approx(a.means, abs=1e-6)
        assert b.stds == pytest.approx(a.stds, rel=1e-6)
        assert b.weights == pytest.approx(a.weights, abs=1e-6)


@needs_numba
def test_the_compiled_warm_sweep_gives_the_numpy_warm_fits() -> None:
    # Every N of every set of a group in one compiled call, against numpy's call per N.
    rng = np.random.default_rng(11)
    sets = random_sets(rng, 60)
    half = [x[: len(x) // 2 + 1] for x in sets]

    def warm(*, compiled: bool) -> tuple[list[Mixture], list[SweepFits | None]]:
        return fit_sweeps(sets, previous=fit_sweeps(half, compiled=compiled)[1], compiled=compiled)

    for a, fa, b, fb in zip(*warm(compiled=False), *warm(compiled=True), strict=True):
        assert a.components == b.components
        assert b.bic == pytest.approx(a.bic, rel=1e-9, abs=1e-9)
        assert b.means == pytest.approx(a.means, abs=1e-6)
        if fa is not None:
            assert fb is not None
            assert fb.bic == pytest.approx(fa.bic, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("compiled", [False, pytest.param(True, marks=needs_numba)])
def test_warm_bics_are_each_ns_bic_on_the_grown_set(compiled: bool) -> None:
    # Warm fits score an N they do not refit from its earlier log-likelihood plus the
    # added samples' own: every N's BIC must still be that of its parameters on the
    # whole grown set, as computed from scratch.
    rng = np.random.default_rng(7)
    sets = random_sets(rng, 40)
    fits = fit_sweeps([x[: len(x) // 2 + 1] for x in sets], compiled=compiled)[1]
    for grow in (len(x) // 2 + 2 for x in sets), (len(x) for x in sets):
        grown = [x[:n] for x, n in zip(sets, grow, strict=True)]
        fits = fit_sweeps(grown, previous=fits, compiled=compiled)[1]
        for x, f in zip(grown, fits, strict=True):
            if f is None:
                continue
            for k in range(1, f.tried + 1):
                mixture = Mixture(
                    f.weights[k - 1, :k],
                    f.means[k - 1, :k],
                    np.sqrt(f.variances[k - 1, :k]),
                    len(x),
                )
                assert f.bic[k - 1] == pytest.approx(bic(x, mixture), rel=1e-8, abs=1e-7)


def _dispatcher_interrupted(*_: object) -> None:
    """What numba's dispatcher does when Ctrl-C lands in compiled code: CPython finds the
    KeyboardInterrupt pending as the call returns and raises a SystemError from it."""
    error = SystemError("CPUDispatcher(<function lloyd>) returned a result with an exception set")
    raise error from KeyboardInterrupt()


def _interrupted_in_a_callback(*_: object) -> None:
    """Ctrl-C in a helper compiled code calls back into: one SystemError per frame out."""
    inner = SystemError("<function _numba_unpickle> returned a result with an exception set")
    inner.__cause__ = KeyboardInterrupt()
    middle = SystemError("<function _numba_unpickle> returned a result with an exception set")
    middle.__cause__ = inner
    error = SystemError("CPUDispatcher(<function lloyd>) returned a result with an exception set")
    raise error from middle


def _lloyd_with(monkeypatch: pytest.MonkeyPatch, kernel: object) -> None:
    monkeypatch.setattr(em_kernel, "_compiled", lambda: {"lloyd": kernel})
    zeros = np.zeros((1, 2))
    em_kernel.lloyd(zeros, np.array([2]), (zeros, zeros), np.array([[0, 2]]), 5)


def test_a_ctrl_c_inside_a_compiled_kernel_stays_an_interrupt(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # The command then stops with status 130 and its hint, not an internal error.
    with pytest.raises(KeyboardInterrupt):
        _lloyd_with(monkeypatch, _dispatcher_interrupted)
    # Seen in 4 of 25 interrupted evaluations: the interrupt under three SystemErrors.
    with pytest.raises(KeyboardInterrupt):
        _lloyd_with(monkeypatch, _interrupted_in_a_callback)


def test_another_system_error_of_a_kernel_is_not_taken_for_an_interrupt(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def broken(*_: object) -> None:
        msg = "a bug in a kernel"
        raise SystemError(msg)

    with pytest.raises(SystemError, match="a bug in a kernel"):
        _lloyd_with(monkeypatch, broken)


def test_a_cold_sweep_up_to_n_fits_those_ns_as_the_whole_sweep_and_leaves_out_the_rest() -> None:
    # The refits of warm starts fit each set cold only up to its N of `upto`: those
    # fits must be the ones the unrestricted sweep makes (the same starts, the same EM),
    # and every larger N must be left out (BIC +inf), never a fit from another set.
    rng = np.random.default_rng(5)
    sets = [x for x in random_sets(rng, 40) if len(np.unique(x)) > 1]
    reduced = _Reduced.of(sets)
    config = MixtureConfig()
    for group in reduced.groups(np.arange(len(sets))):
        whole = _fit_group(group, config)
        upto = rng.integers(1, config.max_components + 1, len(group.index)).astype(np.intp)
        part = _fit_group(group, config, upto=upto)
        assert len(part) == len(whole)
        for k, (a, b) in enumerate(zip(whole, part, strict=True), start=1):
            assert b.first == a.first
            kept = upto[a.first :] >= k
            np.testing.assert_array_equal(b.bic[kept], a.bic[kept])
            for pa, pb in zip(a.params, b.params, strict=True):
                np.testing.assert_array_equal(pb[kept], pa[kept])
            assert np.all(np.isposinf(b.bic[~kept]))


def test_a_refit_goes_cold_up_to_the_largest_n_within_refit_within_of_the_best() -> None:
    # Hand-computed: set 0 cannot take N = 3 (its sweep starts at set 1); set 1's best
    # is 50 at N = 1, and N = 3 is in (within 20 of it) or out by a hair.
    assert _REFIT_WITHIN == 20.0
    params = (np.ones((2, 1)), np.zeros((2, 1)), np.ones((2, 1)))

    def sweeps(third: float) -> list[_Sweep]:
        return [
            _Sweep(0, params, np.ones(2, dtype=bool), np.array([100.0, 50.0])),
            _Sweep(0, params, np.ones(2, dtype=bool), np.array([85.0, 60.0])),
            _Sweep(1, params, np.ones(1, dtype=bool), np.array([third])),
        ]

    assert _contending(sweeps(70.0), 2).tolist() == [2, 3]
    assert _contending(sweeps(70.5), 2).tolist() == [2, 2]
