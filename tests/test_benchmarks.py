"""The bundled benchmarks, learned with the default parameters, find what their truth says.

``sample_logs/pouring`` (20 demonstrations) and ``sample_logs/muesli`` (60) are read from
their MCAP renditions by the extract stage and learned with :func:`pipeline.learn`
(the default, batched fitter, in as many worker processes as there are cores);
``sample_logs/stirring`` (60, a repeated action) from its CSV labels, with and without
occurrences. Fitting still takes seconds, so each benchmark is learned once per module.
"""

from __future__ import annotations

from pathlib import Path

import pytest

import pipeline
from pipeline import TaskModel
from pipeline.io.truth import read_truth
from pipeline.model.evaluation.scoring import score
from pipeline.model.evaluation.truth import Truth
from pipeline.stages.extract import extract

SAMPLE_LOGS = Path(__file__).resolve().parent.parent / "sample_logs"


def learned(name: str, folder: Path) -> TaskModel:
    keypoints = folder / "keypoints.parquet"
    extract([SAMPLE_LOGS / name / "mcap"], keypoints, show_progress=False)
    return pipeline.learn(keypoints)


@pytest.fixture(scope="module")
def stirring_keypoints(tmp_path_factory: pytest.TempPathFactory) -> Path:
    keypoints = tmp_path_factory.mktemp("stirring") / "keypoints.parquet"
    extract([SAMPLE_LOGS / "stirring" / "csv"], keypoints, show_progress=False)
    return keypoints


@pytest.fixture(scope="module")
def stirring(stirring_keypoints: Path) -> TaskModel:
    return pipeline.learn(stirring_keypoints, occurrences=True)


@pytest.fixture(scope="module")
def stirring_plain(stirring_keypoints: Path) -> TaskModel:
    return pipeline.learn(stirring_keypoints)


@pytest.fixture(scope="module")
def pouring(tmp_path_factory: pytest.TempPathFactory) -> TaskModel:
    return learned("pouring", tmp_path_factory.mktemp("pouring"))


@pytest.fixture(scope="module")
def muesli(tmp_path_factory: pytest.TempPathFactory) -> TaskModel:
    return learned("muesli", tmp_path_factory.mktemp("muesli"))


def truth_of(name: str) -> Truth:
    return read_truth(SAMPLE_LOGS / name / "truth.json")


def subtask_of(subtasks: tuple[tuple[str, ...], ...], action: str) -> frozenset[str]:
    [found] = [frozenset(s) for s in subtasks if action in s]
    return found


# --- pouring -----------------------------------------------------------------------------


def test_pouring_is_learned_from_its_twenty_demonstrations(pouring: TaskModel) -> None:
    assert pouring.apkm.durations["pour milk"].n == 20
    assert pouring.apkm.durations["hold cup"].n == 20


def test_pouring_finds_hold_cup_contains_pour_milk(pouring: TaskModel) -> None:
    found = pouring.relation("hold cup", "pour milk")
    assert found is not None
    assert found[0] == "contains"
    assert found[1] >= pouring.constraints.parameters.tau


@pytest.mark.parametrize(
    ("keypoints", "mean"),
    [("start-start", -0.5), ("end-end", 0.5)],
    ids=["hold-starts-half-a-second-before-pouring", "hold-ends-half-a-second-after-it"],
)
def test_pouring_times_hold_cup_around_pour_milk_by_half_a_second(
    pouring: TaskModel, keypoints: str, mean: float
) -> None:
    [ssttc] = [s for s in pouring.ssttcs("hold cup", "pour milk") if s.keypoints == keypoints]
    assert (ssttc.a1, ssttc.relation, ssttc.a2) == ("hold cup", "contains", "pour milk")
    assert ssttc.mean == pytest.approx(mean, abs=0.1)
    assert ssttc.std < 0.2
    assert ssttc.n == 20


def test_pouring_scored_against_its_truth_misses_nothing(pouring: TaskModel) -> None:
    result = score(pouring.constraints, truth_of("pouring"))
    assert result.false_negatives == ()
    assert result.recall == 1.0
    assert result.correct_scenario


# --- muesli ------------------------------------------------------------------------------


def test_muesli_is_learned_from_all_sixty_demonstrations(muesli: TaskModel) -> None:
    assert {d.n for d in muesli.apkm.durations.values()} == {60}
    assert set(muesli.actions) == set(truth_of("muesli").actions)


def test_muesli_finds_exactly_the_four_subtasks_of_its_truth(muesli: TaskModel) -> None:
    truth = truth_of("muesli")
    assert len(truth.subtasks) == 4
    assert {frozenset(s) for s in muesli.subtasks} == {frozenset(s) for s in truth.subtasks}


def test_muesli_finds_the_one_precedence_cut_banana_before_pour_banana(
    muesli: TaskModel,
) -> None:
    subtasks = muesli.subtasks
    order = {
        (frozenset(subtasks[i]), frozenset(subtasks[j]))
        for i, j in muesli.constraints.subtask_precedences
    }
    required = (subtask_of(subtasks, "cut banana"), subtask_of(subtasks, "pour banana"))
    assert required in order
    # Any other is the order of 56 of the 60 demonstrations, which the truth allows.
    assert order <= {
        required,
        (subtask_of(subtasks, "cut banana"), subtask_of(subtasks, "pour milk")),
    }


def test_muesli_scored_against_its_truth_has_recall_one(muesli: TaskModel) -> None:
    result = score(muesli.constraints, truth_of("muesli"))
    assert result.false_negatives == ()
    assert result.recall == 1.0
    assert result.subtasks_correct
    assert result.precedences_correct


# --- stirring: the left hand holds the bowl twice -----------------------------------------


def test_stirring_with_occurrences_finds_its_whole_truth(stirring: TaskModel) -> None:
    truth = truth_of("stirring")
    assert set(stirring.actions) == set(truth.actions)
    result = score(stirring.constraints, truth)
    assert (result.precision, result.recall) == (1.0, 1.0)
    assert result.correct_scenario
    assert stirring.constraints.parameters.fit is not None
    assert stirring.constraints.parameters.fit.occurrences


@pytest.mark.parametrize(
    ("a1", "a2", "relation"),
    [
        ("hold bowl #1", "stir whisk", "contains"),
        ("hold bowl #2", "pour milk", "contains"),
        ("hold bowl #2", "stir whisk", "after"),
        ("approach bowl", "hold bowl #1", "meets"),
        ("hold bowl #1", "hold bowl #2", "before"),
    ],
)
def test_stirring_relates_each_hold_on_its_own(
    stirring: TaskModel, a1: str, a2: str, relation: str
) -> None:
    found = stirring.relation(a1, a2)
    assert found is not None
    assert found[0] == relation


def test_stirring_without_occurrences_cannot_relate_the_holds(
    stirring_plain: TaskModel,
) -> None:
    # Half of the observation pairs show the first hold around the stirring, half the
    # second one after it: no relation comes near tau.
    assert stirring_plain.relation("hold bowl", "stir whisk") is None
    degrees = stirring_plain.degrees("hold bowl", "stir whisk")
    assert degrees["contains"] == pytest.approx(0.5, abs=0.05)
    assert degrees["after"] == pytest.approx(0.5, abs=0.05)
    result = score(stirring_plain.constraints, truth_of("stirring"))
    missed = {(a1, a2) for a1, _, a2 in result.false_negatives}
    assert ("hold bowl #1", "stir whisk") in missed
    assert all("hold bowl #" in a1 + a2 for a1, a2 in missed)
    assert result.recall < 0.75
    assert not result.subtasks_correct
