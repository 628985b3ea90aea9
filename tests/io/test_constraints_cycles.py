"""constraints.json: precedences that form a cycle are refused; merged subtasks round-trip.

Inference makes the precedences acyclic (:mod:`pipeline.model.constraints.subtasks`), but a file
written by an older version, or by hand, may order subtasks both ways: reading it must
fail with the file named, not later in the planner. The files are written here with the
real writer from hand-made :class:`TaskConstraints`.
"""

from __future__ import annotations

import json
import re
from itertools import pairwise
from pathlib import Path

import pytest

from pipeline.errors import InputError
from pipeline.io.constraints import read_constraints, write_constraints
from pipeline.model.apkm import DurationStats
from pipeline.model.constraints.subtasks import Merge
from pipeline.model.constraints.task import (
    SSTTC,
    STTC,
    InferParameters,
    PairDegrees,
    TaskConstraints,
)
from pipeline.model.relations.allen import RELATIONS, Relation

SOURCE = {"path": "apkm.json", "sha256": "0" * 64}
PARAMETERS = InferParameters(0.1, 0.5, "apkm")


def model(
    subtasks: tuple[tuple[str, ...], ...],
    precedences: tuple[tuple[int, int], ...],
    merged: tuple[Merge, ...] = (),
) -> TaskConstraints:
    actions = tuple(sorted(a for s in subtasks for a in s))
    return TaskConstraints(
        actions=actions,
        relations=(),
        sttcs=(),
        dropped=(),
        subtasks=subtasks,
        subtask_precedences=precedences,
        ssttcs=(),
        durations={a: DurationStats(3, 1.0, 0.1, 0.9, 1.1) for a in actions},
        parameters=PARAMETERS,
        merged_subtasks=merged,
    )


def written(tmp_path: Path, constraints: TaskConstraints) -> Path:
    path = tmp_path / "constraints.json"
    write_constraints(constraints, path, SOURCE)
    return path


def cycle_error(path: Path) -> str:
    with pytest.raises(InputError) as err:
        read_constraints(path)
    assert err.value.path == path
    assert err.value.record == "subtask_precedences"
    message = str(err.value)
    assert message.startswith(f"{path}: subtask_precedences: the precedences form a cycle: ")
    return message


def named_cycle(message: str) -> list[int]:
    """The subtasks of ``... form a cycle: subtask i before subtask j before ...``."""
    _, cycle = message.split("the precedences form a cycle: ")
    steps = cycle.split(" before ")
    assert all(re.fullmatch(r"subtask \d+", s) for s in steps), cycle
    return [int(s.removeprefix("subtask ")) for s in steps]


TWO = (("a",), ("b",))


def test_two_subtasks_ordered_both_ways_are_refused_naming_the_file_and_the_cycle(
    tmp_path: Path,
) -> None:
    path = written(tmp_path, model(TWO, ((1, 0), (0, 1))))
    assert json.loads(path.read_text())["subtask_precedences"] == [[1, 0], [0, 1]]
    message = cycle_error(path)
    assert message == (
        f"{path}: subtask_precedences: the precedences form a cycle: "
        "subtask 0 before subtask 1 before subtask 0"
    )


@pytest.mark.parametrize(
    "precedences",
    [
        ((0, 1), (1, 0)),
        ((1, 0), (0, 1)),
        ((0, 1), (1, 2), (2, 0)),
        ((0, 2), (2, 1), (1, 0), (1, 3)),
        ((0, 0),),
        ((2, 3), (0, 1), (1, 2), (3, 1)),  # 0 leads into the cycle 1, 2, 3
    ],
)
def test_the_cycle_named_is_one_the_file_orders(
    tmp_path: Path, precedences: tuple[tuple[int, int], ...]
) -> None:
    subtasks = tuple((name,) for name in "abcd")
    message = cycle_error(written(tmp_path, model(subtasks, precedences)))
    cycle = named_cycle(message)
    assert len(cycle) >= 2
    assert cycle[0] == cycle[-1]
    assert len(set(cycle[:-1])) == len(cycle) - 1  # a simple cycle
    for step in pairwise(cycle):
        assert step in precedences  # "i before j" is a precedence of the file


def test_a_self_precedence_is_a_cycle_of_one(tmp_path: Path) -> None:
    message = cycle_error(written(tmp_path, model(TWO, ((0, 1), (1, 1)))))
    assert message.endswith("the precedences form a cycle: subtask 1 before subtask 1")


def test_acyclic_precedences_are_read(tmp_path: Path) -> None:
    subtasks = (("a",), ("b",), ("c",))
    precedences = ((0, 1), (0, 2), (1, 2))
    assert read_constraints(written(tmp_path, model(subtasks, precedences))) == model(
        subtasks, precedences
    )


def test_the_cycle_of_sorted_precedences_is_named_from_its_first_subtask(
    tmp_path: Path,
) -> None:
    message = cycle_error(written(tmp_path, model(TWO, ((0, 1), (1, 0)))))
    assert message.endswith("subtask 0 before subtask 1 before subtask 0")


# --- merged subtasks --------------------------------------------------------------------

MERGED = (
    Merge(
        parts=(("a", "b"), ("c", "d")),
        because=(("a", "before", "c"), ("b", "after", "d")),
    ),
    Merge(
        parts=(("e",), ("f",), ("g",)),
        because=(("e", "before", "f"), ("f", "before", "g"), ("g", "before", "e")),
    ),
)


def test_merged_subtasks_round_trip(tmp_path: Path) -> None:
    subtasks = (("a", "b", "c", "d"), ("e", "f", "g"), ("h",))
    original = model(subtasks, ((0, 2), (1, 2)), MERGED)
    path = written(tmp_path, original)
    doc = json.loads(path.read_text())
    assert doc["merged_subtasks"] == [
        {
            "parts": [["a", "b"], ["c", "d"]],
            "because": [["a", "before", "c"], ["b", "after", "d"]],
        },
        {
            "parts": [["e"], ["f"], ["g"]],
            "because": [["e", "before", "f"], ["f", "before", "g"], ["g", "before", "e"]],
        },
    ]
    back = read_constraints(path)
    assert back.merged_subtasks == MERGED
    assert all(
        isinstance(m.parts, tuple) and isinstance(m.because, tuple) for m in back.merged_subtasks
    )
    assert back == original
    # What was read writes the same file again.
    again = tmp_path / "again" / "constraints.json"
    again.parent.mkdir()
    write_constraints(back, again, SOURCE)
    assert json.loads(again.read_text()) == doc


def test_a_model_with_everything_round_trips_with_its_merges(tmp_path: Path) -> None:
    degrees: dict[Relation, float] = dict.fromkeys(RELATIONS, 0.0)
    degrees |= {"contains": 0.9, "before": 0.1}
    original = TaskConstraints(
        actions=("a", "b", "c"),
        relations=(PairDegrees("a", "b", degrees),),
        sttcs=(STTC("a", "contains", "b", 0.9), STTC("a", "before", "c", 0.8)),
        dropped=(),
        subtasks=(("a", "b", "c"),),
        subtask_precedences=(),
        ssttcs=(SSTTC("a", "b", "contains", "start-start", -0.5, 0.05, 1.0, 3),),
        durations={a: DurationStats(3, 1.0, 0.1, 0.9, 1.1, 0.5, {"left": 3}) for a in "abc"},
        parameters=PARAMETERS,
        merged_subtasks=(Merge((("a", "b"), ("c",)), (("a", "before", "c"),)),),
    )
    assert read_constraints(written(tmp_path, original)) == original


def test_a_file_from_before_merges_were_recorded_reads_with_none(tmp_path: Path) -> None:
    path = written(tmp_path, model(TWO, ((0, 1),), ()))
    doc = json.loads(path.read_text())
    assert doc.pop("merged_subtasks") == []
    path.write_text(json.dumps(doc))
    assert read_constraints(path).merged_subtasks == ()


def test_a_merge_naming_an_unknown_action_is_refused(tmp_path: Path) -> None:
    merge = Merge((("a",), ("zz",)), (("a", "before", "zz"),))
    path = written(tmp_path, model((("a", "b"),), (), (merge,)))
    with pytest.raises(InputError, match="unknown action 'zz'"):
        read_constraints(path)


def test_a_subtask_naming_an_unknown_action_is_refused(tmp_path: Path) -> None:
    constraints = model((("a",), ("b",)), ((0, 1),))
    path = written(tmp_path, constraints)
    doc = json.loads(path.read_text())
    doc["subtasks"] = [["a"], ["b", "zz"]]
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError, match="unknown action 'zz'"):
        read_constraints(path)
