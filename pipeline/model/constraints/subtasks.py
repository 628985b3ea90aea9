"""Subtasks and their precedences, from the learned constraints.

The paper groups actions into subtasks: the connected components of the actions under
the STTCs that do not order two actions apart (every relation but before and after),
and subtask S_i comes before S_j when a before-STTC leads from one to the other. Two
additions keep this right on labels made by people:

* **Non-separating pairs link too.** Boundary noise spreads a pair that surely overlaps
  over two neighbouring relations (``contains`` in 86 % of the observations,
  ``started_by`` in 13 %): no single relation reaches tau, so there is no STTC, yet the
  two actions are clearly done together. A pair whose degree of not being separated,
  ``1 - before - after``, reaches tau links its actions as an STTC would
  (:func:`non_separating`).
* **No cycle among precedences.** Subtasks ordered both ways (S_0 before S_3 by one
  before-STTC, S_3 before S_0 by another) are interleaved in time: they are one
  subtask. Every strongly connected part of the precedence graph is merged, which
  leaves the condensation, a directed acyclic graph, and the merge is recorded
  (:class:`Merge`) for the report.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Final

import networkx as nx

from pipeline.model.relations.allen import Relation

__all__ = [
    "SEPARATING",
    "Merge",
    "Partition",
    "find_partition",
    "non_separating",
    "subtask_precedences",
]

SEPARATING: Final = frozenset({"before", "after"})
"""The relations that order two actions apart: they do not tie a subtask together."""

Constraint = tuple[str, Relation, str]


@dataclass(frozen=True, slots=True)
class Merge:
    """Subtasks merged into one because the precedences ordered them both ways.

    Attributes:
        parts: The components that were merged, each sorted.
        because: The before-relations (a1, before, a2) among them that made the cycle.
    """

    parts: tuple[tuple[str, ...], ...]
    because: tuple[Constraint, ...]


@dataclass(frozen=True, slots=True)
class Partition:
    """The subtasks of a task and their order.

    Attributes:
        subtasks: Each sorted, the list sorted by first action.
        precedences: (i, j), sorted: subtask i before subtask j; acyclic.
        merged: Subtasks made of components that were ordered both ways.
    """

    subtasks: tuple[tuple[str, ...], ...]
    precedences: tuple[tuple[int, int], ...]
    merged: tuple[Merge, ...] = ()


def non_separating(
    degrees: Iterable[tuple[str, str, Mapping[Relation, float]]], tau: float
) -> list[tuple[str, str]]:
    """Return the pairs whose degree of not being ordered apart reaches ``tau``.

    That degree is ``1 - before - after``: the mass of the relations under which the
    two actions overlap or touch, whichever of them it is.

    >>> non_separating([("a", "b", {"contains": 0.86, "started_by": 0.13})], 0.95)
    [('a', 'b')]
    >>> non_separating([("a", "c", {"before": 0.5, "meets": 0.5})], 0.95)
    []
    """
    return [
        (a1, a2)
        for a1, a2, d in degrees
        if 1.0 - d.get("before", 0.0) - d.get("after", 0.0) >= tau
    ]


def _ordered(relation: Relation, a1: str, a2: str) -> tuple[str, str] | None:
    if relation == "before":
        return a1, a2
    if relation == "after":
        return a2, a1
    return None


def subtask_precedences(
    subtasks: Sequence[Sequence[str]], relations: Iterable[Constraint]
) -> tuple[tuple[int, int], ...]:
    """Return the subtask precedences that ``relations`` give.

    (i, j), sorted, for every before-relation (or after, read the other way) that leads
    from an action of ``subtasks[i]`` to one of ``subtasks[j]``, j != i.

    >>> subtask_precedences([("a",), ("b",)], [("a", "after", "b")])
    ((1, 0),)
    """
    index = {a: i for i, subtask in enumerate(subtasks) for a in subtask}
    found = set()
    for a1, relation, a2 in relations:
        if (order := _ordered(relation, a1, a2)) is not None:
            i, j = index[order[0]], index[order[1]]
            if i != j:
                found.add((i, j))
    return tuple(sorted(found))


def find_partition(
    actions: Iterable[str],
    relations: Iterable[Constraint],
    linked: Iterable[tuple[str, str]] = (),
) -> Partition:
    """Return the subtasks of ``actions`` and their precedences (see the module docstring).

    Args:
        actions: Every action of the task (one with no relation is a subtask alone).
        relations: The STTCs, as (a1, relation, a2).
        linked: Further pairs that belong to one subtask (:func:`non_separating`).

    >>> p = find_partition("abcd", [("a", "during", "b"), ("b", "before", "c")])
    >>> p.subtasks, p.precedences
    ((('a', 'b'), ('c',), ('d',)), ((0, 1),))

    Subtasks ordered both ways are one:

    >>> p = find_partition(
    ...     "abcd",
    ...     [("a", "meets", "b"), ("c", "meets", "d"), ("a", "before", "c"), ("d", "before", "b")],
    ... )
    >>> p.subtasks, p.precedences, p.merged[0].parts
    ((('a', 'b', 'c', 'd'),), (), (('a', 'b'), ('c', 'd')))
    """
    relations = tuple(relations)
    graph: nx.Graph[str] = nx.Graph()
    graph.add_nodes_from(actions)
    graph.add_nodes_from(a for a1, _, a2 in relations for a in (a1, a2))
    graph.add_edges_from((a1, a2) for a1, r, a2 in relations if r not in SEPARATING)
    graph.add_edges_from(linked)
    components = sorted(tuple(sorted(c)) for c in nx.connected_components(graph))
    order: nx.DiGraph[int] = nx.DiGraph()
    order.add_nodes_from(range(len(components)))
    order.add_edges_from(subtask_precedences(components, relations))
    merged, subtasks = [], []
    for part in nx.strongly_connected_components(order):
        members = sorted(part)
        subtasks.append(tuple(sorted(a for i in members for a in components[i])))
        if len(members) > 1:
            part_of = {a: i for i in members for a in components[i]}
            because = tuple(
                sorted(
                    (a1, r, a2)
                    for a1, r, a2 in relations
                    if r in SEPARATING
                    and a1 in part_of
                    and a2 in part_of
                    and part_of[a1] != part_of[a2]
                )
            )
            merged.append(Merge(tuple(components[i] for i in members), because))
    subtasks.sort()
    merged.sort(key=lambda m: m.parts)
    return Partition(tuple(subtasks), subtask_precedences(subtasks, relations), tuple(merged))
