"""The learned temporal task model: symbolic and subsymbolic constraints (plain data).

:mod:`pipeline.model.constraints.inference` builds a :class:`TaskConstraints` from an APKM;
:mod:`pipeline.io.constraints` reads and writes it as ``constraints.json``; scoring,
reports and planning read it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from pipeline.defaults import Method
from pipeline.model.apkm import DurationStats
from pipeline.model.constraints.subtasks import Merge
from pipeline.model.relations.allen import KeypointName, Relation

__all__ = ["SSTTC", "STTC", "Dropped", "Method", "PairDegrees", "TaskConstraints"]


@dataclass(frozen=True, slots=True)
class PairDegrees:
    """Degrees of membership of (a1, a2), a1 < a2, to all 13 Allen relations."""

    a1: str
    a2: str
    degrees: Mapping[Relation, float]


@dataclass(frozen=True, slots=True)
class STTC:
    """A symbolic temporal task constraint: ``a1 relation a2`` with its degree."""

    a1: str
    relation: Relation
    a2: str
    degree: float


@dataclass(frozen=True, slots=True)
class Dropped:
    """A candidate STTC left out because it would make the network inconsistent.

    ``conflicts_with`` are STTCs chosen before it that, by Allen's composition table,
    rule it out (the ones on a path between its two actions).
    """

    candidate: STTC
    conflicts_with: tuple[STTC, ...]


@dataclass(frozen=True, slots=True)
class SSTTC:
    """A subsymbolic constraint: the difference ``keypoints`` of (a1, a2) ~ N(mean, std^2).

    ``keypoints`` names the keypoints of a1 and a2, e.g. ``"end-start"`` is e1 - s2
    (seconds); ``weight`` and ``n`` are the chosen component's weight and the size of
    the sample set it was fitted on.
    """

    a1: str
    a2: str
    relation: Relation
    keypoints: KeypointName
    mean: float
    std: float
    weight: float
    n: int


@dataclass(frozen=True, slots=True)
class TaskConstraints:
    """Everything inference learns about a task.

    Attributes:
        actions: Action ids, sorted.
        relations: Degrees of every co-occurring pair (a1 < a2).
        sttcs: The chosen STTCs, contradiction-free, in the order they were chosen.
        dropped: Candidates left out, with the STTCs they conflicted with.
        subtasks: Connected components of the non-before/after STTCs, each sorted, the
            list sorted by first action.
        subtask_precedences: (i, j): subtask i before subtask j.
        ssttcs: Subsymbolic constraints of the STTCs.
        durations: action -> its duration statistics (s), mean start and hand counts.
        parameters: epsilon, tau, method, and the APKM's parameters.
        merged_subtasks: Subtasks made of parts the precedences ordered both ways.
    """

    actions: tuple[str, ...]
    relations: tuple[PairDegrees, ...]
    sttcs: tuple[STTC, ...]
    dropped: tuple[Dropped, ...]
    subtasks: tuple[tuple[str, ...], ...]
    subtask_precedences: tuple[tuple[int, int], ...]
    ssttcs: tuple[SSTTC, ...]
    durations: Mapping[str, DurationStats] = field(default_factory=dict)
    parameters: Mapping[str, Any] = field(default_factory=dict)
    merged_subtasks: tuple[Merge, ...] = ()
