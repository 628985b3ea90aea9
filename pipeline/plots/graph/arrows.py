"""Where the arrows run, and where the texts beside them go.

An arrow is matplotlib's arc3 curve between the centres of two actions, cut where it
leaves their boxes (:func:`arrow_path`). The relation label of a tying arrow goes on
the first spot along it that hits no name and no other label (:func:`place_labels`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Final

import matplotlib as mpl

mpl.use("Agg")  # files only: no display is needed or wanted

from matplotlib.path import Path

from pipeline.model.relations.allen import Relation
from pipeline.plots.graph.layout import GraphLayout
from pipeline.plots.graph.order import lane_rank
from pipeline.plots.graph.style import (
    BOLD,
    GAP,
    LABEL_PT,
    NAME_PT,
    NODE_H,
    PAD,
    TITLE_H,
    TITLE_PT,
    Box,
    text_width,
)

__all__ = ["arrow_path", "fixed_texts", "place_labels"]


def _control(p0: Box, p2: Box, rad: float) -> tuple[float, float]:
    """The control point of matplotlib's arc3 curve between the two centres."""
    return (p0.x + p2.x) / 2 + rad * (p2.y - p0.y), (p0.y + p2.y) / 2 - rad * (p2.x - p0.x)


def _bezier(p0: Box, p2: Box, rad: float, t: float) -> tuple[float, float]:
    """The point at ``t`` of matplotlib's arc3 curve between the two centres."""
    cx, cy = _control(p0, p2, rad)
    s = 1 - t
    return (
        s * s * p0.x + 2 * s * t * cx + t * t * p2.x,
        s * s * p0.y + 2 * s * t * cy + t * t * p2.y,
    )


def _inside(box: Box, point: tuple[float, float], margin: float) -> bool:
    return (
        abs(point[0] - box.x) * 2 <= box.w + margin and abs(point[1] - box.y) * 2 <= box.h + margin
    )


def _leaves(
    box: Box, curve: Callable[[float], tuple[float, float]], lo: float, hi: float
) -> float:
    """The ``t`` between ``lo`` (inside ``box``) and ``hi`` (outside) where ``curve`` leaves it."""
    for _ in range(30):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if _inside(box, curve(mid), GAP) else (lo, mid)
    return (lo + hi) / 2


def arrow_path(u: Box, v: Box, rad: float) -> Path:
    """The arc3 curve from the centre of ``u`` to that of ``v``, cut where it leaves the boxes.

    Matplotlib can cut an arrow at two patches itself, but bisects on the drawn path in
    Python at every draw: about 40 ms an arrow, seconds for a task.
    """

    def curve(t: float) -> tuple[float, float]:
        return _bezier(u, v, rad, t)

    t0 = _leaves(u, curve, 0.0, 1.0)
    t1 = 1 - _leaves(v, lambda t: curve(1 - t), 0.0, 1.0)
    if rad == 0.0:
        return Path([curve(t0), curve(t1)])
    # The part [t0, t1] of a quadratic Bezier is one, its control point the blossom
    # b(t0, t1) of the whole curve's points.
    cx, cy = _control(u, v, rad)
    w0, w1, w2 = (1 - t0) * (1 - t1), (1 - t0) * t1 + t0 * (1 - t1), t0 * t1
    control = (w0 * u.x + w1 * cx + w2 * v.x, w0 * u.y + w1 * cy + w2 * v.y)
    return Path([curve(t0), control, curve(t1)], [Path.MOVETO, Path.CURVE3, Path.CURVE3])


_SPOTS: Final = (0.5, 0.4, 0.6, 0.3, 0.7, 0.2, 0.8)
_NUDGES: Final = (0.0, 0.14, -0.14, 0.26, -0.26)


def fixed_texts(layout: GraphLayout) -> dict[tuple[int, str], Box]:
    """Where the names of the subtasks and of their rows go: (index, text) -> box."""
    boxes = {}
    for i in layout.order:
        cluster, members = layout.clusters[i], layout.subtasks[i]
        title = layout.titles[i]
        width = BOLD * text_width(title, TITLE_PT)
        y = cluster.top - TITLE_H / 2 - 0.02
        boxes[i, title] = Box(cluster.left + PAD + width / 2, y, width, TITLE_H * 0.7)
        for lane in sorted({layout.lanes[a] for a in members}, key=lane_rank):
            y = next(layout.nodes[a].y for a in members if layout.lanes[a] == lane)
            width = text_width(lane, NAME_PT)
            boxes[i, lane] = Box(cluster.left + PAD + width / 2, y, width, NODE_H * 0.7)
    return boxes


def place_labels(
    layout: GraphLayout, label_h: float = 0.16
) -> list[tuple[tuple[str, Relation, str, float], Box]]:
    """Where each tying arrow's label goes.

    The first spot along the arrow (from its middle out, then a little above or below)
    that hits no action, no name of a subtask or a row, and no label placed before; the
    middle where every spot does.
    """
    taken = [*layout.nodes.values(), *fixed_texts(layout).values()]
    placed = []
    for edge in layout.edges:
        u, r, v, rad = edge
        if r == "before":
            continue
        w = text_width(r, LABEL_PT) + 0.06
        spots = [
            Box(x, y + dy, w, label_h)
            for dy in _NUDGES
            for t in _SPOTS
            for x, y in [_bezier(layout.nodes[u], layout.nodes[v], rad, t)]
        ]
        spot = next((s for s in spots if not any(s.overlaps(b) for b in taken)), spots[0])
        taken.append(spot)
        placed.append((edge, spot))
    return placed
