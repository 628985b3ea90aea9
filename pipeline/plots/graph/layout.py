"""The whole graph's layout: the subtask boxes stacked top-down, and the precedences.

The boxes are stacked in a topological order of the subtask precedences (ties by
index), each laid out on its own (:mod:`pipeline.plots.graph.cluster`). Between
subtasks, every STTC orders the two apart (else they would be one subtask): they are
left to the precedences, thick arrows down the left margin, each on a track of its own
where they share rows of the stack, implied ones (S1 before S3 when S1 before S2 before
S3) left out.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import networkx as nx

from pipeline.model.constraints.task import TaskConstraints
from pipeline.model.relations.allen import Relation
from pipeline.plots.graph.cluster import cluster_edges, layout_cluster
from pipeline.plots.graph.legend import legend_entries
from pipeline.plots.graph.order import lanes_of, stack_order, start_key, subtasks_of
from pipeline.plots.graph.style import HEAD_H, LEGEND_LINE, PAD, STACK_GAP, TRACK, Box, counted

__all__ = ["GraphLayout", "graph_layout"]


@dataclass(frozen=True, slots=True)
class GraphLayout:
    """Where everything of the constraint graph goes (inches, y upwards).

    Attributes:
        nodes: action -> its box.
        subtasks: The subtasks as drawn (the model's, then a singleton for each action
            in none), by index.
        clusters: index -> the box of that subtask.
        titles: index -> the name of that subtask, its size and the subtasks before it.
        order: The subtask indices top-down.
        lanes: action -> its hand (its row in the subtask's box).
        edges: The arrows within subtasks, ``(u, relation, v, rad)`` with a base relation.
        precedences: The precedences drawn, ``(i, j)``: implied ones left out.
        tracks: precedence -> its distance from the boxes' left edge in the margin.
        width, height: The figure's size.
    """

    nodes: Mapping[str, Box]
    subtasks: tuple[tuple[str, ...], ...]
    clusters: Mapping[int, Box]
    titles: Mapping[int, str]
    order: tuple[int, ...]
    lanes: Mapping[str, str]
    edges: tuple[tuple[str, Relation, str, float], ...]
    precedences: tuple[tuple[int, int], ...]
    tracks: Mapping[tuple[int, int], float]
    width: float
    height: float


def _reduced(
    order: Sequence[int], precedences: Sequence[tuple[int, int]]
) -> list[tuple[int, int]]:
    """The precedences no chain of others implies (all of them if they form a cycle)."""
    graph: nx.DiGraph[int] = nx.DiGraph()
    graph.add_nodes_from(order)
    graph.add_edges_from((i, j) for i, j in precedences if i != j)
    if not nx.is_directed_acyclic_graph(graph):
        return sorted(graph.edges)
    return sorted(nx.transitive_reduction(graph).edges)


def _tracks(
    order: Sequence[int], arrows: Sequence[tuple[int, int]]
) -> dict[tuple[int, int], float]:
    """Each precedence arrow's distance left of the boxes.

    Arrows that share rows of the stack take different tracks, the shortest nearest
    (first fit).
    """
    row = {i: k for k, i in enumerate(order)}
    spans = sorted(arrows, key=lambda e: (abs(row[e[1]] - row[e[0]]), row[e[0]], row[e[1]]))
    taken: list[list[tuple[int, int]]] = []
    tracks = {}
    for i, j in spans:
        lo, hi = sorted((row[i], row[j]))
        k = next(
            (k for k, used in enumerate(taken) if all(hi < a or lo > b for a, b in used)),
            len(taken),
        )
        if k == len(taken):
            taken.append([])
        taken[k].append((lo, hi))
        tracks[i, j] = TRACK * (k + 1)
    return tracks


def graph_layout(model: TaskConstraints, hands: Mapping[str, str] | None = None) -> GraphLayout:
    """Lay out the constraint graph (see the module docstring)."""
    subtasks = subtasks_of(model)
    order = stack_order(model)
    lanes = lanes_of(model, hands)
    key = start_key(model)
    arrows = _reduced(order, model.subtask_precedences)
    tracks = _tracks(order, arrows)
    margin = max(tracks.values(), default=0.0) + PAD
    nodes: dict[str, Box] = {}
    clusters: dict[int, Box] = {}
    titles: dict[int, str] = {}
    edges: list[tuple[str, Relation, str, float]] = []
    top = -HEAD_H
    width = 0.0
    for i in order:
        after = [f"S{p + 1}" for p, q in arrows if q == i]
        titles[i] = f"S{i + 1}  ({counted(len(subtasks[i]), 'action')}" + (
            f", after {' and '.join(after)})" if after else ")"
        )
        edges_i = cluster_edges(model, subtasks[i])
        cluster = layout_cluster(subtasks[i], edges_i, lanes, key, titles[i])
        clusters[i] = Box(
            margin + cluster.width / 2, top - cluster.height / 2, cluster.width, cluster.height
        )
        for a, b in cluster.nodes.items():
            nodes[a] = Box(margin + b.x, top + b.y, b.w, b.h)
        edges += [(e.u, e.relation, e.v, e.rad) for e in cluster.edges]
        top -= cluster.height + STACK_GAP
        width = max(width, margin + cluster.width + PAD)
    legend = LEGEND_LINE * len(legend_entries()) + PAD
    height = -top - STACK_GAP + PAD + legend
    # Shift up so that y runs from 0 (bottom) to height (top).
    shifted = {a: Box(b.x, b.y + height, b.w, b.h) for a, b in nodes.items()}
    boxes = {i: Box(b.x, b.y + height, b.w, b.h) for i, b in clusters.items()}
    return GraphLayout(
        nodes=shifted,
        subtasks=subtasks,
        clusters=boxes,
        titles=titles,
        order=order,
        lanes=lanes,
        edges=tuple(edges),
        precedences=tuple(arrows),
        tracks=tracks,
        width=max(width, 6.0),
        height=height,
    )
