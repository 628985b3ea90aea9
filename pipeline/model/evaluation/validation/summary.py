"""The checks of every fold added up: per fold, per STTC, per SSTTC and over all.

A rate is violated observation pairs over checked ones, a share differences within
over differences, each summed before dividing.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Final

from pipeline.model.constraints.task import TaskConstraints
from pipeline.model.evaluation.truth import normalise
from pipeline.model.evaluation.validation.checks import (
    Calibration,
    GaussianCheck,
    RelationCheck,
    Violations,
)
from pipeline.model.relations.allen import Relation

__all__ = [
    "DEFAULT_FRACTIONS",
    "CurvePoint",
    "FoldResult",
    "FoldSummary",
    "SsttcSummary",
    "SttcSummary",
    "Summary",
    "Validation",
    "summarise",
]

DEFAULT_FRACTIONS: Final = (0.25, 0.5, 0.75, 1.0)
"""Shares of each fold's training demonstrations of the learning curve."""


@dataclass(frozen=True, slots=True)
class FoldResult:
    """The checks of one fold's model on its held-out demonstrations.

    Attributes:
        fold: The fold's number (0 ..).
        held_out: Its demonstrations.
        training: How many demonstrations the model was learned from.
        sttcs: The model's STTCs, (a1, relation, a2) with a1 < a2.
        ssttcs: The model's SSTTCs, (a1, a2, relation, keypoints).
        relations, gaussians: The checks, every held-out demonstration's.
    """

    fold: int
    held_out: tuple[str, ...]
    training: int
    sttcs: tuple[tuple[str, Relation, str], ...]
    ssttcs: tuple[tuple[str, str, Relation, str], ...]
    relations: tuple[RelationCheck, ...]
    gaussians: tuple[GaussianCheck, ...]

    @classmethod
    def of(
        cls,
        fold: int,
        training: int,
        model: TaskConstraints,
        checks: Mapping[str, tuple[Sequence[RelationCheck], Sequence[GaussianCheck]]],
    ) -> FoldResult:
        """The result of ``model``, learned from ``training`` demonstrations.

        ``checks``: held-out demonstration -> its checks (:func:`check_model`).
        """
        sttcs = tuple(normalise(c.a1, c.relation, c.a2) for c in model.sttcs)
        ssttcs = tuple((s.a1, s.a2, s.relation, s.keypoints) for s in model.ssttcs)
        return cls(
            fold,
            tuple(sorted(checks)),
            training,
            sttcs,
            ssttcs,
            tuple(c for d in sorted(checks) for c in checks[d][0]),
            tuple(g for d in sorted(checks) for g in checks[d][1]),
        )


@dataclass(frozen=True, slots=True)
class FoldSummary:
    """One fold's figures, all its held-out checks added up."""

    fold: int
    held_out: tuple[str, ...]
    training: int
    sttcs: int
    ssttcs: int
    violations: Violations
    calibration: Calibration
    component: Calibration


@dataclass(frozen=True, slots=True)
class SttcSummary:
    """One STTC over the folds whose model has it.

    Attributes:
        folds: How many folds' models have it.
        demos: Held-out demonstrations it was checked on (both actions occur there).
        violating: Those of them with an observation pair that violates it, sorted.
        violations: Its checks, added up.
    """

    a1: str
    relation: Relation
    a2: str
    folds: int
    demos: int
    violating: tuple[str, ...]
    violations: Violations


@dataclass(frozen=True, slots=True)
class SsttcSummary:
    """One SSTTC (a pair's relation and keypoints) over the folds whose model has it."""

    a1: str
    a2: str
    relation: Relation
    keypoints: str
    folds: int
    calibration: Calibration
    component: Calibration


@dataclass(frozen=True, slots=True)
class Summary:
    """The checks of every fold, added up.

    Attributes:
        folds: Per fold.
        violations, calibration, component: Over all folds, STTCs and SSTTCs.
        sttcs: Per STTC, sorted by (a1, a2, relation).
        ssttcs: Per SSTTC, sorted by (a1, a2, relation, keypoints).
    """

    folds: tuple[FoldSummary, ...]
    violations: Violations
    calibration: Calibration
    component: Calibration
    sttcs: tuple[SttcSummary, ...]
    ssttcs: tuple[SsttcSummary, ...]

    @property
    def mean_training(self) -> float:
        """The mean number of training demonstrations over the folds."""
        return sum(f.training for f in self.folds) / len(self.folds) if self.folds else 0.0


def _total(items: Iterable[Violations]) -> Violations:
    return sum(items, Violations())


def _sum(items: Iterable[Calibration]) -> Calibration:
    return sum(items, Calibration())


def summarise(results: Sequence[FoldResult]) -> Summary:
    """Add the checks of the folds up: per fold, per STTC, per SSTTC and over all.

    >>> v = Violations(1, 1)
    >>> checks = [
    ...     RelationCheck("a", "before", "b", d, v if d == "x" else Violations(1))
    ...     for d in ("x", "y", "z")
    ... ]
    >>> sttcs = (("a", "before", "b"),)
    >>> s = summarise([FoldResult(0, ("x", "y", "z"), 3, sttcs, (), tuple(checks), ())])
    >>> s.violations.rate, s.sttcs[0].violating
    (0.3333333333333333, ('x',))
    """
    folds = tuple(
        FoldSummary(
            r.fold,
            r.held_out,
            r.training,
            len(r.sttcs),
            len(r.ssttcs),
            _total(c.violations for c in r.relations),
            _sum(c.calibration for c in r.gaussians),
            _sum(c.component for c in r.gaussians),
        )
        for r in results
    )
    # Every STTC and SSTTC some fold learned, checked or not (its actions may never
    # co-occur in a held-out demonstration).
    learned: dict[tuple[str, str, Relation], set[int]] = {}
    learned_ssttcs: dict[tuple[str, str, Relation, str], set[int]] = {}
    by_sttc: dict[tuple[str, str, Relation], list[RelationCheck]] = {}
    by_ssttc: dict[tuple[str, str, Relation, str], list[GaussianCheck]] = {}
    for r in results:
        for a1, relation, a2 in r.sttcs:
            learned.setdefault((a1, a2, relation), set()).add(r.fold)
        for key in r.ssttcs:
            learned_ssttcs.setdefault(key, set()).add(r.fold)
        for c in r.relations:
            by_sttc.setdefault((c.a1, c.a2, c.relation), []).append(c)
        for g in r.gaussians:
            by_ssttc.setdefault((g.a1, g.a2, g.relation, g.keypoints), []).append(g)
    sttcs = tuple(
        SttcSummary(
            a1,
            relation,
            a2,
            len(folds),
            len(checks := by_sttc.get((a1, a2, relation), [])),
            tuple(sorted({c.demo for c in checks if c.violations.violated})),
            _total(c.violations for c in checks),
        )
        for (a1, a2, relation), folds in sorted(learned.items())
    )
    ssttcs = tuple(
        SsttcSummary(
            *key,
            len(folds),
            _sum(g.calibration for g in by_ssttc.get(key, [])),
            _sum(g.component for g in by_ssttc.get(key, [])),
        )
        for key, folds in sorted(learned_ssttcs.items())
    )
    return Summary(
        folds,
        _total(f.violations for f in folds),
        _sum(f.calibration for f in folds),
        _sum(f.component for f in folds),
        sttcs,
        ssttcs,
    )


@dataclass(frozen=True, slots=True)
class CurvePoint:
    """The folds learned from one share of their training demonstrations."""

    fraction: float
    summary: Summary


@dataclass(frozen=True, slots=True)
class Validation:
    """A whole validation: the folds and the learning curve.

    Attributes:
        folds: Per fold, its held-out demonstrations.
        groups: demonstration -> its group.
        curve: One point per share of the training demonstrations, ascending; the last
            is all of them (share 1).
    """

    folds: tuple[tuple[str, ...], ...]
    groups: Mapping[str, str]
    curve: tuple[CurvePoint, ...] = field(default=())

    @property
    def final(self) -> Summary:
        """The summary of the models learned from all the other folds."""
        return self.curve[-1].summary
