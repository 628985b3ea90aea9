"""Learning scenarios: incremental learning gives what learning from scratch gives."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.io.taskspec import read_task_spec
from pipeline.io.truth import read_truth
from pipeline.model.apkm import fit_apkm
from pipeline.model.constraints.inference import infer_constraints
from pipeline.model.evaluation.learning import (
    Learner,
    LearningConfig,
    Prepared,
    prepare,
    run_scenario,
    scenario_order,
)
from pipeline.model.mixture import MixtureConfig, bic, fit_each
from pipeline.model.mixture.batched import fit_mixtures, fit_sweeps
from pipeline.model.relations.allen import KEYPOINTS
from pipeline.model.synthesis.executions import sample_demonstrations
from pipeline.model.timebase import NS_PER_S

SAMPLE_LOGS = Path(__file__).resolve().parents[2] / "sample_logs"
Columns = tuple[list[str], list[str], np.ndarray, np.ndarray]


@pytest.fixture(scope="module")
def pouring() -> Columns:
    """30 demonstrations of the pouring task, sampled by the planner (seconds)."""
    spec = read_task_spec(SAMPLE_LOGS / "specs" / "pouring.toml")
    demos = sample_demonstrations(spec, 30, seed=7)
    rows = [o for d in demos for o in d.observations]
    return (
        [o.demo_id for o in rows],
        [o.action for o in rows],
        np.array([o.start_ns / NS_PER_S for o in rows]),
        np.array([o.end_ns / NS_PER_S for o in rows]),
    )


@pytest.fixture(scope="module")
def prepared(pouring: Columns) -> Prepared:
    return prepare(*pouring)


def sttcs_of(constraints: object) -> set[tuple[str, str, str]]:
    return {(c.a1, c.relation, c.a2) for c in constraints.sttcs}  # type: ignore[attr-defined]


def test_scenario_orders_are_seeded_draws_without_repeats() -> None:
    first = scenario_order(50, 20, seed=3, scenario=4)
    assert first == scenario_order(50, 20, seed=3, scenario=4)
    assert len(set(first)) == 20
    assert all(0 <= i < 50 for i in first)
    assert first != scenario_order(50, 20, seed=3, scenario=5)
    assert first != scenario_order(50, 20, seed=4, scenario=4)
    # A longer scenario begins with the shorter one's draw.
    assert scenario_order(50, 30, seed=3, scenario=4)[:20] == first
    with pytest.raises(ValueError, match="1 to 50"):
        scenario_order(50, 51, seed=0, scenario=0)


def test_prepare_cuts_the_keypoint_differences_per_demonstration(
    pouring: Columns, prepared: Prepared
) -> None:
    whole = fit_apkm(*pouring, fitter=fit_mixtures)
    assert len(prepared.demos) == 30
    for pair, model in whole.pairs.items():
        blocks = [b[pair] for b in prepared.blocks if pair in b]
        joined = np.concatenate(blocks, axis=1)
        for row, key in enumerate(KEYPOINTS):
            assert joined[row].tolist() == model.samples[key].tolist()


@pytest.mark.parametrize("method", ["apkm", "symbolic"])
def test_learning_one_demonstration_at_a_time_ends_where_learning_at_once_does(
    pouring: Columns, prepared: Prepared, method: str
) -> None:
    learner = Learner(prepared, LearningConfig(methods=(method,)))  # type: ignore[arg-type]
    for index in scenario_order(30, 30, seed=0, scenario=0):
        learner.add(index)
    at_once = infer_constraints(fit_apkm(*pouring, fitter=fit_mixtures), method=method)  # type: ignore[arg-type]
    incremental = learner.constraints(method)  # type: ignore[arg-type]
    assert sttcs_of(incremental) == sttcs_of(at_once)
    assert incremental.subtasks == at_once.subtasks
    assert incremental.subtask_precedences == at_once.subtask_precedences
    if method == "symbolic":  # counts add up exactly
        for a, b in zip(incremental.relations, at_once.relations, strict=True):
            assert (a.a1, a.a2) == (b.a1, b.a2)
            assert a.degrees == pytest.approx(b.degrees, abs=1e-12)


@pytest.mark.slow
def test_warm_fits_are_no_worse_than_scikit_learn_on_most_sets(prepared: Prepared) -> None:
    # The quality bar of issue 5 on the sets a scenario grows, at its last step.
    learner = Learner(prepared, LearningConfig(methods=("apkm",)))
    for index in scenario_order(30, 30, seed=0, scenario=1):
        learner.add(index)
    pairs = sorted(learner._mixtures)  # noqa: SLF001 - the pairs the learner fitted
    # Each pair's buffer holds its differences in KEYPOINTS order, one row each.
    sets = [row for p in pairs for row in learner._blocks[p].rows()]  # noqa: SLF001
    warm = [learner.mixtures(*p)[k] for p in pairs for k in KEYPOINTS]
    reference = fit_each(sets, MixtureConfig())
    ours = np.array([bic(x, m) for x, m in zip(sets, warm, strict=True)])
    theirs = np.array([min(m.bic) for m in reference])
    assert np.mean(ours <= theirs + 1e-6 * np.abs(theirs)) >= 0.95
    assert np.mean(ours - theirs) <= 0.0


def test_a_warm_start_from_the_same_set_changes_nothing_it_need_not() -> None:
    rng = np.random.default_rng(0)
    x = np.round(np.concatenate([rng.normal(-1, 0.2, 40), rng.normal(1.5, 0.3, 30)]), 2)
    [cold], [fits] = fit_sweeps([x])
    assert fits is not None
    assert fits.n == fits.cold_n == 70
    grown = np.concatenate([x, [1.4, -0.9]])
    [warm], [after] = fit_sweeps([grown], previous=[fits])
    assert after is not None
    assert after.cold_n == 70  # 72 < 1.25 * 70: EM started from the earlier fits only
    assert warm.components == cold.components == 2
    assert warm.means == pytest.approx(cold.means, abs=0.05)
    [again], _ = fit_sweeps([grown])
    assert min(warm.bic) <= min(again.bic) + 1e-6 * abs(min(again.bic))


def test_a_scenario_scores_every_step_for_both_methods(prepared: Prepared) -> None:
    truth = read_truth(SAMPLE_LOGS / "pouring" / "truth.json")
    order = scenario_order(30, 12, seed=0, scenario=2)
    results = run_scenario(prepared, order, truth, scenario=2)
    assert [(r.step, r.method) for r in results] == [
        (step, m) for step in range(1, 13) for m in ("apkm", "symbolic")
    ]
    assert {r.scenario for r in results} == {2}
    assert [r.demo for r in results[::2]] == [prepared.demos[i] for i in order]
    last = {r.method: r for r in results[-2:]}
    # Twelve demonstrations of pouring: every true STTC is found by both methods.
    assert last["apkm"].score.recall == 1.0
    assert last["symbolic"].score.recall == 1.0
    row = last["apkm"].metrics()
    assert row["tp"] + row["fn"] == len(truth.sttcs)
    assert row["correct_scenario"] == (row["subtasks_correct"] and row["precedences_correct"])
    again = run_scenario(prepared, order, truth, scenario=2)
    assert [r.metrics() for r in again] == [r.metrics() for r in results]


def test_learning_config_rejects_what_no_step_could_use() -> None:
    with pytest.raises(ValueError, match="tau"):
        LearningConfig(tau=1.5)
    with pytest.raises(ValueError, match="method"):
        LearningConfig(methods=())
    with pytest.raises(ValueError, match="method"):
        LearningConfig(methods=("bayes",))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="eps"):
        LearningConfig(epsilon=-1.0)
