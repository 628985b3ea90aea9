"""Validation without a ground truth: a model's checks on demonstrations it has not seen.

``ttm-pipe validate`` asks how well a model learned on some demonstrations describes
the others.

The demonstrations are split into k folds (:func:`assign_folds`), by demonstration or
by group (all demonstrations of one subject, say: :func:`groups_of`), so that no group
is on both sides. A model is learned on the other folds; each held-out demonstration is
then checked against it:

- **STTCs** (:func:`check_relations`): each observation pair of a1 and a2 is classified
  crisply with the model's equality margin, by
  :func:`~pipeline.model.constraints.inference.relation_counts` (the rule of the symbolic baseline
  and of the truth); a pair that keeps the relation is kept, one of another relation
  violates it, and one that fits no relation under the margin (an interval no longer
  than twice the margin) is left out, as the baseline leaves it out. An STTC whose two
  actions do not both occur in a held-out demonstration is not checked there: it is
  neither kept nor violated.
- **SSTTCs** (:func:`check_gaussians`): the share of the held-out differences within one
  and within two standard deviations of its mean (a calibrated Gaussian gives 68.3 % and
  95.4 %). An SSTTC is one component of a GMM, so differences that belong to another
  component (another way of doing the task) fall outside it however well it is fitted:
  the shares are also given over the held-out differences the training GMM assigns to
  that component (the one :func:`~pipeline.model.constraints.inference.select_component` chose).

:func:`summarise` adds the checks up over demonstrations, folds, STTCs and SSTTCs: a
rate is violated observation pairs over checked ones, a share differences within over
differences, each summed before dividing. The learning curve repeats the folds with a
share of each fold's training demonstrations (:func:`training_subset`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Final

import numpy as np
from numpy.typing import NDArray

from pipeline.defaults import DEFAULT_FOLDS
from pipeline.model.apkm import APKM, mirror_samples
from pipeline.model.constraints.baseline import relation_counts
from pipeline.model.constraints.inference import select_component
from pipeline.model.constraints.task import SSTTC, TaskConstraints
from pipeline.model.mixture import Mixture
from pipeline.model.relations.allen import (
    KEYPOINTS,
    KEYPOINTS_BY_NAME,
    RELATIONS,
    Keypoints,
    Relation,
    converse,
    point_conditions,
)

__all__ = [
    "DEFAULT_FOLDS",
    "DEFAULT_FRACTIONS",
    "ONE_STD",
    "TWO_STD",
    "Calibration",
    "CurvePoint",
    "FoldResult",
    "FoldSummary",
    "GaussianCheck",
    "RelationCheck",
    "SsttcSummary",
    "SttcSummary",
    "Summary",
    "Validation",
    "Violations",
    "assign_folds",
    "check_gaussians",
    "check_model",
    "check_relations",
    "groups_of",
    "summarise",
    "training_subset",
]

DEFAULT_FRACTIONS: Final = (0.25, 0.5, 0.75, 1.0)
"""Shares of each fold's training demonstrations of the learning curve."""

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


def groups_of(demos: Iterable[str], pattern: str | None) -> dict[str, str]:
    """The group of each demonstration: by ``pattern``, else the demonstration itself.

    ``pattern`` is searched in each id; its group named ``group`` gives the group, else
    its first group, else the whole match.

    >>> groups_of(["s1_a", "s1_b", "s2_a"], "^(s[0-9]+)_")
    {'s1_a': 's1', 's1_b': 's1', 's2_a': 's2'}
    >>> groups_of(["x"], None)
    {'x': 'x'}

    Raises:
        ValueError: ``pattern`` is no regular expression, or a demonstration does not
            match it (the message names the first, in sorted order).
    """
    ordered = sorted(set(demos))
    if pattern is None:
        return {d: d for d in ordered}
    try:
        compiled = re.compile(pattern)
    except re.error as err:
        msg = f"not a regular expression: {err}"
        raise ValueError(msg) from err
    which: int | str = "group" if "group" in compiled.groupindex else (1 if compiled.groups else 0)
    found = {}
    for demo in ordered:
        match = compiled.search(demo)
        group = match.group(which) if match is not None else None
        if group is None:  # no match, or the group took no part in it
            msg = f"demonstration {demo!r} does not match it"
            raise ValueError(msg)
        found[demo] = group
    return found


def assign_folds(groups: Mapping[str, str], folds: int) -> tuple[tuple[str, ...], ...]:
    """Split the demonstrations into ``folds`` folds of whole groups, as even as can be.

    Groups go, largest first (ties by name), to the fold with the fewest
    demonstrations so far (ties: the first fold); with one demonstration per group that
    deals the sorted demonstrations out in turn. Deterministic: the same groups give the
    same folds.

    Args:
        groups: demonstration -> its group (:func:`groups_of`).
        folds: At least 2, at most the number of groups.

    Returns:
        Per fold, its demonstrations, sorted.

    >>> assign_folds({d: d for d in "abcde"}, 2)
    (('a', 'c', 'e'), ('b', 'd'))
    >>> assign_folds({"a": "x", "b": "x", "c": "y", "d": "z"}, 2)
    (('a', 'b'), ('c', 'd'))

    Raises:
        ValueError: ``folds`` is below 2 or above the number of groups.
    """
    members: dict[str, list[str]] = {}
    for demo, group in groups.items():
        members.setdefault(group, []).append(demo)
    if not 2 <= folds <= len(members):  # noqa: PLR2004 - a held-out fold and a training one
        msg = f"{folds} folds need 2 to {len(members)} (the groups there are)"
        raise ValueError(msg)
    split: list[list[str]] = [[] for _ in range(folds)]
    for group in sorted(members, key=lambda g: (-len(members[g]), g)):
        smallest = min(range(folds), key=lambda f: len(split[f]))
        split[smallest] += members[group]
    return tuple(tuple(sorted(f)) for f in split)


def training_subset(training: Sequence[str], fraction: float, fold: int) -> tuple[str, ...]:
    """The first ``ceil(fraction * n)`` of a fold's training demonstrations, drawn once.

    The order is a permutation drawn from the stream seeded by the fold's number, so
    the subsets of one fold are nested (a larger share adds demonstrations) and the same
    from run to run.

    >>> training_subset(["a", "b", "c", "d"], 1.0, 0)
    ('a', 'b', 'c', 'd')
    >>> set(training_subset("abcd", 0.5, 0)) <= set(training_subset("abcd", 0.75, 0))
    True

    Raises:
        ValueError: ``fraction`` is not in (0, 1].
    """
    if not 0.0 < fraction <= 1.0:
        msg = f"a share of the training demonstrations must be in (0, 1], got {fraction}"
        raise ValueError(msg)
    ordered = sorted(training)
    n = max(1, math.ceil(fraction * len(ordered) - 1e-9))  # 0.5 of 10 is 5, not 6
    order = np.random.default_rng([fold]).permutation(len(ordered))[:n]
    return tuple(sorted(ordered[i] for i in order))


def _samples(block: Block, a1: str, a2: str) -> dict[Keypoints, NDArray[np.float64]] | None:
    """The differences of (a1, a2) in that order, ``None`` if they do not co-occur."""
    rows = block.get((a1, a2) if a1 < a2 else (a2, a1))
    if rows is None or rows.shape[1] == 0:
        return None
    samples = dict(zip(KEYPOINTS, rows, strict=True))
    return samples if a1 < a2 else mirror_samples(samples)


def _ordered(a1: str, relation: Relation, a2: str) -> tuple[str, Relation, str]:
    """``a1 relation a2`` read from the lesser action."""
    return (a1, relation, a2) if a1 < a2 else (a2, converse(relation), a1)


def check_relations(
    sttcs: Iterable[tuple[str, Relation, str]], block: Block, epsilon: float, demo: str = ""
) -> list[RelationCheck]:
    """Check each STTC ``(a1, relation, a2)`` on the observation pairs of one demonstration.

    Each pair is classified by :func:`~pipeline.model.constraints.inference.relation_counts` with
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
        a1, relation, a2 = _ordered(*sttc)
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

    The margin is the model's own (``model.parameters["epsilon"]``).
    """
    epsilon = float(model.parameters["epsilon"])
    sttcs = [(c.a1, c.relation, c.a2) for c in model.sttcs]
    return (
        check_relations(sttcs, block, epsilon, demo),
        check_gaussians(model.ssttcs, apkm, block, epsilon, demo),
    )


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
        sttcs = tuple(_ordered(c.a1, c.relation, c.a2) for c in model.sttcs)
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
