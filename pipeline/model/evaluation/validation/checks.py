"""A model's STTCs and SSTTCs checked on one held-out demonstration.

How each check counts is told in :mod:`pipeline.model.evaluation.validation`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import NDArray

from pipeline.model.apkm import APKM
from pipeline.model.constraints.baseline import relation_counts
from pipeline.model.constraints.inference import select_component
from pipeline.model.constraints.task import SSTTC, TaskConstraints
from pipeline.model.differences import mirror_samples
from pipeline.model.evaluation.truth import normalise
from pipeline.model.mixture import Mixture
from pipeline.model.relations.allen import (
    KEYPOINTS,
    KEYPOINTS_BY_NAME,
    RELATIONS,
    Keypoints,
    Relation,
    point_conditions,
)

__all__ = [
    "ONE_STD",
    "TWO_STD",
    "Block",
    "Calibration",
    "GaussianCheck",
    "RelationCheck",
    "Violations",
    "check_gaussians",
    "check_model",
    "check_relations",
]

ONE_STD: Final = math.erf(1 / math.sqrt(2))
"""Share of a normal distribution within one std of its mean (0.6827)."""
TWO_STD: Final = math.erf(2 / math.sqrt(2))
"""Share within two stds (0.9545)."""

Pair = tuple[str, str]
Block = Mapping[Pair, NDArray[np.float64]]
"""One demonstration's keypoint differences: (a1, a2), a1 < a2 -> (4, m) in KEYPOINTS
order, m its observation pairs (:attr:`pipeline.model.evaluation.learning.Prepared.blocks`)."""


@dataclass(frozen=True, slots=True)
class Violations:
    """Crisp checks of STTCs on observation pairs.

    Attributes:
        checked: Observation pairs that fit an Allen relation under the margin.
        violated: Those of them of another relation than the STTC's.
        unclassified: Observation pairs that fit none (left out of the rate).
    """

    checked: int = 0
    violated: int = 0
    unclassified: int = 0

    @property
    def rate(self) -> float | None:
        """``violated / checked``; ``None`` when nothing was checked."""
        return self.violated / self.checked if self.checked else None

    def __add__(self, other: Violations) -> Violations:
        """The checks of both."""
        return Violations(
            self.checked + other.checked,
            self.violated + other.violated,
            self.unclassified + other.unclassified,
        )


@dataclass(frozen=True, slots=True)
class Calibration:
    """Held-out differences against a Gaussian N(mean, std^2).

    Attributes:
        differences: How many.
        within_1: Those with ``|d - mean| <= std``.
        within_2: Those with ``|d - mean| <= 2 std``.
    """

    differences: int = 0
    within_1: int = 0
    within_2: int = 0

    @property
    def share_1(self) -> float | None:
        """``within_1 / differences``; ``None`` without differences."""
        return self.within_1 / self.differences if self.differences else None

    @property
    def share_2(self) -> float | None:
        """``within_2 / differences``; ``None`` without differences."""
        return self.within_2 / self.differences if self.differences else None

    def __add__(self, other: Calibration) -> Calibration:
        """The differences of both."""
        return Calibration(
            self.differences + other.differences,
            self.within_1 + other.within_1,
            self.within_2 + other.within_2,
        )


@dataclass(frozen=True, slots=True)
class RelationCheck:
    """One STTC ``a1 relation a2`` (a1 < a2) on one held-out demonstration."""

    a1: str
    relation: Relation
    a2: str
    demo: str
    violations: Violations


@dataclass(frozen=True, slots=True)
class GaussianCheck:
    """One SSTTC on one held-out demonstration.

    Attributes:
        calibration: Over all its held-out differences.
        component: Over those the training GMM assigns to the SSTTC's component.
    """

    a1: str
    a2: str
    relation: Relation
    keypoints: str
    demo: str
    calibration: Calibration
    component: Calibration


def _samples(block: Block, a1: str, a2: str) -> dict[Keypoints, NDArray[np.float64]] | None:
    """The differences of (a1, a2) in that order, ``None`` if they do not co-occur."""
    rows = block.get((a1, a2) if a1 < a2 else (a2, a1))
    if rows is None or rows.shape[1] == 0:
        return None
    samples = dict(zip(KEYPOINTS, rows, strict=True))
    return samples if a1 < a2 else mirror_samples(samples)


def check_relations(
    sttcs: Iterable[tuple[str, Relation, str]], block: Block, epsilon: float, demo: str = ""
) -> list[RelationCheck]:
    """Check each STTC ``(a1, relation, a2)`` on the observation pairs of one demonstration.

    Each pair is classified by :func:`~pipeline.model.constraints.baseline.relation_counts` with
    margin ``epsilon``. STTCs whose actions do not co-occur in ``block`` give no check.
    Each check is reported with a1 < a2 (the relation read from a1 to a2).

    >>> block = {("a", "b"): np.array([[-2.0], [-3.0], [-0.5], [-1.5]])}
    >>> [c.violations for c in check_relations([("a", "before", "b")], block, 0.1)]
    [Violations(checked=1, violated=0, unclassified=0)]
    >>> [c.violations.violated for c in check_relations([("b", "before", "a")], block, 0.1)]
    [1]

    Raises:
        ValueError: ``epsilon`` is negative or NaN.
    """
    checks = []
    for sttc in sttcs:
        a1, relation, a2 = normalise(*sttc)
        samples = _samples(block, a1, a2)
        if samples is None:
            continue
        counts = relation_counts(samples, epsilon)
        checked = int(counts.sum())
        kept = int(counts[RELATIONS.index(relation)])
        unclassified = len(samples["ss"]) - checked
        checks.append(
            RelationCheck(
                a1, relation, a2, demo, Violations(checked, checked - kept, unclassified)
            )
        )
    return checks


def _calibration(d: NDArray[np.float64], mean: float, std: float) -> Calibration:
    off = np.abs(d - mean)
    return Calibration(len(d), int(np.sum(off <= std)), int(np.sum(off <= 2 * std)))


def _assigned(d: NDArray[np.float64], m: Mixture) -> NDArray[np.intp]:
    """The component of ``m`` of greatest posterior probability for each of ``d``."""
    z = (d[:, None] - m.means[None, :]) / m.stds[None, :]
    log_p = np.log(m.weights)[None, :] - np.log(m.stds)[None, :] - 0.5 * z**2
    return np.asarray(np.argmax(log_p, axis=1), dtype=np.intp)


def check_gaussians(
    ssttcs: Iterable[SSTTC], apkm: APKM | None, block: Block, epsilon: float, demo: str = ""
) -> list[GaussianCheck]:
    """Check each SSTTC against the held-out differences of one demonstration.

    ``apkm`` is the model the SSTTCs were inferred from: its GMM of the SSTTC's pair and
    keypoints, and the component :func:`~pipeline.model.constraints.inference.select_component`
    picks in it with margin ``epsilon``, tell which differences belong to the SSTTC's
    component. Without it (or if that component is not the SSTTC's), the component
    figures count no difference.
    """
    checks = []
    for s in ssttcs:
        samples = _samples(block, s.a1, s.a2)
        if samples is None:
            continue
        k = KEYPOINTS_BY_NAME[s.keypoints]
        d = samples[k]
        component = Calibration()
        pair = apkm.pair(s.a1, s.a2) if apkm is not None else None
        if pair is not None:
            m = pair.mixtures[k]
            i = select_component(m, point_conditions(s.relation)[k], epsilon)
            if i is not None and float(m.means[i]) == s.mean and float(m.stds[i]) == s.std:
                component = _calibration(d[_assigned(d, m) == i], s.mean, s.std)
        checks.append(
            GaussianCheck(
                s.a1,
                s.a2,
                s.relation,
                s.keypoints,
                demo,
                _calibration(d, s.mean, s.std),
                component,
            )
        )
    return checks


def check_model(
    model: TaskConstraints, apkm: APKM | None, block: Block, demo: str = ""
) -> tuple[list[RelationCheck], list[GaussianCheck]]:
    """Check a learned model's STTCs and SSTTCs on one held-out demonstration.

    The margin is the model's own (``model.parameters.epsilon``).
    """
    epsilon = model.parameters.epsilon
    sttcs = [(c.a1, c.relation, c.a2) for c in model.sttcs]
    return (
        check_relations(sttcs, block, epsilon, demo),
        check_gaussians(model.ssttcs, apkm, block, epsilon, demo),
    )
