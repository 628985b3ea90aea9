"""The learned temporal task model: symbolic and subsymbolic constraints (plain data).

:mod:`pipeline.model.constraints.inference` builds a :class:`TaskConstraints` from an APKM;
:mod:`pipeline.io.constraints` reads and writes it as ``constraints.json``; scoring,
reports and planning read it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from pipeline.defaults import DEFAULT_EPSILON, DEFAULT_TAU, METHODS, Method
from pipeline.model.apkm import DurationStats, FitParameters
from pipeline.model.constraints.subtasks import Merge
from pipeline.model.relations.allen import KeypointName, Relation, check_epsilon

__all__ = [
    "SSTTC",
    "STTC",
    "Dropped",
    "InferParameters",
    "Method",
    "PairDegrees",
    "TaskConstraints",
    "check_fraction",
    "check_method",
]


def check_fraction(name: str, value: float) -> None:
    """Raise ValueError unless ``value`` (a degree, or tau) is in [0, 1] (NaN is not)."""
    if not 0.0 <= value <= 1.0:  # also rejects NaN
        msg = f"{name} must be in [0, 1], got {value}"
        raise ValueError(msg)


def check_method(method: str) -> None:
    """Raise ValueError unless ``method`` is one of :data:`~pipeline.defaults.METHODS`."""
    if method not in METHODS:
        msg = f"unknown inference method {method!r}; expected one of {', '.join(METHODS)}"
        raise ValueError(msg)


@dataclass(frozen=True, slots=True)
class InferParameters:
    """How constraints were inferred, and from an APKM fitted how.

    Checked when made, so that every step after may rely on them; the messages name
    the parameters as the Python API does (the CLI says which flag).

    Attributes:
        epsilon: Equality margin (s), >= 0.
        tau: Least degree of a candidate STTC, in [0, 1].
        method: ``apkm`` (fuzzy degrees) or ``symbolic`` (the crisp baseline).
        fit: The APKM's own parameters; ``None`` for constraints inferred from degrees
            alone (the learning scenarios).

    >>> InferParameters(tau=1.5)
    Traceback (most recent call last):
    ...
    ValueError: tau must be in [0, 1], got 1.5
    """

    epsilon: float = DEFAULT_EPSILON
    tau: float = DEFAULT_TAU
    method: Method = "apkm"
    fit: FitParameters | None = None

    def __post_init__(self) -> None:
        """Reject what no inference could use (tau first, as inference always checked)."""
        check_fraction("tau", self.tau)
        check_epsilon(self.epsilon)
        check_method(self.method)

    def as_dict(self) -> dict[str, Any]:
        """Plain values as ``constraints.json`` writes them: these, then the fit's."""
        fit = self.fit.as_dict() if self.fit is not None else {}
        return {"epsilon": self.epsilon, "tau": self.tau, "method": self.method, **fit}

    @classmethod
    def of(cls, data: Mapping[str, Any]) -> InferParameters:
        """The parameters of a file's plain values (its schema checked).

        >>> InferParameters.of({"epsilon": 0.1, "tau": 0.9, "method": "symbolic"}).fit is None
        True
        """
        rest = {k: v for k, v in data.items() if k not in ("epsilon", "tau", "method")}
        fit = FitParameters.of(rest) if rest else None
        return cls(float(data["epsilon"]), float(data["tau"]), data["method"], fit)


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
        parameters: How they were inferred, and the APKM's parameters.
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
    parameters: InferParameters = field(default_factory=InferParameters)
    merged_subtasks: tuple[Merge, ...] = ()
