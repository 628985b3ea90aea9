"""Drawing the constraint graph: its laid-out boxes, arrows and labels on one figure."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Final

import matplotlib as mpl

mpl.use("Agg")  # files only: no display is needed or wanted

from matplotlib.axes import Axes
from matplotlib.colors import to_hex, to_rgb
from matplotlib.figure import Figure
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch
from matplotlib.path import Path

from pipeline.model.constraints.task import TaskConstraints
from pipeline.plots.graph.arrows import arrow_path, fixed_texts, place_labels
from pipeline.plots.graph.layout import GraphLayout, graph_layout
from pipeline.plots.graph.legend import legend_entries
from pipeline.plots.graph.style import (
    HEAD_H,
    LABEL_PT,
    MAX_SIDE,
    NAME_PT,
    PAD,
    RELATION_COLOURS,
    TITLE_PT,
    Box,
    counted,
    palette,
)

__all__ = ["constraint_graph_figure"]

# How a box of each kind is drawn: (rounding size, share of its colour in its face,
# line width, zorder), by gid.
_BOXES: Final[dict[str, tuple[float, float, float, int]]] = {
    "subtask": (0.08, 0.08, 1.2, 0),
    "action": (0.06, 0.3, 1.0, 3),
}


def _tint(colour: str, share: float) -> str:
    """``colour`` mixed with white, ``share`` of it kept."""
    r, g, b = (1 - share * (1 - c) for c in to_rgb(colour))
    return to_hex((r, g, b))


def _box_patch(box: Box, colour: str, gid: str) -> FancyBboxPatch:
    """``box`` as a rounded patch edged in ``colour``, its face a tint of it."""
    rounding, share, linewidth, zorder = _BOXES[gid]
    return FancyBboxPatch(
        (box.left, box.bottom),
        box.w,
        box.h,
        boxstyle=f"round,pad=0,rounding_size={rounding}",
        facecolor=_tint(colour, share),
        edgecolor=colour,
        linewidth=linewidth,
        zorder=zorder,
        gid=gid,
    )


def _draw_precedences(ax: Axes, layout: GraphLayout) -> None:
    """Thick arrows down the left margin, out of a box's lower left, into one's upper left."""
    for i, j in layout.precedences:
        src, dst = layout.clusters[i], layout.clusters[j]
        x = src.left - layout.tracks[i, j]
        y0 = src.bottom + min(0.25, src.h / 3)
        y1 = dst.top - min(0.2, dst.h / 3)
        arrow = FancyArrowPatch(
            path=Path([(src.left, y0), (x, y0), (x, y1), (dst.left, y1)]),
            arrowstyle="-|>",
            mutation_scale=14,
            linewidth=2.5,
            color="0.3",
            joinstyle="round",
            capstyle="round",
            zorder=1,
            gid="precedence",
        )
        ax.add_patch(arrow)


def _draw_clusters(ax: Axes, layout: GraphLayout, colours: Sequence[str]) -> None:
    for i in layout.order:
        box, colour = layout.clusters[i], colours[i]
        ax.add_patch(_box_patch(box, colour, "subtask"))
    for (i, text), spot in fixed_texts(layout).items():
        title = text == layout.titles[i]
        ax.text(
            spot.left,
            spot.y,
            text,
            ha="left",
            va="center",
            fontsize=TITLE_PT if title else NAME_PT,
            fontweight="bold" if title else "normal",
            fontstyle="normal" if title else "italic",
            color=colours[i] if title else "0.4",
            gid="subtask-title" if title else "lane",
        )


def _draw_nodes(ax: Axes, layout: GraphLayout, colour_of: Mapping[str, str]) -> None:
    for a, box in layout.nodes.items():
        ax.add_patch(_box_patch(box, colour_of[a], "action"))
        ax.text(box.x, box.y, a, ha="center", va="center", fontsize=NAME_PT, zorder=4, gid="name")


def constraint_graph_figure(
    model: TaskConstraints, title: str = "", hands: Mapping[str, str] | None = None
) -> Figure:
    """Draw the actions of ``model`` by subtask and hand, and its STTCs.

    Args:
        model: The learned constraints.
        title: The figure's title (default: counts of actions, subtasks and STTCs).
        hands: action -> the hand to draw it in (e.g. a plan's); by default the hand
            seen doing it most.
    """
    layout = graph_layout(model, hands)
    scale = min(1.0, MAX_SIDE / max(layout.width, layout.height))
    figure = Figure(figsize=(layout.width * scale, layout.height * scale))
    ax = figure.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.set_axis_off()
    ax.set_xlim(0, layout.width)
    ax.set_ylim(0, layout.height)
    drawn = len(layout.edges)
    ax.text(
        PAD,
        layout.height - HEAD_H / 2,
        title
        or (
            f"{counted(len(model.actions), 'action')} in "
            f"{counted(len(layout.subtasks), 'subtask')}, {counted(len(model.sttcs), 'STTC')} "
            f"({drawn} drawn; the relation matrix has them all)"
        ),
        ha="left",
        va="center",
        fontsize=10,
        gid="title",
    )
    if not model.actions:
        ax.text(0.5, 0.5, "no actions", ha="center", va="center", transform=ax.transAxes)
        return figure
    colours = palette(len(layout.subtasks))
    colour_of = {a: colours[i] for i, s in enumerate(layout.subtasks) for a in s}
    _draw_clusters(ax, layout, colours)
    _draw_precedences(ax, layout)
    _draw_nodes(ax, layout, colour_of)
    for u, r, v, rad in layout.edges:
        before = r == "before"
        ax.add_patch(
            FancyArrowPatch(
                path=arrow_path(layout.nodes[u], layout.nodes[v], rad),
                arrowstyle="-|>",
                mutation_scale=9,
                linestyle="--" if before else "-",
                linewidth=0.9 if before else 1.2,
                color="0.45" if before else "black",
                zorder=2,
                gid="sttc",
            )
        )
    for (_, r, _, _), spot in place_labels(layout):
        ax.text(
            spot.x,
            spot.y,
            r,
            ha="center",
            va="center",
            fontsize=LABEL_PT,
            zorder=5,
            gid="relation",
            bbox={
                "boxstyle": "round,pad=0.12",
                "facecolor": RELATION_COLOURS[r],
                "edgecolor": "none",
            },
        )
    ax.legend(
        handles=legend_entries(),
        loc="lower left",
        fontsize=LABEL_PT,
        frameon=False,
        borderaxespad=0.3,
        handlelength=3,
    )
    return figure
