"""One subtask's box: its actions in rows by hand, and the arrows that tie them.

Inside a box, the actions of each hand sit in a row of their own (the lane), in the
order of their mean starts, an action never left of one that starts before it. The
arrows within the subtask are its STTCs (:func:`cluster_edges`): before-arrows only
where no chain of the others already puts the one end before the other start. An arrow
along a lane that passes other actions bends out of the lane (:func:`layout_cluster`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import networkx as nx

from pipeline.model.constraints.task import TaskConstraints
from pipeline.model.relations.allen import Relation, point_conditions
from pipeline.plots.graph.order import display_edge, lane_rank
from pipeline.plots.graph.style import (
    BOLD,
    BOW,
    BOW_STEP,
    LANE_GAP,
    NAME_PT,
    NODE_H,
    NODE_PAD,
    PAD,
    SLOT_GAP,
    TITLE_H,
    TITLE_PT,
    Box,
    text_width,
)

__all__ = ["Cluster", "Edge", "cluster_edges", "layout_cluster"]


@dataclass(frozen=True, slots=True)
class Edge:
    """An arrow between two actions of one subtask: ``u relation v``, bent by ``rad``."""

    u: str
    relation: Relation
    v: str
    rad: float = 0.0


_Point = tuple[str, str]  # (action, "s" or "e")


def _point_edges(u: str, relation: Relation, v: str) -> list[tuple[_Point, _Point]]:
    """The order the relation puts on the start and end points: (earlier, later) pairs."""
    edges: list[tuple[_Point, _Point]] = []
    for keypoints, point in point_conditions(relation).items():
        p, q = (u, keypoints[0]), (v, keypoints[1])
        if point in {"before", "equals"}:
            edges.append((p, q))
        if point in {"after", "equals"}:
            edges.append((q, p))
    return edges


def _needed_befores(
    members: Sequence[str], within: Sequence[tuple[str, Relation, str]]
) -> set[tuple[str, str]]:
    """The before-arrows ``(u, v)`` that no chain of the others implies.

    One at a time (an order with equal points may have cycles, where dropping two that
    imply each other would lose the order), on the points of the subtask's STTCs.
    """
    points: nx.DiGraph[_Point] = nx.DiGraph()
    points.add_edges_from(((a, "s"), (a, "e")) for a in members)
    own: dict[tuple[str, str], list[tuple[_Point, _Point]]] = {}
    for u, r, v in within:
        own[u, v] = _point_edges(u, r, v)
        points.add_edges_from(own[u, v])
    needed = set()
    for u, r, v in within:
        if r != "before":
            continue
        points.remove_edges_from(own[u, v])
        if not nx.has_path(points, (u, "e"), (v, "s")):
            points.add_edges_from(own[u, v])
            needed.add((u, v))
    return needed


def cluster_edges(
    model: TaskConstraints, members: Sequence[str]
) -> list[tuple[str, Relation, str]]:
    """The arrows within the subtask of ``members``: its STTCs, the needed befores only."""
    inside = set(members)
    within = [
        display_edge(c.a1, c.relation, c.a2)
        for c in model.sttcs
        if c.a1 in inside and c.a2 in inside
    ]
    needed = _needed_befores(members, within)
    return [(u, r, v) for u, r, v in within if r != "before" or (u, v) in needed]


def _bend(u: Box, v: Box, slots: int, up: bool) -> float:
    """The arc3 ``rad`` that bends an arrow along a lane past ``slots - 1`` actions.

    Matplotlib puts the control point at ``rad * (dy, -dx)`` from the chord's middle;
    the curve's middle is half-way there.
    """
    depth = 2 * (BOW + BOW_STEP * (slots - 2))
    dx = v.x - u.x
    return (-depth if up else depth) / dx


@dataclass(frozen=True, slots=True)
class Cluster:
    """A subtask's box as laid out, before it takes its place in the stack."""

    nodes: dict[str, Box]  # relative to the box's top-left corner
    edges: list[Edge]
    width: float
    height: float
    lane_y: dict[str, float]


def layout_cluster(
    members: Sequence[str],
    edges: Sequence[tuple[str, Relation, str]],
    lanes: Mapping[str, str],
    key: Mapping[str, tuple[bool, float, int, str]],
    title: str,
) -> Cluster:
    """Lay out one subtask: a row per hand, its actions by start, nothing left of earlier."""
    width = PAD * 2 + BOLD * text_width(title, TITLE_PT)
    if not members:
        return Cluster({}, [], width, TITLE_H + PAD, {})
    rows = sorted({lanes[a] for a in members}, key=lane_rank)
    ordered = sorted(members, key=lambda a: key[a])
    label_w = max(text_width(r, NAME_PT) for r in rows) + PAD
    cursor = dict.fromkeys(rows, PAD + label_w)
    left: dict[str, float] = {}
    slot: dict[str, int] = {}
    count = dict.fromkeys(rows, 0)
    last = 0.0
    for a in ordered:
        lane = lanes[a]
        left[a] = last = max(last, cursor[lane])
        cursor[lane] = left[a] + text_width(a, NAME_PT) + 2 * NODE_PAD + SLOT_GAP
        slot[a], count[lane] = count[lane], count[lane] + 1
    # Arrows along a lane that pass other actions bend out of it: the top lane's up,
    # the others' down; the box makes room for the deepest bend.
    bends: dict[tuple[str, str], tuple[int, bool]] = {}
    deepest = {True: 0.0, False: 0.0}  # up, down
    for u, _, v in edges:
        span = abs(slot[u] - slot[v])
        if lanes[u] == lanes[v] and span > 1:
            up = lanes[u] == rows[0]
            bends[u, v] = (span, up)
            deepest[up] = max(deepest[up], BOW + BOW_STEP * (span - 2))
    top_lane = -(TITLE_H + deepest[True] + NODE_H / 2 + (PAD if deepest[True] else 0.0))
    lane_y = {lane: top_lane - k * LANE_GAP for k, lane in enumerate(rows)}
    nodes = {
        a: Box(left[a] + w / 2, lane_y[lanes[a]], w, NODE_H)
        for a in ordered
        for w in [text_width(a, NAME_PT) + 2 * NODE_PAD]
    }
    placed = [
        Edge(u, r, v, _bend(nodes[u], nodes[v], *bends[u, v]) if (u, v) in bends else 0.0)
        for u, r, v in edges
    ]
    width = max(width, max(cursor.values()) - SLOT_GAP + PAD)
    bottom = lane_y[rows[-1]] - NODE_H / 2 - deepest[False] - PAD
    bottom -= PAD if deepest[False] else 0.0
    return Cluster(nodes, placed, width, -bottom, lane_y)
