"""Task specs: the synthetic tasks ``ttm-pipe synth`` demonstrates.

A spec names a task's actions (with the hand that does each and a duration
distribution), its subtasks, Allen constraints between actions (with the distributions
of their gaps), required subtask orders, alternative ways of doing the task (modes) and
label noise. :func:`~pipeline.model.synthesis.spec_builder.task_spec` builds one from
the plain data of a TOML file.

An action done more than once is one entry per occurrence, with the same verb, object
and hand, the later ones numbered by ``occurrence`` (2, 3, ...; an entry without it is
the first). Their ids are those a learner gives them (:mod:`pipeline.model.occurrences`):
``hold bowl #1``, ``hold bowl #2``; the demonstrations label every one ``hold bowl``, and
the planner keeps them in their order.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

from pipeline.model.actions import action_id
from pipeline.model.occurrences import occurrence_name
from pipeline.model.relations.allen import (
    Keypoints,
    Relation,
)

__all__ = [
    "ActionSpec",
    "AnnotationNoise",
    "ConstraintSpec",
    "Distribution",
    "HandSpec",
    "ModeSpec",
    "TaskSpec",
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
