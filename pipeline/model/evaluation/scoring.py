"""Scoring learned constraints against a ground truth (docs/design.md, "Scoring").

STTCs are compared as normalised triples ``(a1, relation, a2)`` with ``a1 < a2``
(:func:`pipeline.model.evaluation.truth.normalise`):

* a **true positive** is a truth STTC inferred with the same relation;
* a **false positive** is an inferred STTC that is not a truth STTC: a wrong relation on
  a truth pair is a false positive *and* a false negative;
* a **false negative** is a truth STTC not inferred (with its relation);
* an inferred STTC on one of the truth's **ambiguous** pairs is neither: it is listed
  apart (``ambiguous_hits``) and left out of precision;
* an **entailed** false positive is one the truth implies by composition: path
  consistency over the truth's STTC network (13-bit relation masks, every other pair
  unconstrained) restricts its pair to exactly its relation. It still counts as a false
  positive in precision; it is listed apart because it is right, only not listed.

A **correct learning scenario** has the truth's subtask partition and subtask
precedences. Both are compared over the actions the truth knows, as sets of frozensets
of actions, so that subtask numbering does not matter.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import networkx as nx

from pipeline.model.constraints.subtasks import SEPARATING
from pipeline.model.constraints.task import TaskConstraints
from pipeline.model.evaluation.truth import Truth, normalise
from pipeline.model.relations.allen import Relation, converse, mask
from pipeline.model.relations.network import closure

__all__ = [
    "Score",
    "Triple",
    "Verdict",
    "closure_of",
    "score",
    "score_dict",
    "score_figures",
    "truth_closure",
    "truth_relation",
]

Triple = tuple[str, Relation, str]
"""An STTC as ``(a1, relation, a2)`` with ``a1 < a2``."""

Verdict = Literal["TP", "FP", "entailed FP", "ambiguous"]


@dataclass(frozen=True, slots=True)
class Score:
    """How a learned model compares with a truth; every list sorted by (a1, a2, relation).

    Attributes:
        true_positives: Truth STTCs inferred with their relation.
        false_positives: Inferred STTCs not in the truth (entailed ones included).
        false_negatives: Truth STTCs not inferred with their relation.
        ambiguous_hits: Inferred STTCs on the truth's ambiguous pairs (not scored).
        entailed_fps: The false positives the truth entails by composition.
        subtasks_correct: The inferred partition into subtasks is the truth's.
        precedences_correct: The inferred subtask precedences are the truth's.
    """

    true_positives: tuple[Triple, ...]
    false_positives: tuple[Triple, ...]
    false_negatives: tuple[Triple, ...]
    ambiguous_hits: tuple[Triple, ...]
    entailed_fps: tuple[Triple, ...]
    subtasks_correct: bool
    precedences_correct: bool

    @property
    def tp(self) -> int:
        """Number of true positives."""
        return len(self.true_positives)

    @property
    def fp(self) -> int:
        """Number of false positives."""
        return len(self.false_positives)

    @property
    def fn(self) -> int:
        """Number of false negatives."""
        return len(self.false_negatives)

    @property
    def precision(self) -> float:
        """TP / (TP + FP); 1.0 when nothing scored was inferred."""
        return self.tp / (self.tp + self.fp) if self.tp + self.fp else 1.0

    @property
    def recall(self) -> float:
        """TP / (TP + FN); 1.0 when the truth has no STTC."""
        return self.tp / (self.tp + self.fn) if self.tp + self.fn else 1.0

    @property
    def correct_scenario(self) -> bool:
        """docs/design.md, "Correct learning scenario": subtasks and precedences right."""
        return self.subtasks_correct and self.precedences_correct

    def verdict(self, a1: str, relation: Relation, a2: str) -> Verdict | None:
        """Return how an inferred STTC was scored (either order), ``None`` if not inferred.

        >>> s = Score((("a", "before", "b"),), (), (), (), (), True, True)
        >>> s.verdict("b", "after", "a"), s.verdict("a", "meets", "b")
        ('TP', None)
        """
        triple = normalise(a1, relation, a2)
        if triple in self.true_positives:
            return "TP"
        if triple in self.entailed_fps:
            return "entailed FP"
        if triple in self.false_positives:
            return "FP"
        if triple in self.ambiguous_hits:
            return "ambiguous"
        return None


def _sorted(triples: Iterable[Triple]) -> tuple[Triple, ...]:
    return tuple(sorted(set(triples), key=lambda t: (t[0], t[2], t[1])))


def truth_closure(
    actions: Sequence[str], constraints: Iterable[Triple]
) -> dict[tuple[str, str], int]:
    """Return the path-consistent relation masks of a truth's STTCs (:func:`closure`).

    The network has a node per action; ``constraints`` fix single relations, every other
    pair starts unconstrained. A single relation left in a pair's mask is entailed,
    which is what scoring needs.

    Returns:
        (a1, a2) with a1 < a2 -> mask of the relations a1 can have to a2.

    Raises:
        InfeasibleError: The constraints contradict each other (a pair's mask empties).
    """
    return closure(actions, constraints, name="the truth's STTCs")


def closure_of(truth: Truth) -> dict[tuple[str, str], int]:
    """The :func:`truth_closure` of a truth's STTCs (what :func:`score` compares with).

    Raises:
        InfeasibleError: The truth's STTCs contradict each other.
    """
    return truth_closure(truth.actions, [normalise(c.a1, c.relation, c.a2) for c in truth.sttcs])


def _transitive(pairs: set[tuple[int, int]]) -> set[tuple[int, int]]:
    closed = set(pairs)
    while True:
        more = {(a, d) for a, b in closed for c, d in closed if b == c} - closed
        if not more:
            return closed
        closed |= more


def _components(
    actions: Iterable[str], blocks: Iterable[Iterable[str]], links: Iterable[tuple[str, str]]
) -> dict[str, int]:
    """Action -> number of its block once ``links`` have joined blocks."""
    graph: nx.Graph[str] = nx.Graph()
    graph.add_nodes_from(actions)
    for block in map(list, blocks):
        graph.add_edges_from((block[0], other) for other in block[1:])
    graph.add_edges_from(links)
    parts = sorted(sorted(c) for c in nx.connected_components(graph))
    return {a: i for i, part in enumerate(parts) for a in part}


def _structure(model: TaskConstraints, truth: Truth) -> tuple[bool, bool]:
    """Whether the subtask partition and the subtask precedences are right.

    Both over the actions the truth knows (each inferred subtask cut down to them). The
    partition is right when it joins every truth subtask and, beyond that, only
    subtasks that the truth's optional links allow to be joined (with none, it is the
    truth's partition). Precedences are compared action by action, for actions the
    learned partition puts in different subtasks, after transitive closure on both
    sides: "S1 before S2 before S3" is the same order whether or not "S1 before S3" is
    stated too. Every order of the truth must be learned; a learned one must be the
    truth's, or come from an ambiguous before-relation (one the data shows in most but
    not all demonstrations, or a true one the label noise hides).
    """
    known = sorted(truth.actions)
    learned = _components(
        known, ([a for a in s if a in truth.actions] for s in model.subtasks), ()
    )
    required = _components(known, truth.subtasks, ())
    allowed = _components(known, truth.subtasks, truth.optional_links)
    together = {(a, b) for a in known for b in known if learned[a] == learned[b]}
    subtasks_correct = all(
        (required[a] != required[b] or (a, b) in together)
        and ((a, b) not in together or allowed[a] == allowed[b])
        for a in known
        for b in known
    )
    index = [[a for a in s if a in truth.actions] for s in model.subtasks]
    learned_order = _transitive(
        {(learned[index[i][0]], learned[index[j][0]]) for i, j in model.subtask_precedences
         if index[i] and index[j]}
    )  # fmt: skip
    true_order = _transitive(set(truth.subtask_precedences))
    block = {a: i for i, s in enumerate(truth.subtasks) for a in s}
    loose = set(truth.subtask_precedences)
    for pair in truth.ambiguous:
        if pair.relation in SEPARATING and pair.a1 in block and pair.a2 in block:
            first, then = (pair.a1, pair.a2) if pair.relation == "before" else (pair.a2, pair.a1)
            if block[first] != block[then]:
                loose.add((block[first], block[then]))
    loose_order = _transitive(loose)
    precedences_correct = True
    for a in known:
        for b in known:
            if (a, b) in together or a not in block or b not in block:
                continue
            says = (learned[a], learned[b]) in learned_order
            must = (block[a], block[b]) in true_order
            may = (block[a], block[b]) in loose_order
            if (must and not says) or (says and not may):
                precedences_correct = False
    return subtasks_correct, precedences_correct


def score(
    model: TaskConstraints, truth: Truth, *, closure: Mapping[tuple[str, str], int] | None = None
) -> Score:
    """Score the STTCs, subtasks and subtask precedences of ``model`` against ``truth``.

    Subtasks are compared over the actions the truth knows (``truth.actions``): each
    inferred subtask is cut down to them and empty ones are left out. Precedences are
    compared as relations between those action sets, after transitive closure on both
    sides: "S1 before S2 before S3" is the same order whether or not "S1 before S3" is
    stated too (the truth of a synthetic task lists it, a hand-written truth may not).

    ``closure`` is the truth's :func:`closure_of`, for callers that score many models
    against one truth; it is computed when not given.

    Raises:
        InfeasibleError: The truth's STTCs contradict each other.
    """
    wanted = {(t[0], t[2]): t[1] for t in (normalise(c.a1, c.relation, c.a2) for c in truth.sttcs)}
    ambiguous = {
        (t[0], t[2]) for t in (normalise(a.a1, a.relation, a.a2) for a in truth.ambiguous)
    }
    inferred = {normalise(c.a1, c.relation, c.a2) for c in model.sttcs}
    tp = [t for t in inferred if wanted.get((t[0], t[2])) == t[1]]
    hits = [t for t in inferred if (t[0], t[2]) in ambiguous and (t[0], t[2]) not in wanted]
    fp = set(inferred) - set(tp) - set(hits)
    fn = [(a1, r, a2) for (a1, a2), r in wanted.items() if (a1, r, a2) not in inferred]
    if closure is None:
        closure = closure_of(truth)
    entailed = [t for t in fp if closure.get((t[0], t[2])) == mask([t[1]])]

    subtasks_correct, precedences_correct = _structure(model, truth)
    return Score(
        true_positives=_sorted(tp),
        false_positives=_sorted(fp),
        false_negatives=_sorted(fn),
        ambiguous_hits=_sorted(hits),
        entailed_fps=_sorted(entailed),
        subtasks_correct=subtasks_correct,
        precedences_correct=precedences_correct,
    )


def truth_relation(truth: Truth, a1: str, a2: str) -> str:
    """Return what the truth says of (a1, a2), read in that order ("" if nothing).

    >>> from pipeline.model.evaluation.truth import TruthConstraint
    >>> t = Truth(
    ...     "t", ("a", "b"), (TruthConstraint("a", "during", "b", "specified"),), (), (), (), ()
    ... )
    >>> truth_relation(t, "b", "a"), truth_relation(t, "a", "c")
    ('contains', '')
    """
    for c in truth.sttcs:
        if {c.a1, c.a2} == {a1, a2}:
            return c.relation if c.a1 == a1 else converse(c.relation)
    for a in truth.ambiguous:
        if {a.a1, a.a2} == {a1, a2}:
            return f"{a.relation if a.a1 == a1 else converse(a.relation)} (ambiguous)"
    return ""


def _listed(triples: Iterable[Triple]) -> list[dict[str, str]]:
    return [{"a1": a1, "relation": r, "a2": a2} for a1, r, a2 in triples]


def score_figures(result: Score) -> dict[str, Any]:
    """The figures of ``result``, under the keys metrics.json and evaluation tables share.

    >>> score_figures(Score((), (), (), (), (), True, False))["correct_scenario"]
    False
    """
    return {
        "precision": result.precision,
        "recall": result.recall,
        "tp": result.tp,
        "fp": result.fp,
        "fn": result.fn,
        "entailed_fp": len(result.entailed_fps),
        "ambiguous_hits": len(result.ambiguous_hits),
        "subtasks_correct": result.subtasks_correct,
        "precedences_correct": result.precedences_correct,
        "correct_scenario": result.correct_scenario,
    }


def score_dict(result: Score) -> dict[str, Any]:
    """Return ``result`` as plain JSON values (``metrics.json``): figures, then STTCs."""
    return {
        **score_figures(result),
        "true_positives": _listed(result.true_positives),
        "false_positives": _listed(result.false_positives),
        "false_negatives": _listed(result.false_negatives),
        "entailed_false_positives": _listed(result.entailed_fps),
        "ambiguous": _listed(result.ambiguous_hits),
    }
