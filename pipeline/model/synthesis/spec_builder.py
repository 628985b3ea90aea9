"""A task spec from the plain data of its TOML file.

The I/O layer checks the file against its JSON Schema
(``schemas/task_spec.schema.json``) first; :func:`task_spec` checks what a schema
cannot: that every name refers to something that exists, that numbers stay within the
limits a spec may give, and that repeated actions are numbered without gaps.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any, cast

from pipeline.errors import SpecError
from pipeline.limits import MAX_FPS, MAX_SPEC_SECONDS
from pipeline.model.occurrences import occurrence_name, split_occurrence
from pipeline.model.relations.allen import (
    KEYPOINTS_BY_NAME,
    Keypoints,
    necessary_conditions,
    point_conditions,
)
from pipeline.model.synthesis.taskspec import (
    ActionSpec,
    AnnotationNoise,
    ConstraintSpec,
    Distribution,
    HandSpec,
    ModeSpec,
    TaskSpec,
)

__all__ = ["task_spec"]


def _seconds(value: Any, where: str) -> float:  # noqa: ANN401 - a schema-checked number
    seconds = float(value)
    if abs(seconds) > MAX_SPEC_SECONDS:
        msg = f"{where}: {seconds:g} s is beyond the {MAX_SPEC_SECONDS:g} s a spec may give"
        raise SpecError(msg)
    return seconds


def _fps(value: Any) -> float:  # noqa: ANN401 - a schema-checked number
    fps = float(value)
    if not 0 < fps <= MAX_FPS:
        msg = f"noise/fps: {fps:g} frames per second is not in (0, {MAX_FPS:g}]"
        raise SpecError(msg)
    return fps


def _probability(value: Any, where: str) -> float:  # noqa: ANN401 - a schema-checked number
    p = float(value)
    if not 0.0 <= p < 1.0:  # also rejects NaN
        msg = f"{where}: {p:g} is not a probability in [0, 1)"
        raise SpecError(msg)
    return p


def _annotation(noise: Mapping[str, Any]) -> AnnotationNoise:
    default = AnnotationNoise()
    return AnnotationNoise(
        boundary=_seconds(noise.get("boundary", 0.0), "noise/boundary"),
        offset=_seconds(noise.get("offset", 0.0), "noise/offset"),
        split=_probability(noise.get("split", 0.0), "noise/split"),
        merge=_probability(noise.get("merge", 0.0), "noise/merge"),
        merge_below=_seconds(noise.get("merge_below", default.merge_below), "noise/merge_below"),
        missed=_probability(noise.get("missed", 0.0), "noise/missed"),
    )


def _distribution(data: Mapping[str, Any], where: str) -> Distribution:
    return Distribution(_seconds(data["mean"], where), _seconds(data["std"], where))


def _constraint(data: Mapping[str, Any], actions: set[str], where: str) -> ConstraintSpec:
    constraint = ConstraintSpec(
        a1=data["a1"],
        relation=data["relation"],
        a2=data["a2"],
        offsets={
            KEYPOINTS_BY_NAME[k]: _distribution(v, f"{where}: gap {k!r}")
            for k, v in data.get("offsets", {}).items()
        },
    )
    for name in (constraint.a1, constraint.a2):
        if name not in actions:
            prefix = f"{where}: constraint {constraint.label!r} names unknown action "
            raise _unknown_action(name, actions, prefix)
    if constraint.a1 == constraint.a2:
        msg = f"{where}: constraint {constraint.label!r} relates an action to itself"
        raise SpecError(msg)
    strict = {
        k for k in necessary_conditions(constraint.relation)
        if point_conditions(constraint.relation)[k] != "equals"
    }  # fmt: skip
    for key, dist in constraint.offsets.items():
        if key not in strict:
            names: list[str] = [n for n, k in KEYPOINTS_BY_NAME.items() if k in strict] or ["none"]
            msg = (
                f"{where}: constraint {constraint.label!r} has no gap {_offset_name(key)!r}; "
                f"its gaps are {', '.join(names)}"
            )
            raise SpecError(msg)
        if dist.mean <= 0:
            msg = f"{where}: gap {_offset_name(key)!r} of {constraint.label!r} must be positive"
            raise SpecError(msg)
    return constraint


def _offset_name(key: Keypoints) -> str:
    return next(name for name, k in KEYPOINTS_BY_NAME.items() if k == key)


def _actions(data: Mapping[str, Any]) -> tuple[ActionSpec, ...]:
    actions = []
    for i, item in enumerate(data["actions"]):
        spec = ActionSpec(
            verb=item["verb"],
            object=item.get("object", ""),
            hand=item["hand"],
            duration=_distribution(item["duration"], f"actions/{i}/duration"),
            subtask=item["subtask"],
            # The schema lets 2.0 through as an integer; ids number occurrences as ints.
            occurrence=int(item["occurrence"]) if "occurrence" in item else None,
        )
        if spec.duration.mean <= 0:
            msg = f"action {spec.id!r}: duration mean must be positive, got {spec.duration.mean}"
            raise SpecError(msg)
        actions.append(spec)
    plain = [a.label for a in actions if a.occurrence is None]
    if duplicates := sorted({i for i in plain if plain.count(i) > 1}):
        msg = (
            f"actions given twice: {', '.join(duplicates)} (the later entries of an action "
            "done more than once take occurrence = 2, 3, ...)"
        )
        raise SpecError(msg)
    actions = _numbered(actions)
    ids = [a.id for a in actions]
    if duplicates := sorted({i for i in ids if ids.count(i) > 1}):
        msg = f"actions given twice: {', '.join(duplicates)}"
        raise SpecError(msg)
    return tuple(actions)


def _numbered(actions: list[ActionSpec]) -> list[ActionSpec]:
    """The actions with every entry of a repeated one numbered (the first: 1).

    Raises:
        SpecError: Occurrence numbers given twice or with a gap, one occurrence alone,
            or occurrences of one action on different hands.
    """
    groups: dict[str, list[int]] = {}
    for i, a in enumerate(actions):
        groups.setdefault(a.label, []).append(i)
    numbered = list(actions)
    for label, members in groups.items():
        given = [actions[i].occurrence for i in members]
        if given == [None]:
            continue
        numbers = [k or 1 for k in given]
        if len(members) == 1:
            msg = (
                f"action {label!r} has occurrence {numbers[0]} but no other occurrence"
                if numbers[0] == 1
                else f"action {label!r} has occurrence {numbers[0]} but no occurrence 1"
            )
            raise SpecError(msg)
        if twice := sorted({k for k in numbers if numbers.count(k) > 1}):
            msg = f"action {label!r}: occurrence {twice[0]} given twice"
            raise SpecError(msg)
        if max(numbers) > len(numbers):  # distinct numbers, so one of 1 .. n is missing
            missing = next(k for k in range(1, len(numbers) + 1) if k not in numbers)
            msg = f"action {label!r} has occurrence {max(numbers)} but no occurrence {missing}"
            raise SpecError(msg)
        if len(hands := sorted({actions[i].hand for i in members})) > 1:
            msg = (
                f"the occurrences of {label!r} are on different hands ({', '.join(hands)}); "
                "occurrences are counted per hand, so all must be on one"
            )
            raise SpecError(msg)
        for i, k in zip(members, numbers, strict=True):
            numbered[i] = replace(actions[i], occurrence=k)
    return numbered


def _unknown_action(name: str, known: set[str], where: str) -> SpecError:
    """The error for a name that is no action id, with the ids of its occurrences if any."""
    numbers = sorted(k for a, k in map(split_occurrence, known) if a == name and k is not None)
    occurrences = [occurrence_name(name, k) for k in numbers]
    hint = (
        f"; it is done more than once: name an occurrence, {' or '.join(map(repr, occurrences))}"
        if occurrences
        else ""
    )
    return SpecError(f"{where}{name!r}{hint}")


def _subtasks(data: Mapping[str, Any], actions: tuple[ActionSpec, ...]) -> tuple[str, ...]:
    subtasks = [s["name"] for s in data["subtasks"]]
    if duplicates := sorted({s for s in subtasks if subtasks.count(s) > 1}):
        msg = f"subtasks given twice: {', '.join(duplicates)}"
        raise SpecError(msg)
    for action in actions:
        if action.subtask not in subtasks:
            msg = f"action {action.id!r} is in unknown subtask {action.subtask!r}"
            raise SpecError(msg)
    for subtask in subtasks:
        if not any(a.subtask == subtask for a in actions):
            msg = f"subtask {subtask!r} has no actions"
            raise SpecError(msg)
    for before, after in ((p["before"], p["after"]) for p in data.get("precedences", [])):
        for name in (before, after):
            if name not in subtasks:
                msg = f"precedence {before!r} before {after!r} names unknown subtask {name!r}"
                raise SpecError(msg)
    return tuple(subtasks)


def _mode(item: Mapping[str, Any], known: set[str], subtasks: tuple[str, ...]) -> ModeSpec:
    where = f"mode {item['name']!r}"
    for name in item.get("order", []):
        if name not in subtasks:
            msg = f"{where}: order names unknown subtask {name!r}"
            raise SpecError(msg)
    for name in item.get("hands", {}):
        if name not in known:
            raise _unknown_action(name, known, f"{where}: hands names unknown action ")
    return ModeSpec(
        name=item["name"],
        weight=float(item["weight"]),
        order=tuple(item.get("order", ())),
        hands=cast("dict[str, HandSpec]", dict(item.get("hands", {}))),
        constraints=tuple(_constraint(c, known, where) for c in item.get("constraints", [])),
    )


def _check_occurrence_hands(actions: tuple[ActionSpec, ...], modes: list[ModeSpec]) -> None:
    """Refuse a mode that puts the occurrences of one action on different hands."""
    for mode in modes:
        hands: dict[str, set[str]] = {}
        for a in actions:
            if a.occurrence is not None:
                hands.setdefault(a.label, set()).add(mode.hands.get(a.id, a.hand))
        for label, found in hands.items():
            if len(found) > 1:
                msg = (
                    f"mode {mode.name!r}: the occurrences of {label!r} are on different "
                    f"hands ({', '.join(sorted(found))}); occurrences are counted per hand, "
                    "so all must be on one"
                )
                raise SpecError(msg)


def task_spec(data: Mapping[str, Any]) -> TaskSpec:
    """Build a :class:`TaskSpec` from schema-valid plain data.

    Raises:
        SpecError: A name refers to nothing, a duration or gap is not positive, a time
            exceeds :data:`MAX_SPEC_SECONDS`, an action id or subtask is given twice, or
            the occurrences of a repeated action are numbered wrongly or on two hands.
    """
    actions = _actions(data)
    subtasks = _subtasks(data, actions)
    known = {a.id for a in actions}
    modes = [_mode(m, known, subtasks) for m in data.get("modes", [])]
    names = [m.name for m in modes]
    if duplicates := sorted({n for n in names if names.count(n) > 1}):
        msg = f"modes given twice: {', '.join(duplicates)}"
        raise SpecError(msg)
    _check_occurrence_hands(actions, modes)
    noise = data.get("noise", {})
    return TaskSpec(
        name=data["name"],
        description=data.get("description", ""),
        demos=int(data.get("demos", 20)),
        min_gap=_seconds(data.get("min_gap", 0.25), "min_gap"),
        min_duration=_seconds(data.get("min_duration", 0.4), "min_duration"),
        idle=_distribution(data.get("idle", {"mean": 0.3, "std": 0.15}), "idle"),
        subtask_gap=_distribution(
            data.get("subtask_gap", {"mean": 0.5, "std": 0.2}), "subtask_gap"
        ),
        jitter=_seconds(noise.get("jitter", 0.015), "noise/jitter"),
        fps=_fps(noise.get("fps", 30.0)),
        actions=actions,
        subtasks=subtasks,
        constraints=tuple(
            _constraint(c, known, "constraints") for c in data.get("constraints", [])
        ),
        precedences=tuple((p["before"], p["after"]) for p in data.get("precedences", [])),
        modes=tuple(modes) or (ModeSpec("default", 1.0),),
        annotation=_annotation(noise),
    )
