"""Inferring symbolic and subsymbolic temporal task constraints from an APKM.

The paper's sections "Inferring Symbolic Temporal Task Constraints" and "Inferring
Subsymbolic Temporal Task Constraints", with docs/design.md ("Infer", "Baseline") fixing
what the paper leaves to its earlier work:

1. **Degrees** of every co-occurring action pair to the 13 Allen relations: fuzzy ones
   from the GMMs (:func:`pipeline.model.relations.fuzzy.allen_degrees`), or, for the
   pure-symbolic baseline, the relative frequency of each crisp relation over the
   observation pairs (:func:`pipeline.model.constraints.baseline.symbolic_degrees`).
2. **STTCs** (:func:`assign_sttcs`): each pair's best relation is a candidate when its
   degree reaches ``tau``; candidates are taken greedily by falling degree, and one that
   would make the network of chosen relations path-inconsistent under Allen's
   composition table is dropped. The chosen relations are atomic and every other pair is
   unconstrained; such networks lie in the ORD-Horn class, where path consistency
   decides consistency (Nebel & Bürckert 1995), so the result is realisable.
3. **Subtasks** (:func:`find_subtasks`): connected components under the STTCs other
   than before/after, and the precedences the before-STTCs give between them.
4. **SSTTCs** (:func:`find_ssttcs`): for each necessary condition of an STTC, the
   heaviest GMM component whose mean has the sign the condition asks for.
"""

from __future__ import annotations

import dataclasses
import operator
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, Final

import numpy as np

from pipeline.defaults import DEFAULT_TAU
from pipeline.model.apkm import APKM
from pipeline.model.constraints.baseline import symbolic_degrees
from pipeline.model.constraints.subtasks import (
    SEPARATING,
    Partition,
    find_partition,
    non_separating,
)
from pipeline.model.constraints.task import (
    SSTTC,
    STTC,
    Dropped,
    InferParameters,
    Method,
    PairDegrees,
    TaskConstraints,
    check_fraction,
    check_method,
)
from pipeline.model.mixture import Mixture
from pipeline.model.relations.allen import (
    KEYPOINT_NAMES,
    RELATIONS,
    PointRelation,
    Relation,
    check_epsilon,
    mask,
    necessary_conditions,
    point_conditions,
)
from pipeline.model.relations.fuzzy import DEFAULT_EPSILON, allen_degrees_of
from pipeline.model.relations.network import Network

__all__ = [
    "DEFAULT_TAU",
    "SEPARATING",
    "Assign",
    "GreedyAssigner",
    "assign_sttcs",
    "find_ssttcs",
    "find_subtasks",
    "infer_constraints",
    "pair_degrees",
    "select_component",
    "symbolic_constraints",
]


def pair_degrees(
    apkm: APKM, epsilon: float = DEFAULT_EPSILON, method: Method = "apkm"
) -> tuple[PairDegrees, ...]:
    """Return the degrees of every co-occurring pair (a1 < a2), sorted by (a1, a2).

    Raises:
        ValueError: ``method`` is unknown or ``epsilon`` is negative.
    """
    check_epsilon(epsilon)
    check_method(method)
    pairs = sorted(apkm.pairs)
    if method == "apkm":
        resolution = apkm.parameters.resolution
        rows = allen_degrees_of([apkm.pairs[p] for p in pairs], epsilon, resolution)
        return tuple(
            PairDegrees(a1, a2, dict(zip(RELATIONS, row.tolist(), strict=True)))
            for (a1, a2), row in zip(pairs, rows, strict=True)
        )
    return tuple(
        PairDegrees(a1, a2, symbolic_degrees(apkm.pairs[a1, a2], epsilon)) for a1, a2 in pairs
    )


_ALL: Final = operator.itemgetter(*RELATIONS)  # the degrees of all 13, in RELATIONS order


def _degrees_in_order(degrees: Mapping[Relation, float]) -> tuple[float, ...] | list[float]:
    """The degree of each relation in RELATIONS order, 0 for one not given.

    A tuple when all 13 are given (the learner's case, read by one ``itemgetter``), a
    list otherwise.
    """
    if len(degrees) == len(RELATIONS):
        try:
            found: tuple[float, ...] = _ALL(degrees)
        except KeyError:  # 13 keys, but not the 13 relations
            pass
        else:
            return found
    return [degrees.get(r, 0.0) for r in RELATIONS]


def _candidates(degrees: Sequence[PairDegrees], tau: float) -> list[STTC]:
    seen: set[frozenset[str]] = set()
    candidates = []
    for pd in degrees:
        key = frozenset((pd.a1, pd.a2))
        if pd.a1 == pd.a2 or key in seen:
            msg = f"degrees need distinct pairs of distinct actions, got {pd.a1!r}, {pd.a2!r}"
            raise ValueError(msg)
        seen.add(key)
        given = pd.degrees
        # This runs for every pair at every step of a learning scenario: the bounds are
        # checked in C (min, max, and a sum that a NaN turns into NaN), and a relation is
        # looked at one by one only to name the one that is out of range.
        values = _degrees_in_order(given)
        # All 13 given: the tuple holds every value and is the faster to walk.
        held = values if isinstance(values, tuple) else given.values()
        if given and not (min(held) >= 0.0 and max(held) <= 1.0 and sum(held) >= 0.0):
            for r, d in given.items():
                check_fraction(f"degree of {pd.a1} {r} {pd.a2}", d)
        degree = float(max(values))
        if degree >= tau and degree > 0.0:  # a pair without evidence proposes nothing
            # index finds the first of equal degrees: ties go to the earlier of RELATIONS.
            best = RELATIONS[values.index(degree)]
            candidates.append(STTC(pd.a1, best, pd.a2, degree))
    candidates.sort(key=lambda c: (-c.degree, c.a1, c.a2, c.relation))
    return candidates


def assign_sttcs(
    degrees: Sequence[PairDegrees], tau: float = DEFAULT_TAU
) -> tuple[tuple[STTC, ...], tuple[Dropped, ...]]:
    """Choose a contradiction-free set of STTCs greedily by degree (docs/design.md, "STTCs").

    Each pair's best relation (the first in ``RELATIONS`` order among equal degrees) is a
    candidate when its degree is positive and at least ``tau``. Candidates are taken by
    falling degree, ties by (a1, a2, relation); one is kept if the chosen ones plus it
    stay path-consistent, all other pairs unconstrained, and dropped otherwise, with
    the chosen STTCs whose propagation emptied a relation set.

    Args:
        degrees: One entry per unordered action pair, degrees in [0, 1].
        tau: Threshold in [0, 1].

    Returns:
        The chosen STTCs in the order chosen, and the dropped candidates.

    >>> pd = [
    ...     PairDegrees("a", "b", {"before": 0.9}),
    ...     PairDegrees("b", "c", {"before": 0.8}),
    ...     PairDegrees("a", "c", {"after": 0.7}),
    ... ]
    >>> chosen, dropped = assign_sttcs(pd, tau=0.5)
    >>> [(c.a1, c.relation, c.a2) for c in chosen]
    [('a', 'before', 'b'), ('b', 'before', 'c')]
    >>> [(c.a1, c.relation, c.a2) for c in dropped[0].conflicts_with]
    [('a', 'before', 'b'), ('b', 'before', 'c')]

    Raises:
        ValueError: ``tau`` or a degree is outside [0, 1], or a pair is repeated.
    """
    return GreedyAssigner().assign(degrees, tau)


# How the greedy assignment treated one candidate: kept (its journal of changed cells),
# or dropped (the positions, among the candidates, of the chosen ones it conflicts with).
_Kept = list[Any]
_Conflict = tuple[int, ...]


class GreedyAssigner:
    """:func:`assign_sttcs` for a series of calls whose candidates change little.

    The greedy choice among the first j candidates depends only on those j (their
    pairs and relations, in order), not on their degrees. A learner calls it after every
    demonstration, and the candidates of one step mostly repeat the last step's: half
    of them, in the motor benchmark's learning scenarios, lead the list in the same
    order. So the assigner keeps its network and, per candidate, what it changed; a
    call undoes the candidates past the part it shares with the last call's and goes on
    from there. The result is exactly that of a fresh :func:`assign_sttcs`.
    """

    def __init__(self) -> None:
        """Start with no candidate taken."""
        self._network: Network | None = None
        self._keys: list[tuple[str, str, Relation]] = []
        self._outcomes: list[_Kept | _Conflict] = []

    def assign(
        self, degrees: Sequence[PairDegrees], tau: float = DEFAULT_TAU
    ) -> tuple[tuple[STTC, ...], tuple[Dropped, ...]]:
        """The STTCs :func:`assign_sttcs` chooses for ``degrees``, and the dropped ones.

        Raises:
            ValueError: ``tau`` or a degree is outside [0, 1], or a pair is repeated.
        """
        check_fraction("tau", tau)
        candidates = _candidates(degrees, tau)
        nodes = tuple(sorted({a for pd in degrees for a in (pd.a1, pd.a2)}))
        network = self._network
        if network is None or network.nodes != nodes:
            network = self._network = Network(nodes)
            self._keys, self._outcomes = [], []
        keys = [(c.a1, c.a2, c.relation) for c in candidates]
        shared = 0
        for old, new in zip(self._keys, keys, strict=False):
            if old != new:
                break
            shared += 1
        for outcome in reversed(self._outcomes[shared:]):
            if isinstance(outcome, list):
                network.undo(outcome)
        del self._keys[shared:], self._outcomes[shared:]
        chosen = [i for i, o in enumerate(self._outcomes) if isinstance(o, list)]
        for position in range(shared, len(candidates)):
            candidate = candidates[position]
            journal: _Kept = []
            tag = len(chosen)  # the tag it gets if kept; the chosen ones have 0 .. tag - 1
            conflict = network.constrain(
                candidate.a1, candidate.a2, mask([candidate.relation]), tag, journal
            )
            self._keys.append(keys[position])
            if conflict is None:
                self._outcomes.append(journal)
                chosen.append(position)
                continue
            # Never empty: one atomic relation alone is satisfiable, so an emptied edge
            # always owes something to a chosen STTC (the property tests hold this).
            self._outcomes.append(tuple(chosen[i] for i in sorted(conflict - {tag})))
        dropped = [
            Dropped(candidates[i], tuple(candidates[c] for c in o))
            for i, o in enumerate(self._outcomes)
            if isinstance(o, tuple)
        ]
        return tuple(candidates[i] for i in chosen), tuple(dropped)


def find_subtasks(
    actions: Iterable[str],
    sttcs: Iterable[STTC],
    degrees: Iterable[PairDegrees] = (),
    tau: float = DEFAULT_TAU,
) -> Partition:
    """Return the subtasks and their precedences (step 4; :mod:`.subtasks`).

    Components of the actions under the STTCs other than before/after and under the
    pairs of ``degrees`` that are not ordered apart with a degree of at least ``tau``;
    components ordered both ways by the before-STTCs are merged.

    >>> sttcs = [STTC("a", "during", "b", 1.0), STTC("b", "before", "c", 1.0)]
    >>> p = find_subtasks(["a", "b", "c", "d"], sttcs)
    >>> p.subtasks, p.precedences
    ((('a', 'b'), ('c',), ('d',)), ((0, 1),))
    """
    linked = non_separating(((d.a1, d.a2, d.degrees) for d in degrees), tau)
    return find_partition(actions, [(c.a1, c.relation, c.a2) for c in sttcs], linked)


def select_component(m: Mixture, condition: PointRelation, eps: float) -> int | None:
    """Return the index of the heaviest component whose mean fits ``condition``.

    ``before``: mean < -eps; ``after``: mean > eps; ``equals``: |mean| <= eps (seconds).
    Among equal weights the first (smallest mean) wins; ``None`` if none fits.

    >>> m = Mixture(np.array([0.3, 0.2, 0.5]), np.array([-0.5, 0.0, 0.7]), np.ones(3), 9)
    >>> select_component(m, "before", 0.1), select_component(m, "after", 0.1)
    (0, 2)
    >>> select_component(m, "after", 1.0) is None
    True
    """
    if condition == "before":
        fits = m.means < -eps
    elif condition == "after":
        fits = m.means > eps
    else:
        fits = np.abs(m.means) <= eps
    if not np.any(fits):
        return None
    return int(np.argmax(np.where(fits, m.weights, -np.inf)))


def find_ssttcs(
    apkm: APKM, sttcs: Iterable[STTC], epsilon: float = DEFAULT_EPSILON
) -> tuple[SSTTC, ...]:
    """Return the SSTTCs of the STTCs (paper, "Inferring Subsymbolic Temporal Task ...").

    For ``a1 R a2`` and each keypoints k in ``necessary_conditions(R)``: the component
    :func:`select_component` picks for ``point_conditions(R)[k]`` from the GMM of k of
    (a1, a2), mirrored if needed. Signs follow the keypoint definitions: for "hold cup
    contains pour milk", start-start is s_hold - s_pour < 0 (the paper's showcase words
    its during example the other way round; its definitions stand here).
    """
    found = []
    for c in sttcs:
        pair = apkm.pair(c.a1, c.a2)
        if pair is None:
            continue
        conditions = point_conditions(c.relation)
        for k in necessary_conditions(c.relation):
            m = pair.mixtures[k]
            i = select_component(m, conditions[k], epsilon)
            if i is not None:
                mean, std, weight = (float(a[i]) for a in (m.means, m.stds, m.weights))
                n = pair.n
                name = KEYPOINT_NAMES[k]
                found.append(SSTTC(c.a1, c.a2, c.relation, name, mean, std, weight, n))
    return tuple(found)


Assign = Callable[[Sequence[PairDegrees], float], tuple[tuple[STTC, ...], tuple[Dropped, ...]]]
"""Chooses the STTCs of the pairs' degrees: :func:`assign_sttcs`, or a :class:`GreedyAssigner`'s
``assign``, which reuses the last call's work."""


def symbolic_constraints(
    actions: Iterable[str],
    relations: tuple[PairDegrees, ...],
    parameters: InferParameters,
    assign: Assign = assign_sttcs,
) -> TaskConstraints:
    """The STTCs, subtasks and precedences of the degrees (steps 2-4), without SSTTCs.

    :func:`infer_constraints` adds the SSTTCs and the durations of its APKM; the learning
    scenarios, which score only these, call it alone at every step.
    """
    sttcs, dropped = assign(relations, parameters.tau)
    partition = find_subtasks(actions, sttcs, relations, parameters.tau)
    return TaskConstraints(
        actions=tuple(sorted(actions)),
        relations=relations,
        sttcs=sttcs,
        dropped=dropped,
        subtasks=partition.subtasks,
        subtask_precedences=partition.precedences,
        ssttcs=(),
        parameters=parameters,
        merged_subtasks=partition.merged,
    )


def infer_constraints(
    apkm: APKM,
    *,
    epsilon: float = DEFAULT_EPSILON,
    tau: float = DEFAULT_TAU,
    method: Method = "apkm",
) -> TaskConstraints:
    """Infer the temporal task model of an APKM (steps 1-5 of docs/design.md, "Infer").

    Args:
        apkm: The fitted APKM.
        epsilon: Equality margin (s).
        tau: Candidate threshold on degrees, in [0, 1].
        method: ``"apkm"`` (fuzzy degrees from the GMMs) or ``"symbolic"`` (relative
            frequencies of crisp relations, the baseline). SSTTCs come from the GMMs
            either way.

    Raises:
        ValueError: ``epsilon`` < 0, ``tau`` outside [0, 1], or an unknown method.
    """
    parameters = InferParameters(epsilon, tau, method, fit=apkm.parameters)
    relations = pair_degrees(apkm, epsilon, method)
    found = symbolic_constraints(apkm.actions, relations, parameters)
    return dataclasses.replace(
        found,
        ssttcs=find_ssttcs(apkm, found.sttcs, epsilon),
        durations=dict(sorted(apkm.durations.items())),
    )
