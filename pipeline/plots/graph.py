"""The learned constraint graph: actions as nodes, STTCs as labelled arrows.

Each STTC is drawn as an arrow ``u -> v`` read "u <relation> v" with one of the seven
base relations (before, meets, overlaps, starts, during, finishes, equals): an inverse
relation is drawn as its converse on the turned pair, so that "b after a" appears as
``a -> b`` labelled before. Before-arrows, which order actions rather than tie them
into a subtask, are drawn dashed and light; the others solid.

**Layout** (deterministic, no random seed involved): subtasks are placed in columns by
precedence, the first column holding the subtasks that no other precedes (the
topological generations of the precedence graph, cycles collapsed), subtasks of one
column stacked top-down by index; the actions of a subtask sit on a small circle, in
id order, and share the subtask's colour.
"""

from __future__ import annotations

import math
from typing import Final

import matplotlib as mpl

mpl.use("Agg")  # files only: no display is needed or wanted

import networkx as nx
from matplotlib.colors import to_hex
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from pipeline.model.allen import Relation, converse
from pipeline.model.constraints import TaskConstraints

__all__ = ["BASE", "constraint_graph_figure", "display_edge", "graph_layout"]

BASE: Final[frozenset[Relation]] = frozenset(
    {"before", "meets", "overlaps", "starts", "during", "finishes", "equals"}
)
_COLUMN: Final = 4.0  # distance between precedence columns
_GAP: Final = 0.9  # vertical gap between subtasks of one column
_NODE_SIZE: Final = 500
_LIST_MAX: Final = 4  # actions named in a legend entry before "..."


def display_edge(a1: str, relation: Relation, a2: str) -> tuple[str, Relation, str]:
    """Return the STTC as ``(u, r, v)`` with ``r`` a base relation.

    >>> display_edge("b", "after", "a"), display_edge("a", "during", "b")
    (('a', 'before', 'b'), ('a', 'during', 'b'))
    """
    return (a1, relation, a2) if relation in BASE else (a2, converse(relation), a1)


def _subtasks(model: TaskConstraints) -> list[tuple[str, ...]]:
    """The model's subtasks, plus one of its own for any action in none."""
    listed = {a for s in model.subtasks for a in s}
    return [tuple(s) for s in model.subtasks] + [(a,) for a in model.actions if a not in listed]


# How a displayed edge u -r-> v orders the two starts: +1 u starts first, -1 v does.
_STARTS_FIRST: Final[dict[Relation, int]] = {
    "before": 1, "meets": 1, "overlaps": 1, "during": -1, "finishes": -1,
}  # fmt: skip


def _start_order(model: TaskConstraints) -> dict[str, int]:
    """Score each action by how many STTCs put its start before another's."""
    earliness = dict.fromkeys(model.actions, 0)
    for c in model.sttcs:
        u, r, v = display_edge(c.a1, c.relation, c.a2)
        sign = _STARTS_FIRST.get(r, 0)
        earliness[u] = earliness.get(u, 0) + sign
        earliness[v] = earliness.get(v, 0) - sign
    return earliness


def _radius(size: int) -> float:
    return 0.0 if size == 1 else max(0.8, 0.4 * size)


def graph_layout(model: TaskConstraints) -> dict[str, tuple[float, float]]:
    """Return the position of every action (see the module docstring)."""
    subtasks = _subtasks(model)
    order: nx.DiGraph[int] = nx.DiGraph()
    order.add_nodes_from(range(len(subtasks)))
    order.add_edges_from(model.subtask_precedences)
    condensed = nx.condensation(order)
    column = {}
    for depth, generation in enumerate(nx.topological_generations(condensed)):
        for scc in generation:
            for i in condensed.nodes[scc]["members"]:
                column[i] = depth
    earliness = _start_order(model)
    linked: nx.Graph[str] = nx.Graph()
    linked.add_edges_from((c.a1, c.a2) for c in model.sttcs)
    heights: dict[int, float] = {}
    positions: dict[str, tuple[float, float]] = {}
    for i, members in enumerate(subtasks):
        r = _radius(len(members))
        top = heights.get(column[i], 0.0)
        cx, cy = column[i] * _COLUMN, -(top + r)
        heights[column[i]] = top + 2 * r + _GAP
        ordered = sorted(members, key=lambda a: (-earliness.get(a, 0), a))
        circle = {
            a: (cx + r * math.cos(t), cy + r * math.sin(t))
            for k, a in enumerate(ordered)
            for t in [math.pi / 2 - 2 * math.pi * k / len(ordered)]
        }
        if len(ordered) > 3:  # noqa: PLR2004 - up to a triangle the circle is as good
            # Kamada-Kawai (deterministic) from the circle: fewer crossing arrows.
            sub: nx.Graph[str] = nx.Graph()
            sub.add_nodes_from(ordered)
            sub.add_edges_from(linked.subgraph(ordered).edges)
            moved = nx.kamada_kawai_layout(sub, pos=circle, scale=r, center=(cx, cy))
            circle = {a: (float(moved[a][0]), float(moved[a][1])) for a in ordered}
        positions.update(circle)
    return positions


def _palette(n: int) -> list[str]:
    colours = [to_hex(c) for c in mpl.colormaps["tab10"].colors]  # type: ignore[attr-defined]
    return [colours[i % len(colours)] for i in range(n)]


def _legend(figure: Figure, subtasks: list[tuple[str, ...]], colours: list[str]) -> None:
    handles: list[Patch | Line2D] = []
    for i, (members, colour) in enumerate(zip(subtasks, colours, strict=True)):
        names = ", ".join(sorted(members)[:_LIST_MAX])
        more = ", ..." if len(members) > _LIST_MAX else ""
        handles.append(Patch(facecolor=colour, label=f"S{i + 1}: {names}{more}"))
    handles.append(Line2D([], [], color="black", linewidth=1.4, label="ties a subtask"))
    handles.append(Line2D([], [], color="0.55", linestyle="--", label="before"))
    figure.legend(handles=handles, fontsize=7, frameon=False, loc="outside right upper")


def constraint_graph_figure(model: TaskConstraints, title: str = "") -> Figure:
    """Draw the actions of ``model`` and its STTCs, coloured by subtask."""
    pos = graph_layout(model)
    xs = [p[0] for p in pos.values()] or [0.0]
    ys = [p[1] for p in pos.values()] or [0.0]
    # Equal axis scales: the figure's height follows the layout's aspect ratio.
    aspect = (max(ys) - min(ys) + 1.8) / (max(xs) - min(xs) + 3.0)
    figure = Figure(figsize=(11, min(9.0, max(3.5, 7.5 * aspect + 1.0))), layout="constrained")
    ax = figure.add_subplot()
    ax.set_axis_off()
    ax.set_title(title or f"{len(model.actions)} actions, {len(model.sttcs)} STTCs", fontsize=10)
    if not model.actions:
        ax.text(0.5, 0.5, "no actions", ha="center", va="center", transform=ax.transAxes)
        return figure
    subtasks = _subtasks(model)
    colours = _palette(len(subtasks))
    colour_of = {a: colours[i] for i, s in enumerate(subtasks) for a in s}
    graph: nx.DiGraph[str] = nx.DiGraph()
    graph.add_nodes_from(sorted(pos))
    labels: dict[bool, dict[tuple[str, str], str]] = {True: {}, False: {}}
    for c in model.sttcs:
        u, r, v = display_edge(c.a1, c.relation, c.a2)
        graph.add_edge(u, v, relation=r)
        labels[r == "before"][u, v] = r
    nodes = list(graph.nodes)
    nx.draw_networkx_nodes(
        graph,
        pos,
        ax=ax,
        nodelist=nodes,
        node_color=[colour_of[a] for a in nodes],
        node_size=_NODE_SIZE,
        edgecolors="white",
    )
    for separating, style, colour, width in (
        (True, "dashed", "0.55", 0.8),
        (False, "solid", "black", 1.4),
    ):
        edges = sorted(labels[separating])
        if not edges:
            continue
        nx.draw_networkx_edges(
            graph,
            pos,
            ax=ax,
            edgelist=edges,
            style=style,
            edge_color=colour,
            width=width,
            alpha=0.6 if separating else 1.0,
            arrows=True,
            arrowstyle="-|>",
            arrowsize=10,
            node_size=_NODE_SIZE,
        )
        nx.draw_networkx_edge_labels(
            graph,
            pos,
            ax=ax,
            edge_labels=labels[separating],
            font_size=6,
            font_color="0.45" if separating else "black",
            bbox={
                "boxstyle": "round,pad=0.1",
                "facecolor": "white",
                "edgecolor": "none",
                "alpha": 0.7,
            },
        )
    for action, (x, y) in pos.items():
        ax.annotate(
            action,
            (x, y),
            xytext=(0, -13),
            textcoords="offset points",
            ha="center",
            va="top",
            fontsize=7,
        )
    ax.set_xlim(min(xs) - 1.5, max(xs) + 1.5)
    ax.set_ylim(min(ys) - 1.0, max(ys) + 0.8)
    ax.set_aspect("equal")
    _legend(figure, subtasks, colours)
    return figure
