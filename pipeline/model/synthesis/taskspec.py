"""Task specs: the synthetic tasks ``ttm-pipe synth`` demonstrates.

A spec names a task's actions (with the hand that does each and a duration
distribution), its subtasks, Allen constraints between actions (with the distributions
of their gaps), required subtask orders, alternative ways of doing the task (modes) and
label noise. :func:`task_spec` builds one from the plain data of a TOML file (after its
JSON Schema, ``schemas/task_spec.schema.json``, has been checked by the I/O layer) and
checks what a schema cannot: that every name refers to something that exists.

An action done more than once is one entry per occurrence, with the same verb, object
and hand, the later ones numbered by ``occurrence`` (2, 3, ...; an entry without it is
the first). Their ids are those a learner gives them (:mod:`pipeline.model.occurrences`):
``hold bowl #1``, ``hold bowl #2``; the demonstrations label every one ``hold bowl``, and
the planner keeps them in their order.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Literal, cast

from pipeline.errors import SpecError
from pipeline.limits import MAX_FPS, MAX_SPEC_SECONDS
from pipeline.model.actions import action_id
from pipeline.model.occurrences import occurrence_name, split_occurrence
from pipeline.model.relations.allen import (
    KEYPOINTS_BY_NAME,
    Keypoints,
    Relation,
    necessary_conditions,
    point_conditions,
)

__all__ = [
    "ActionSpec",
    "AnnotationNoise",
    "ConstraintSpec",
    "Distribution",
    "HandSpec",
    "ModeSpec",
    "TaskSpec",
    "task_spec",
]

HandSpec = Literal["left", "right", "both"]


@dataclass(frozen=True, slots=True)
class Distribution:
    """A normal distribution in seconds, truncated at ``mean +- 3 std``."""

    mean: float
    std: float

    def support(self, floor: float = -float("inf")) -> tuple[float, float]:
        """Return (lo, hi) of the truncated distribution, lo raised to ``floor``.

        >>> Distribution(1.0, 0.1).support(floor=0.8)
        (0.8, 1.3)
        """
        lo = max(self.mean - 3 * self.std, floor)
        return round(lo, 12), round(max(self.mean + 3 * self.std, lo), 12)


@dataclass(frozen=True, slots=True)
class AnnotationNoise:
    """How people who label video disagree with the true segment boundaries.

    All of it is off by default; the spec's ``[noise]`` table sets it. Labels made by
    stepping through video are off by a tenth of a second or more at every boundary
    (``boundary``), one annotator may lag another by a steady amount (``offset``), and
    segmentation itself varies: one segment labelled as two (``split``), a short one
    folded into its neighbour (``merge``), one not labelled at all (``missed``).

    Attributes:
        boundary: Std (s) of the move of each cut between a hand's segments, truncated
            at 3 std; a cut that ends one segment and starts the next moves once, for
            both.
        offset: Std (s) of a shift of all of one hand's labels in one demonstration,
            truncated at 3 std.
        split: Probability that a segment is labelled as two segments of its action,
            cut at a uniform point of its middle half.
        merge: Probability that a segment shorter than ``merge_below`` is absorbed by a
            neighbour on its hand (which then covers it).
        merge_below: Longest segment (s) that ``merge`` may absorb.
        missed: Probability that a segment is not labelled at all.
    """

    boundary: float = 0.0
    offset: float = 0.0
    split: float = 0.0
    merge: float = 0.0
    merge_below: float = 0.5
    missed: float = 0.0

    @property
    def active(self) -> bool:
        """Whether any of it changes a label."""
        return any((self.boundary, self.offset, self.split, self.merge, self.missed))

    def as_dict(self) -> dict[str, float]:
        """The parameters as plain data, as ``truth.json`` records them."""
        return {
            "boundary": self.boundary,
            "offset": self.offset,
            "split": self.split,
            "merge": self.merge,
            "merge_below": self.merge_below,
            "missed": self.missed,
        }


@dataclass(frozen=True, slots=True)
class ActionSpec:
    """One action of the task; of a repeated action, one occurrence.

    ``occurrence`` is ``None`` for an action done once, k for the k-th occurrence (by
    start time) of one done more than once.
    """

    verb: str
    object: str
    hand: HandSpec
    duration: Distribution
    subtask: str
    occurrence: int | None = None

    @property
    def label(self) -> str:
        """What a demonstration labels it: ``verb`` or ``verb object``."""
        return action_id(self.verb, self.object)

    @property
    def id(self) -> str:
        """The action id: its label, numbered ``label #k`` when it is an occurrence."""
        return (
            self.label if self.occurrence is None else occurrence_name(self.label, self.occurrence)
        )


@dataclass(frozen=True, slots=True)
class ConstraintSpec:
    """``a1 relation a2``, with the gap distributions of its strict conditions."""

    a1: str
    relation: Relation
    a2: str
    offsets: Mapping[Keypoints, Distribution] = field(default_factory=dict)

    @property
    def label(self) -> str:
        """How errors name the constraint: ``hold cup contains pour milk``."""
        return f"{self.a1} {self.relation} {self.a2}"


@dataclass(frozen=True, slots=True)
class ModeSpec:
    """One way of doing the task, drawn with probability proportional to ``weight``."""

    name: str
    weight: float
    order: tuple[str, ...] = ()
    hands: Mapping[str, HandSpec] = field(default_factory=dict)
    constraints: tuple[ConstraintSpec, ...] = ()


@dataclass(frozen=True, slots=True)
class TaskSpec:
    """A whole task (see the module docstring); times in seconds."""

    name: str
    description: str
    demos: int
    min_gap: float
    min_duration: float
    idle: Distribution
    subtask_gap: Distribution
    jitter: float
    fps: float
    actions: tuple[ActionSpec, ...]
    subtasks: tuple[str, ...]
    constraints: tuple[ConstraintSpec, ...]
    precedences: tuple[tuple[str, str], ...]
    modes: tuple[ModeSpec, ...]
    annotation: AnnotationNoise = field(default_factory=AnnotationNoise)

    @property
    def duration_floor(self) -> float:
        """Least duration (s) of any action: durations are truncated there."""
        return max(self.min_gap, self.min_duration)

    @property
    def action_ids(self) -> tuple[str, ...]:
        """Action ids in spec order."""
        return tuple(a.id for a in self.actions)

    def action(self, action: str) -> ActionSpec:
        """Return the action with id ``action``."""
        return next(a for a in self.actions if a.id == action)

    def members(self, subtask: str) -> tuple[str, ...]:
        """Return the ids of the actions of ``subtask``, in spec order."""
        return tuple(a.id for a in self.actions if a.subtask == subtask)

    def hands_in(self, mode: ModeSpec) -> dict[str, HandSpec]:
        """Return the hand of every action in ``mode``."""
        return {a.id: mode.hands.get(a.id, a.hand) for a in self.actions}

    @property
    def occurrence_order(self) -> tuple[tuple[str, str], ...]:
        """(``label #k``, ``label #k+1``) of every repeated action: the order they keep."""
        by_label: dict[str, dict[int, str]] = {}
        for a in self.actions:
            if a.occurrence is not None:
                by_label.setdefault(a.label, {})[a.occurrence] = a.id
        return tuple((ids[k], ids[k + 1]) for ids in by_label.values() for k in range(1, len(ids)))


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
            names = [n for n, k in KEYPOINTS_BY_NAME.items() if k in strict] or ["none"]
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
