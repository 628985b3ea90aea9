"""The ground truth of a synthetic task, derived from its spec and executions.

:func:`task_truth` finds what :class:`~pipeline.model.evaluation.truth.Truth` holds
(read its docstring for the parts): the specified relations from the spec; the entailed
ones from each execution's temporal network, forced clear of the equality margin and
the label noise; the ambiguous ones and the identifiable share from a sample of noisy
demonstrations, counted crisply as the baseline counts; the subtasks and their
precedences from the true relations.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import combinations
from typing import Final

import numpy as np
from numpy.typing import NDArray

from pipeline.defaults import DEFAULT_EPSILON
from pipeline.errors import SpecError
from pipeline.model.constraints.baseline import relation_counts
from pipeline.model.constraints.subtasks import find_partition, subtask_precedences
from pipeline.model.differences import keypoint_differences
from pipeline.model.evaluation.truth import (
    COMMON,
    IDENTIFIABLE,
    Ambiguous,
    Truth,
    TruthConstraint,
    TruthParameters,
    normalise,
)
from pipeline.model.occurrences import occurrence_ids
from pipeline.model.planning.stn import PointIndex, TemporalNetwork
from pipeline.model.relations.allen import (
    KEYPOINTS,
    RELATIONS,
    PointRelation,
    Relation,
    point_conditions,
)
from pipeline.model.synthesis.executions import Demonstration, Execution, execution_network
from pipeline.model.synthesis.taskspec import TaskSpec
from pipeline.model.timebase import NS_PER_S

__all__ = ["task_truth"]

_TOL: Final = 1e-9


def _forced_sign(lo: float, hi: float, margin: float, slack: float) -> PointRelation | None:
    """The point relation a keypoint difference in [lo, hi] shows in every labelled demo.

    A learner sees a difference through the equality margin and the label noise: it is
    "before" everywhere only if it stays below -(margin + slack), "equals" only if it
    stays within margin - slack of zero; anything else can be seen two ways.
    """
    if hi < -(margin + slack) - _TOL:
        return "before"
    if lo > margin + slack + _TOL:
        return "after"
    if lo >= -(margin - slack) - _TOL and hi <= margin - slack + _TOL:
        return "equals"
    return None


def _forced_relation(
    network: TemporalNetwork,
    index: PointIndex,
    pair: tuple[str, str],
    clearance: tuple[float, float],
) -> Relation | None:
    """The relation of ``pair`` if the network forces all four keypoint orders.

    ``clearance`` is (equality margin, label noise slack), see :func:`_forced_sign`.
    """
    signs: dict[str, PointRelation] = {}
    for key in KEYPOINTS:
        x, y = index.keypoints(*pair, key)
        sign = _forced_sign(*network.bounds_of(y, x), *clearance)  # bounds of t_x - t_y
        if sign is None:
            return None
        signs[key] = sign
    return next((r for r in RELATIONS if point_conditions(r) == signs), None)


def _entailed(
    spec: TaskSpec, executions: Sequence[Execution], margin: float
) -> dict[tuple[str, str], Relation]:
    index = PointIndex(spec.action_ids, spec.subtasks)
    # Jitter is truncated at 2 std on each keypoint, rounding moves each by < 1/2 frame.
    slack = 4 * spec.jitter + 1 / spec.fps
    pairs = list(combinations(sorted(spec.action_ids), 2))
    common: dict[tuple[str, str], Relation] | None = None
    for execution in executions:
        network = execution_network(spec, execution)
        forced: dict[tuple[str, str], Relation] = {}
        for a1, a2 in pairs if common is None else list(common):
            relation = _forced_relation(network, index, (a1, a2), (margin, slack))
            if relation is not None and (common is None or common[(a1, a2)] == relation):
                forced[(a1, a2)] = relation
        common = forced
    return common or {}


def _specified(spec: TaskSpec) -> dict[tuple[str, str], Relation]:
    stated = {normalise(c.a1, c.relation, c.a2) for c in spec.constraints}
    # A mode constraint that every mode states holds in every execution as well.
    per_mode = [{normalise(c.a1, c.relation, c.a2) for c in m.constraints} for m in spec.modes]
    if per_mode:
        stated |= set.intersection(*per_mode)
    return {(a1, a2): r for a1, r, a2 in stated}


def _observed(
    spec: TaskSpec, sample: Sequence[Demonstration], eps: float
) -> dict[tuple[str, str], NDArray[np.int64]]:
    """(a1, a2) -> how many of its sampled observation pairs show each crisp relation.

    Every observation pair counts, as it does for a learner: both hands' copies of a
    bimanual action, and both halves of a segment that the annotator split. Pairs that
    no relation fits (an interval of at most ``2 * eps``) are left out, as the symbolic
    baseline leaves them out. The labels of a repeated action are numbered as a
    learner numbers them (:func:`~pipeline.model.occurrences.occurrence_ids`), so a
    missed or split occurrence moves the numbers as it does for the learner; a number
    beyond the spec's occurrences (a split last one) is no action of the truth.
    """
    observations = [o for demo in sample for o in demo.observations]
    demos = [o.demo_id for o in observations]
    repeated = {a.label for a in spec.actions if a.occurrence is not None}
    actions = occurrence_ids(
        demos,
        [o.hand for o in observations],
        [o.action for o in observations],
        [o.start_ns for o in observations],
        [o.end_ns for o in observations],
        repeated=repeated,
    )
    known = set(spec.action_ids)
    keep = [i for i, a in enumerate(actions) if a in known]
    differences = keypoint_differences(
        [demos[i] for i in keep],
        [actions[i] for i in keep],
        np.array([observations[i].start_ns / NS_PER_S for i in keep]),
        np.array([observations[i].end_ns / NS_PER_S for i in keep]),
    )
    return {pair: relation_counts(samples, eps) for pair, samples in differences.items()}


def _share(counts: NDArray[np.int64] | None, relation: Relation) -> float:
    if counts is None or not counts.sum():
        return 0.0
    return round(float(counts[RELATIONS.index(relation)] / counts.sum()), 6)


def _subtasks(
    spec: TaskSpec,
    sttcs: Sequence[TruthConstraint],
    observed: dict[tuple[str, str], NDArray[np.int64]],
    identifiable: float,
) -> tuple[tuple[tuple[str, ...], ...], tuple[str, ...]]:
    """The subtasks a learner can find, and their names.

    They are tied as :func:`~pipeline.model.constraints.subtasks.find_partition` ties them: by the
    required relations other than before/after, and by the pairs that are not ordered
    apart in at least ``identifiable`` of the sampled observation pairs. Without
    annotation noise they must be the spec's subtasks; with it, the noise may hide what
    ties a subtask together, and each part found must lie within one of the spec's
    subtasks (named after it, numbered when it falls apart).

    Raises:
        SpecError: A subtask is not learnable as the spec declares it.
    """
    linked = [pair for pair, counts in observed.items() if _together(counts) >= identifiable]
    found = find_partition(spec.action_ids, [(c.a1, c.relation, c.a2) for c in sttcs], linked)
    declared = {a: name for name in spec.subtasks for a in spec.members(name)}
    parts: dict[str, list[tuple[str, ...]]] = {name: [] for name in spec.subtasks}
    for part in found.subtasks:
        owners = sorted({declared[a] for a in part})
        if len(owners) > 1:
            msg = (
                f"subtasks {', '.join(map(repr, owners))} are tied together by relations "
                f"other than before/after: {', '.join(part)} form one component"
            )
            raise SpecError(msg)
        parts[owners[0]].append(tuple(a for a in spec.members(owners[0]) if a in part))
    subtasks: list[tuple[str, ...]] = []
    names: list[str] = []
    for name, pieces in parts.items():
        if len(pieces) > 1 and not spec.annotation.active:
            msg = (
                f"subtask {name!r} is not one component of the true relations other than "
                f"before/after: it falls apart into {' | '.join(map(', '.join, pieces))}"
            )
            raise SpecError(msg)
        pieces.sort(key=lambda piece: spec.members(name).index(piece[0]))
        subtasks += pieces
        names += (
            [name] if len(pieces) == 1 else [f"{name} ({k})" for k in range(1, len(pieces) + 1)]
        )
    return tuple(subtasks), tuple(names)


_SEPARATING: Final = [RELATIONS.index(r) for r in ("before", "after")]


def _together(counts: NDArray[np.int64]) -> float:
    """The share of observation pairs not ordered apart (0 when there are none)."""
    total = counts.sum()
    return float(1.0 - counts[_SEPARATING].sum() / total) if total else 0.0


def _optional_links(
    subtasks: Sequence[Sequence[str]],
    observed: dict[tuple[str, str], NDArray[np.int64]],
    threshold: float,
) -> tuple[tuple[str, str], ...]:
    """Pairs of two subtasks that are not ordered apart in ``threshold`` of the sample.

    Below ``identifiable`` (or they would tie one subtask), so a learner need not join
    their subtasks; at ``threshold`` or more, one that does is not wrong either, as an
    STTC on an ambiguous pair is not.
    """
    part = {a: i for i, subtask in enumerate(subtasks) for a in subtask}
    return tuple(
        (a1, a2)
        for (a1, a2), counts in sorted(observed.items())
        if part[a1] != part[a2] and _together(counts) >= threshold
    )


def task_truth(  # noqa: PLR0913 - the three thresholds, by keyword
    spec: TaskSpec,
    executions: Sequence[Execution],
    sample: Sequence[Demonstration],
    *,
    epsilon: float = DEFAULT_EPSILON,
    threshold: float = COMMON,
    identifiable: float = IDENTIFIABLE,
) -> Truth:
    """Compute the ground truth of ``spec`` from its executions and a sample of demos.

    ``sample`` carries the spec's label noise; a true relation that holds in fewer than
    ``identifiable`` of its sampled observation pairs is ambiguous (``hidden``), not
    required. Without a sample every true relation is required and none is ambiguous.

    Raises:
        SpecError: A subtask of the spec is not one connected component under the true
            relations other than before/after (its actions would not be learnable as
            one subtask), or two subtasks are joined by such a relation.
    """
    specified = _specified(spec)
    entailed = {
        p: r for p, r in _entailed(spec, executions, epsilon).items() if p not in specified
    }
    true = [TruthConstraint(a1, r, a2, "specified") for (a1, a2), r in specified.items()]
    true += [TruthConstraint(a1, r, a2, "entailed") for (a1, a2), r in entailed.items()]
    true.sort(key=lambda c: (c.a1, c.a2))
    observed = _observed(spec, sample, epsilon) if sample else {}
    hidden = [
        Ambiguous(c.a1, c.relation, c.a2, share, "hidden")
        for c in true
        if sample and (share := _share(observed.get((c.a1, c.a2)), c.relation)) < identifiable
    ]
    true_pairs = specified.keys() | entailed.keys()
    common = []
    for (a1, a2), counts in sorted(observed.items()):
        if (a1, a2) in true_pairs or not counts.sum():
            continue
        relation = RELATIONS[int(np.argmax(counts))]
        if (share := _share(counts, relation)) >= threshold:
            common.append(Ambiguous(a1, relation, a2, share))
    ambiguous = sorted(hidden + common, key=lambda a: (a.a1, a.a2))
    hidden_pairs = {(a.a1, a.a2) for a in hidden}
    sttcs = tuple(c for c in true if (c.a1, c.a2) not in hidden_pairs)
    subtasks, names = _subtasks(spec, sttcs, observed, identifiable)
    optional = _optional_links(subtasks, observed, threshold)
    precedences = subtask_precedences(subtasks, [(c.a1, c.relation, c.a2) for c in sttcs])
    return Truth(
        task=spec.name,
        actions=tuple(sorted(spec.action_ids)),
        sttcs=sttcs,
        ambiguous=tuple(ambiguous),
        subtasks=subtasks,
        subtask_names=names,
        subtask_precedences=precedences,
        optional_links=optional,
        parameters=TruthParameters(
            epsilon,
            threshold,
            identifiable,
            len(sample),
            {"jitter": spec.jitter, "fps": spec.fps, **spec.annotation.as_dict()},
        ),
    )
