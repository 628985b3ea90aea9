"""Ground truth of a synthetic task: the constraints a learner should find.

* **specified**: the Allen constraints the spec states for every execution;
* **entailed**: every further relation between two actions that holds in all valid
  executions: in each execution's temporal network the signs of all four keypoint
  differences are forced, clear of the equality margin and the label noise, and the
  relation they give is the same in every execution;
* **ambiguous**: pairs scoring neither requires nor counts as wrong: pairs outside
  these whose commonest relation, classified with the equality margin, holds in at
  least ``threshold`` of the observation pairs of a large sample of demonstrations
  (``common``), and true relations that the spec's label noise hides, holding in fewer
  than ``identifiable`` of them (``hidden``). The sample carries the same label noise
  as the demonstrations, so what is required is what a learner can see;
* the **subtasks**: connected components of the actions under the specified and
  entailed relations other than before/after (they must be the spec's subtasks);
* the **subtask precedences**: S_i before S_j when a before-relation links them;
* the **optional links**: pairs of actions of two subtasks that are not ordered apart in
  at least ``threshold`` (but fewer than ``identifiable``) of the sampled observation
  pairs; a learner that joins their subtasks is not wrong, as an STTC on an ambiguous
  pair is not (:func:`pipeline.model.evaluation.scoring.score`).

Pairs are reported with ``a1 < a2`` (by id), the relation read from a1 to a2.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Final, Literal

from pipeline.defaults import DEFAULT_EPSILON
from pipeline.model.relations.allen import Relation, converse

__all__ = [
    "COMMON",
    "IDENTIFIABLE",
    "Ambiguous",
    "AmbiguousKind",
    "Truth",
    "TruthConstraint",
    "TruthParameters",
    "normalise",
]

IDENTIFIABLE: Final = 0.95
"""Least share of the sampled (noisy) observation pairs a true relation must hold in to
be required of a learner."""
COMMON: Final = 0.8
"""Least share of a pair's commonest relation that makes it ambiguous (``common``),
and of pairs not ordered apart that makes two subtasks' link optional."""


@dataclass(frozen=True, slots=True)
class TruthConstraint:
    """One true STTC, ``a1 relation a2`` with a1 < a2."""

    a1: str
    relation: Relation
    a2: str
    kind: Literal["specified", "entailed"]


AmbiguousKind = Literal["common", "hidden"]


@dataclass(frozen=True, slots=True)
class Ambiguous:
    """A pair whose ``relation`` holds in ``frequency`` of the sampled observation pairs.

    ``common``: not a true relation, but its pair's commonest one; ``hidden``: a true
    relation that the label noise hides too often for a learner to be held to it.
    """

    a1: str
    relation: Relation
    a2: str
    frequency: float
    kind: AmbiguousKind = "common"


@dataclass(frozen=True, slots=True)
class TruthParameters:
    """How a truth was computed (see the module docstring).

    Attributes:
        epsilon: Equality margin (s) the relations were classified with.
        threshold: Least share of the sampled observation pairs that makes a pair's
            commonest relation ``common``, and two subtasks' link optional.
        identifiable: Least share a true relation must hold in to be required.
        samples: How many noisy demonstrations were sampled.
        noise: The spec's label noise: jitter, frame rate and annotation noise (s, or a
            probability), by the names of the spec's ``noise`` table.
    """

    epsilon: float = DEFAULT_EPSILON
    threshold: float = COMMON
    identifiable: float = IDENTIFIABLE
    samples: int = 0
    noise: Mapping[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """Plain values as ``truth.json`` writes them."""
        return {
            "epsilon": self.epsilon,
            "threshold": self.threshold,
            "identifiable": self.identifiable,
            "samples": self.samples,
            "noise": dict(self.noise),
        }

    @classmethod
    def of(cls, data: Mapping[str, Any]) -> TruthParameters | None:
        """The parameters of a file's plain values (its schema checked).

        ``None`` for a file without any (older versions wrote none); a key it lacks
        takes its default.

        >>> TruthParameters.of({"noise": {"boundary": 0.1}}).noise
        {'boundary': 0.1}
        """
        if not data:
            return None
        default = cls()
        return cls(
            float(data.get("epsilon", default.epsilon)),
            float(data.get("threshold", default.threshold)),
            float(data.get("identifiable", default.identifiable)),
            int(data.get("samples", default.samples)),
            {k: float(v) for k, v in data.get("noise", {}).items()},
        )


@dataclass(frozen=True, slots=True)
class Truth:
    """The ground truth of a task (see the module docstring)."""

    task: str
    actions: tuple[str, ...]
    sttcs: tuple[TruthConstraint, ...]
    ambiguous: tuple[Ambiguous, ...]
    subtasks: tuple[tuple[str, ...], ...]
    subtask_names: tuple[str, ...]
    subtask_precedences: tuple[tuple[int, int], ...]
    parameters: TruthParameters | None = None
    optional_links: tuple[tuple[str, str], ...] = ()

    @property
    def boundary_noise(self) -> float:
        """The std (s) of the labels' boundary noise the truth was made for (0: none).

        >>> noisy = TruthParameters(noise={"boundary": 0.1})
        >>> Truth("t", (), (), (), (), (), (), noisy).boundary_noise
        0.1
        """
        # Truths of older versions record no noise.
        return self.parameters.noise.get("boundary", 0.0) if self.parameters else 0.0

    @property
    def label(self) -> str:
        """The task, with its boundary noise when it has some: how reports name it.

        >>> noisy = TruthParameters(noise={"boundary": 0.1})
        >>> Truth("t", (), (), (), (), (), (), noisy).label
        't, boundary noise 0.1 s'
        """
        sigma = self.boundary_noise
        return f"{self.task}, boundary noise {sigma:g} s" if sigma else self.task


def normalise(a1: str, relation: Relation, a2: str) -> tuple[str, Relation, str]:
    """Return the pair with ``a1 < a2``, the relation turned with it.

    >>> normalise("pour milk", "during", "hold cup")
    ('hold cup', 'contains', 'pour milk')
    """
    return (a1, relation, a2) if a1 < a2 else (a2, converse(relation), a1)
