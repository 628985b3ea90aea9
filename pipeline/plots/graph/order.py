"""What the graph reads off the model: each action's subtask, row and place in time.

An STTC is drawn as an arrow with a base relation (:func:`display_edge`); the subtasks
are stacked in a topological order of their precedences (:func:`stack_order`); each
action sits in the row of its hand (:func:`lanes_of`), in the order of its mean start
(:func:`start_key`). :mod:`pipeline.plots.matrix` orders its rows and columns by these too.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Final

import networkx as nx

from pipeline.model.constraints.task import TaskConstraints
from pipeline.model.relations.allen import Relation, converse

__all__ = [
    "BASE",
    "display_edge",
    "lane_rank",
    "lanes_of",
    "stack_order",
    "start_key",
    "subtasks_of",
]

BASE: Final[frozenset[Relation]] = frozenset(
    {"before", "meets", "overlaps", "starts", "during", "finishes", "equals"}
)
_LANE_ORDER: Final = ("left", "right")
_LANE: Final = "lane"  # the rows of actions no hand is known of
_APART: Final[frozenset[Relation]] = frozenset({"before", "after", "meets", "met_by"})
# How a displayed edge u -r-> v orders the two starts: +1 u starts first, -1 v does.
_STARTS_FIRST: Final[dict[Relation, int]] = {
    "before": 1, "meets": 1, "overlaps": 1, "during": -1, "finishes": -1,
}  # fmt: skip


def display_edge(a1: str, relation: Relation, a2: str) -> tuple[str, Relation, str]:
    """Return the STTC as ``(u, r, v)`` with ``r`` a base relation.

    >>> display_edge("b", "after", "a"), display_edge("a", "during", "b")
    (('a', 'before', 'b'), ('a', 'during', 'b'))
    """
    return (a1, relation, a2) if relation in BASE else (a2, converse(relation), a1)


def subtasks_of(model: TaskConstraints) -> tuple[tuple[str, ...], ...]:
    """The model's subtasks, plus one of its own for any action in none.

    An action a (hand-edited) file lists twice is drawn once, where it comes first.

    >>> from pipeline.model.constraints.task import TaskConstraints
    >>> subtasks_of(
    ...     TaskConstraints(("a", "b", "c"), (), (), (), (("a", "b", "a"), ("b",)), (), ())
    ... )
    (('a', 'b'), (), ('c',))
    """
    seen: set[str] = set()
    subtasks = []
    for members in model.subtasks:
        subtasks.append(tuple(a for a in dict.fromkeys(members) if a not in seen))
        seen.update(members)
    return (*subtasks, *((a,) for a in model.actions if a not in seen))


def stack_order(model: TaskConstraints) -> tuple[int, ...]:
    """The subtask indices in a topological order of the precedences, ties by index.

    Precedences that form a cycle (none in a model inference wrote) are kept together.
    """
    subtasks = subtasks_of(model)
    order: nx.DiGraph[int] = nx.DiGraph()
    order.add_nodes_from(range(len(subtasks)))
    order.add_edges_from((i, j) for i, j in model.subtask_precedences if i != j)
    condensed = nx.condensation(order)
    first = {scc: min(condensed.nodes[scc]["members"]) for scc in condensed}
    return tuple(
        i
        for scc in nx.lexicographical_topological_sort(condensed, key=lambda s: first[s])
        for i in sorted(condensed.nodes[scc]["members"])
    )


def lanes_of(model: TaskConstraints, hands: Mapping[str, str] | None = None) -> dict[str, str]:
    """Each action's row: its hand as given, else the hand seen doing it most.

    Actions no hand is known of (models fitted before hands were recorded, or seen as
    often on either hand, where people swapped hands) take rows ``lane 1``, ``lane 2``,
    ...: the first, in order of start, that holds no action it overlaps in time, so
    that two actions done together are never in one row.
    """
    lanes: dict[str, str] = {}
    unknown = []
    for a in model.actions:
        seen = model.durations[a].hands if a in model.durations else {}
        most = sorted(seen, key=lambda h: (-seen[h], h))
        if hands is not None and a in hands:
            lanes[a] = hands[a]
        elif most and (len(most) == 1 or seen[most[0]] > seen[most[1]]):
            lanes[a] = most[0]
        else:
            unknown.append(a)
    together = {frozenset((c.a1, c.a2)) for c in model.sttcs if c.relation not in _APART}
    key = start_key(model)
    rows: list[list[str]] = []
    for a in sorted(unknown, key=lambda a: key[a]):
        free = (k for k, row in enumerate(rows) if all({a, b} not in together for b in row))
        k = next(free, len(rows))
        if k == len(rows):
            rows.append([])
        rows[k].append(a)
        lanes[a] = f"{_LANE} {k + 1}"
    return lanes


def lane_rank(lane: str) -> tuple[int, int, str]:
    """Left, right, other hands by name, then the rows of unknown hands by number."""
    if lane in _LANE_ORDER:
        return (_LANE_ORDER.index(lane), 0, lane)
    number = lane.removeprefix(f"{_LANE} ")
    if lane.startswith(f"{_LANE} ") and number.isdigit():
        return (len(_LANE_ORDER) + 1, int(number), lane)
    return (len(_LANE_ORDER), 0, lane)


def _earliness(model: TaskConstraints) -> dict[str, int]:
    """Score each action by how many STTCs put its start before another's."""
    earliness = dict.fromkeys(model.actions, 0)
    for c in model.sttcs:
        u, r, v = display_edge(c.a1, c.relation, c.a2)
        sign = _STARTS_FIRST.get(r, 0)
        earliness[u] = earliness.get(u, 0) + sign
        earliness[v] = earliness.get(v, 0) - sign
    return earliness


def start_key(model: TaskConstraints) -> dict[str, tuple[bool, float, int, str]]:
    """A sort key of the actions by mean start (where known), then by the STTCs."""
    earliness = _earliness(model)
    keys = {}
    for a in model.actions:
        start = model.durations[a].start if a in model.durations else None
        keys[a] = (start is None, start or 0.0, -earliness.get(a, 0), a)
    return keys
