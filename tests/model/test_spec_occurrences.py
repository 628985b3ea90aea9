"""Task specs with a repeated action: parsing, the planner's demonstrations, the truth."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import pytest

from pipeline.errors import SpecError
from pipeline.model.synthesis.executions import enumerate_executions, sample_demonstrations
from pipeline.model.synthesis.spec_builder import task_spec
from pipeline.model.synthesis.taskspec import AnnotationNoise, TaskSpec
from pipeline.model.synthesis.truth import task_truth

NS = 1e9


def action(verb: str, hand: str = "left", subtask: str = "s", **extra: Any) -> dict[str, Any]:
    return {
        "verb": verb,
        "object": "bowl" if verb == "hold" else "",
        "hand": hand,
        "duration": {"mean": 1.0, "std": 0.1},
        "subtask": subtask,
        **extra,
    }


def spec_of(actions: Sequence[dict[str, Any]], **extra: Any) -> TaskSpec:
    subtasks = list(dict.fromkeys(a["subtask"] for a in actions))
    return task_spec(
        {
            "name": "t",
            "actions": list(actions),
            "subtasks": [{"name": s} for s in subtasks],
            **extra,
        }
    )


# --- parsing -----------------------------------------------------------------------------


def test_the_entries_of_a_repeated_action_are_numbered_the_first_without_occurrence() -> None:
    spec = spec_of([action("hold"), action("stir", "right"), action("hold", occurrence=2)])
    assert spec.action_ids == ("hold bowl #1", "stir", "hold bowl #2")
    assert [a.label for a in spec.actions] == ["hold bowl", "stir", "hold bowl"]
    assert spec.occurrence_order == (("hold bowl #1", "hold bowl #2"),)


def test_occurrences_may_be_numbered_in_any_entry_order() -> None:
    spec = spec_of(
        [action("hold", occurrence=3), action("hold", occurrence=1), action("hold", occurrence=2)]
    )
    assert spec.action_ids == ("hold bowl #3", "hold bowl #1", "hold bowl #2")
    assert spec.occurrence_order == (
        ("hold bowl #1", "hold bowl #2"),
        ("hold bowl #2", "hold bowl #3"),
    )


@pytest.mark.parametrize(
    ("actions", "message"),
    [
        (
            [action("hold"), action("hold"), action("stir", "right")],
            (
                "actions given twice: hold bowl (the later entries of an action done more "
                "than once take occurrence = 2, 3, ...)"
            ),
        ),
        (
            [action("hold"), action("hold", occurrence=2), action("hold", occurrence=2)],
            "action 'hold bowl': occurrence 2 given twice",
        ),
        (
            [action("hold", occurrence=2), action("hold", occurrence=3)],
            "action 'hold bowl' has occurrence 3 but no occurrence 1",
        ),
        (
            [action("hold"), action("hold", occurrence=3)],
            "action 'hold bowl' has occurrence 3 but no occurrence 2",
        ),
        (
            [action("hold", occurrence=2), action("stir", "right")],
            "action 'hold bowl' has occurrence 2 but no occurrence 1",
        ),
        (
            [action("hold", occurrence=1), action("stir", "right")],
            "action 'hold bowl' has occurrence 1 but no other occurrence",
        ),
        (
            [action("hold"), action("hold", "right", occurrence=2)],
            (
                "the occurrences of 'hold bowl' are on different hands (left, right); "
                "occurrences are counted per hand, so all must be on one"
            ),
        ),
    ],
    ids=[
        "twice-unnumbered",
        "number-twice",
        "no-first",
        "gap",
        "alone-second",
        "alone-first",
        "two-hands",
    ],
)
def test_wrongly_numbered_occurrences_are_spec_errors(
    actions: list[dict[str, Any]], message: str
) -> None:
    with pytest.raises(SpecError) as err:
        spec_of(actions)
    assert str(err.value) == message


def test_a_constraint_on_the_plain_label_names_the_occurrences() -> None:
    with pytest.raises(SpecError) as err:
        spec_of(
            [action("hold"), action("hold", occurrence=2), action("stir", "right")],
            constraints=[{"a1": "hold bowl", "relation": "contains", "a2": "stir"}],
        )
    assert str(err.value) == (
        "constraints: constraint 'hold bowl contains stir' names unknown action 'hold bowl'; "
        "it is done more than once: name an occurrence, 'hold bowl #1' or 'hold bowl #2'"
    )


def test_a_mode_that_moves_one_occurrence_to_the_other_hand_is_a_spec_error() -> None:
    with pytest.raises(SpecError, match="mode 'm': the occurrences of 'hold bowl' are on"):
        spec_of(
            [action("hold"), action("hold", occurrence=2), action("stir", "right")],
            modes=[{"name": "m", "weight": 1.0, "hands": {"hold bowl #2": "right"}}],
        )


# --- the demonstrations and the truth ------------------------------------------------------


@pytest.fixture(scope="module")
def holding_twice() -> TaskSpec:
    """The left hand holds a bowl twice, the right hand stirs during the first hold only.

    Entries are listed second occurrence first: the planner must still do #1 first.
    """
    return spec_of(
        [
            action("hold", occurrence=2, subtask="b"),
            action("hold", subtask="a"),
            action("stir", "right", subtask="a"),
        ],
        constraints=[
            {
                "a1": "hold bowl #1",
                "relation": "contains",
                "a2": "stir",
                "offsets": {
                    "start-start": {"mean": 0.3, "std": 0.05},
                    "end-end": {"mean": 0.3, "std": 0.05},
                },
            }
        ],
        precedences=[{"before": "a", "after": "b"}],
    )


def test_the_generator_labels_every_occurrence_plainly_and_in_order(
    holding_twice: TaskSpec,
) -> None:
    demos = sample_demonstrations(holding_twice, 5, seed=1)
    for demo in demos:
        left = [o for o in demo.observations if o.hand == "left"]
        assert [o.action for o in left] == ["hold bowl", "hold bowl"]
        [stir] = [o for o in demo.observations if o.hand == "right"]
        first, second = sorted(left, key=lambda o: o.start_ns)
        # The stirring happens in the first hold (by start time), 0.3 s in at either end.
        assert first.start_ns < stir.start_ns < stir.end_ns < first.end_ns
        assert abs((stir.start_ns - first.start_ns) / NS - 0.3) < 0.25
        assert second.start_ns >= first.end_ns


def test_the_truth_names_the_occurrences(holding_twice: TaskSpec) -> None:
    executions = enumerate_executions(holding_twice)
    sample = sample_demonstrations(holding_twice, 50, seed=0, stream=1)
    truth = task_truth(holding_twice, executions, sample)
    assert truth.actions == ("hold bowl #1", "hold bowl #2", "stir")
    found = {(c.a1, c.relation, c.a2) for c in truth.sttcs}
    assert found == {
        ("hold bowl #1", "contains", "stir"),
        ("hold bowl #1", "before", "hold bowl #2"),
        ("hold bowl #2", "after", "stir"),
    }
    assert truth.ambiguous == ()
    assert {frozenset(s) for s in truth.subtasks} == {
        frozenset({"hold bowl #1", "stir"}),
        frozenset({"hold bowl #2"}),
    }


def test_the_truth_numbers_noisy_labels_as_a_learner_does(holding_twice: TaskSpec) -> None:
    """A missed first hold makes the second one #1 for a learner, after the stirring.

    With each segment missed with probability 0.1, of the demonstrations that show a
    hold #1 and the stirring, 0.9 / (1 - 0.1^2) = 0.909 see the first hold as #1: too few
    for the truth to require ``contains`` (95 %), which counting by the spec's own ids
    (always 1.0) would.
    """
    noisy = replace(holding_twice, annotation=AnnotationNoise(missed=0.1))
    sample = sample_demonstrations(noisy, 400, seed=0, stream=1)
    truth = task_truth(noisy, enumerate_executions(noisy), sample)
    [hidden] = [a for a in truth.ambiguous if (a.a1, a.a2) == ("hold bowl #1", "stir")]
    assert (hidden.relation, hidden.kind) == ("contains", "hidden")
    assert hidden.frequency == pytest.approx(0.909, abs=0.04)


def test_an_occurrence_written_as_a_float_is_numbered_as_an_integer() -> None:
    spec = spec_of([action("hold"), action("hold", occurrence=2.0)])
    assert spec.action_ids == ("hold bowl #1", "hold bowl #2")
