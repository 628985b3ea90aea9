"""Scoring against a truth, on hand-built models whose scores are worked out by hand."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import pytest

from pipeline.errors import InfeasibleError
from pipeline.io.truth import read_truth
from pipeline.model.constraints.task import STTC, TaskConstraints
from pipeline.model.evaluation.scoring import Score, score, score_dict, truth_closure
from pipeline.model.evaluation.truth import Ambiguous, Truth, TruthConstraint
from pipeline.model.relations.allen import ALL, Relation, mask, relations_of

Spec = tuple[str, Relation, str]
SAMPLE_LOGS = Path(__file__).parents[2] / "sample_logs"


def learned(
    sttcs: Sequence[Spec],
    subtasks: Sequence[Sequence[str]] = (("a", "b", "c", "d"),),
    precedences: Sequence[tuple[int, int]] = (),
) -> TaskConstraints:
    actions = tuple(sorted({a for s in subtasks for a in s}))
    return TaskConstraints(
        actions=actions,
        relations=(),
        sttcs=tuple(STTC(a1, r, a2, 0.9) for a1, r, a2 in sttcs),
        dropped=(),
        subtasks=tuple(tuple(s) for s in subtasks),
        subtask_precedences=tuple(precedences),
        ssttcs=(),
    )


def true(
    sttcs: Sequence[Spec],
    subtasks: Sequence[Sequence[str]] = (("a", "b", "c", "d"),),
    precedences: Sequence[tuple[int, int]] = (),
    ambiguous: Sequence[Spec] = (),
) -> Truth:
    return Truth(
        task="t",
        actions=tuple(sorted({a for s in subtasks for a in s})),
        sttcs=tuple(TruthConstraint(a1, r, a2, "specified") for a1, r, a2 in sttcs),
        ambiguous=tuple(Ambiguous(a1, r, a2, 0.9) for a1, r, a2 in ambiguous),
        subtasks=tuple(tuple(s) for s in subtasks),
        subtask_names=tuple(f"s{i}" for i in range(len(subtasks))),
        subtask_precedences=tuple(precedences),
    )


def test_counts_true_and_false_positives_and_false_negatives() -> None:
    truth = true([("a", "during", "b"), ("a", "meets", "c"), ("b", "overlaps", "d")])
    model = learned([("a", "during", "b"), ("c", "equals", "d")])
    s = score(model, truth)
    assert s.true_positives == (("a", "during", "b"),)
    assert s.false_positives == (("c", "equals", "d"),)
    assert s.false_negatives == (("a", "meets", "c"), ("b", "overlaps", "d"))
    assert (s.tp, s.fp, s.fn) == (1, 1, 2)
    assert s.precision == pytest.approx(1 / 2)
    assert s.recall == pytest.approx(1 / 3)


def test_a_wrong_relation_on_a_truth_pair_is_a_false_positive_and_a_false_negative() -> None:
    s = score(learned([("a", "overlaps", "b")]), true([("a", "during", "b")]))
    assert s.false_positives == (("a", "overlaps", "b"),)
    assert s.false_negatives == (("a", "during", "b"),)
    assert (s.tp, s.precision, s.recall) == (0, 0.0, 0.0)


def test_pairs_are_compared_in_either_order() -> None:
    s = score(learned([("b", "contains", "a")]), true([("a", "during", "b")]))
    assert s.true_positives == (("a", "during", "b"),)
    assert (s.fp, s.fn) == (0, 0)
    assert s.verdict("b", "contains", "a") == "TP"


def test_an_sttc_on_an_ambiguous_pair_is_neither_true_nor_false_positive() -> None:
    truth = true([("a", "meets", "b")], ambiguous=[("c", "before", "d")])
    for relation in ("before", "overlaps"):
        s = score(learned([("a", "meets", "b"), ("c", relation, "d")]), truth)
        assert s.ambiguous_hits == (("c", relation, "d"),)
        assert (s.tp, s.fp, s.fn) == (1, 0, 0)
        assert s.precision == 1.0
        assert s.verdict("d", "after", "c") == ("ambiguous" if relation == "before" else None)


def test_an_inferred_relation_the_truth_entails_by_composition_is_an_entailed_fp() -> None:
    truth = true([("a", "before", "b"), ("b", "before", "c")])
    s = score(learned([("a", "before", "b"), ("b", "before", "c"), ("a", "before", "c")]), truth)
    assert s.entailed_fps == (("a", "before", "c"),)
    assert s.false_positives == (("a", "before", "c"),)  # still counted in precision
    assert s.precision == pytest.approx(2 / 3)
    assert s.verdict("c", "after", "a") == "entailed FP"


def test_a_relation_the_truth_only_allows_among_others_is_not_entailed() -> None:
    # a meets b, b during c: a may overlap, start or be during c (Allen's table).
    truth = true([("a", "meets", "b"), ("b", "during", "c")])
    s = score(learned([("a", "overlaps", "c")]), truth)
    assert s.false_positives == (("a", "overlaps", "c"),)
    assert s.entailed_fps == ()


def test_the_closure_follows_compositions_over_several_steps() -> None:
    closure = truth_closure(
        ["a", "b", "c", "d"], [("a", "meets", "b"), ("b", "meets", "c"), ("c", "meets", "d")]
    )
    assert relations_of(closure["a", "c"]) == ("before",)
    assert relations_of(closure["a", "d"]) == ("before",)
    assert closure["a", "b"] == mask(["meets"])


def test_the_closure_leaves_unrelated_pairs_unconstrained() -> None:
    closure = truth_closure(["a", "b", "c", "d"], [("a", "before", "b")])
    assert closure["c", "d"] == ALL
    assert closure["a", "c"] == ALL


def test_a_contradictory_truth_is_infeasible() -> None:
    triples: list[Spec] = [("a", "before", "b"), ("b", "before", "c"), ("a", "after", "c")]
    with pytest.raises(InfeasibleError, match="contradict each other"):
        truth_closure(["a", "b", "c"], triples)


def test_nothing_inferred_has_precision_one_and_an_empty_truth_recall_one() -> None:
    s = score(learned([]), true([("a", "before", "b")]))
    assert (s.precision, s.recall) == (1.0, 0.0)
    s = score(learned([("a", "before", "b")]), true([]))
    assert (s.precision, s.recall) == (0.0, 1.0)


def test_subtask_partition_right_whatever_the_order_and_numbering() -> None:
    truth = true([], subtasks=[("a", "b"), ("c", "d")], precedences=[(0, 1)])
    model = learned([], subtasks=[("d", "c"), ("b", "a")], precedences=[(1, 0)])
    s = score(model, truth)
    assert s.subtasks_correct
    assert s.precedences_correct
    assert s.correct_scenario


def test_subtask_partition_wrong() -> None:
    truth = true([], subtasks=[("a", "b"), ("c", "d")])
    s = score(learned([], subtasks=[("a", "b", "c"), ("d",)]), truth)
    assert not s.subtasks_correct
    assert not s.correct_scenario


def test_subtasks_are_compared_over_the_actions_the_truth_knows() -> None:
    truth = true([], subtasks=[("a", "b"), ("c", "d")])
    model = learned([], subtasks=[("a", "b", "idle"), ("c", "d"), ("unknown",)])
    assert score(model, truth).subtasks_correct


def test_precedence_wrong_makes_the_scenario_incorrect() -> None:
    truth = true([], subtasks=[("a", "b"), ("c", "d")], precedences=[(0, 1)])
    for precedences in ([(1, 0)], []):
        s = score(learned([], subtasks=[("a", "b"), ("c", "d")], precedences=precedences), truth)
        assert s.subtasks_correct
        assert not s.precedences_correct
        assert not s.correct_scenario


def test_precedences_are_compared_as_orders() -> None:
    subtasks = [("a",), ("b",), ("c",)]
    truth = true([], subtasks=subtasks, precedences=[(0, 1), (1, 2)])
    model = learned([], subtasks=subtasks, precedences=[(0, 1), (1, 2), (0, 2)])
    assert score(model, truth).precedences_correct


def test_lists_are_sorted_and_score_dict_is_plain_json() -> None:
    truth = true([("c", "meets", "d"), ("a", "meets", "b")])
    s = score(learned([("c", "equals", "d"), ("a", "equals", "b")]), truth)
    assert s.false_positives == (("a", "equals", "b"), ("c", "equals", "d"))
    doc = score_dict(s)
    assert doc["precision"] == 0.0
    assert (doc["tp"], doc["fp"], doc["fn"], doc["entailed_fp"]) == (0, 2, 2, 0)
    assert doc["false_negatives"] == [
        {"a1": "a", "relation": "meets", "a2": "b"},
        {"a1": "c", "relation": "meets", "a2": "d"},
    ]
    assert doc["correct_scenario"] is True


def test_score_is_frozen() -> None:
    s = score(learned([]), true([]))
    assert isinstance(s, Score)
    with pytest.raises(AttributeError):
        s.subtasks_correct = False  # type: ignore[misc]


@pytest.mark.parametrize("task", ["pouring", "muesli", "motor_disassembly"])
def test_the_truth_itself_scores_perfectly_and_entails_what_it_leaves_out(task: str) -> None:
    truth = read_truth(SAMPLE_LOGS / task / "truth.json")
    model = TaskConstraints(
        actions=truth.actions,
        relations=(),
        sttcs=tuple(STTC(c.a1, c.relation, c.a2, 1.0) for c in truth.sttcs),
        dropped=(),
        subtasks=truth.subtasks,
        subtask_precedences=truth.subtask_precedences,
        ssttcs=(),
    )
    s = score(model, truth)
    assert (s.precision, s.recall, s.fp, s.correct_scenario) == (1.0, 1.0, 0, True)
    # With the entailed STTCs left out of the truth, the model's ones become FPs, and
    # composition recovers some of them from the specified ones.
    specified = replace(truth, sttcs=tuple(c for c in truth.sttcs if c.kind == "specified"))
    s = score(model, specified)
    assert s.fp == len(truth.sttcs) - len(specified.sttcs)
    assert set(s.entailed_fps) <= set(s.false_positives)
