"""The relation matrix: every STTC of a task in one table, readable at 50 actions.

Row ``a``, column ``b`` holds the relation of the STTC "a <relation> b" as Allen's
symbol (``<`` before, ``m`` meets, ``di`` contains, ...), its cell coloured by the
relation (:data:`pipeline.plots.graph.RELATION_COLOURS`, as the graph's labels); a pair
without an STTC is left blank. Actions are grouped by subtask, the subtasks in the
graph's order (:func:`pipeline.plots.graph.stack_order`), the actions of a subtask by
mean start, so that the blocks on the diagonal are the subtasks and the blocks off it
hold only ``<`` and ``>``: the precedences.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Final

from matplotlib.axes import Axes
from matplotlib.collections import PathCollection
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from matplotlib.path import Path
from matplotlib.textpath import TextPath

from pipeline.model.constraints.task import TaskConstraints
from pipeline.model.relations.allen import RELATIONS, Relation, converse
from pipeline.plots.graph.order import stack_order, start_key, subtasks_of
from pipeline.plots.graph.style import LABEL_PT, RELATION_COLOURS, palette, text_width

__all__ = ["SYMBOLS", "matrix_order", "relation_matrix_figure"]

SYMBOLS: Final[dict[Relation, str]] = {
    "before": "<", "after": ">",
    "meets": "m", "met_by": "mi",
    "overlaps": "o", "overlapped_by": "oi",
    "starts": "s", "started_by": "si",
    "during": "d", "contains": "di",
    "finishes": "f", "finished_by": "fi",
    "equals": "=",
}  # fmt: skip
"""Allen's symbols of the 13 relations."""

_CELL: Final = 0.22  # inches: a cell holds "mi" at LABEL_PT with room to spare
_SMALLEST: Final = 0.07  # cells of a very large task: colour only
_TEXT_CELL: Final = 0.16  # below this, the cells carry no symbol
_FIT: Final = 9.5  # inches of grid that a report page shows unscaled, with the names
_MAX_GRID: Final = 40.0  # inches of the grid at most
_PAD: Final = 0.15
_BLANK: Final = (1.0, 1.0, 1.0)
_DIAGONAL: Final = (0.85, 0.85, 0.85)
_LEGEND_H: Final = 0.55  # two rows of relations
_LEGEND_COLUMN: Final = 1.3  # inches a column of the legend takes, "oi overlapped_by" the widest
_PAIRED: Final[tuple[Relation, ...]] = tuple(
    r for base in RELATIONS[:7] for r in dict.fromkeys((base, converse(base)))
)


def matrix_order(model: TaskConstraints) -> list[tuple[int, list[str]]]:
    """The subtasks top-down as ``(index, actions by mean start)``."""
    subtasks, key = subtasks_of(model), start_key(model)
    return [(i, sorted(subtasks[i], key=lambda a: key[a])) for i in stack_order(model)]


def _cells(model: TaskConstraints) -> dict[tuple[str, str], Relation]:
    """(row action, column action) -> relation, both ways round."""
    cells: dict[tuple[str, str], Relation] = {}
    for c in model.sttcs:
        cells[c.a1, c.a2] = c.relation
        cells[c.a2, c.a1] = converse(c.relation)
    return cells


def _glyph(symbol: str) -> Path:
    """``symbol`` as an outline in inches, centred on (0, 0)."""
    path = TextPath((0, 0), symbol, size=LABEL_PT)
    box = path.get_extents()
    moved = path.vertices - [(box.x0 + box.x1) / 2, (box.y0 + box.y1) / 2]
    return Path(moved / 72, path.codes)


def _draw_symbols(
    figure: Figure, ax: Axes, actions: Sequence[str], cells: Mapping[tuple[str, str], Relation]
) -> None:
    """Each cell's symbol, one collection per relation.

    Thousands of Text artists take seconds to draw; a collection of the symbol's
    outline placed at every cell takes milliseconds.
    """
    index = {a: k for k, a in enumerate(actions)}
    for relation in RELATIONS:
        where = sorted(
            (index[b] + 0.5, index[a] + 0.5) for (a, b), r in cells.items() if r == relation
        )
        if not where:
            continue
        symbols = PathCollection(
            [_glyph(SYMBOLS[relation])],
            offsets=where,
            offset_transform=ax.transData,
            transform=figure.dpi_scale_trans,
            facecolors="black",
            edgecolors="none",
            linewidths=0,
            gid=f"cells {relation}",
        )
        ax.add_collection(symbols, autolim=False)


def relation_matrix_figure(model: TaskConstraints, title: str = "") -> Figure:
    """Draw every STTC of ``model`` as a cell of an actions x actions matrix."""
    groups = matrix_order(model)
    actions = [a for _, members in groups for a in members]
    n = len(actions)
    cells = _cells(model)
    # A relation above its converse: the legend fills its columns top-down.
    used = [r for r in _PAIRED if r in set(cells.values())]
    columns = max(1, (len(used) + 1) // 2)
    # A grid that fits a page while the symbols fit their cells; a larger task's grows,
    # up to where its cells carry only colour.
    cell = min(_CELL, max(_TEXT_CELL, _FIT / max(n, 1)))
    if n * cell > _MAX_GRID:
        cell = max(_SMALLEST, _MAX_GRID / n)
    title = title or (
        f"Relation matrix: row a, column b holds the STTC 'a relation b' "
        f"({len(model.sttcs)} STTCs)"
    )
    names = max((text_width(a, LABEL_PT) for a in actions), default=0.0) + _PAD
    grid = max(n * cell, 0.1)
    left, top = names + 0.1, names + 0.55  # the names, the title above the columns'
    width = max(
        left + grid + 0.5,  # the subtask tags right of the grid
        2 * _PAD + text_width(title, 10.0),
        2 * _PAD + columns * _LEGEND_COLUMN,
    )
    height = top + grid + 0.2 + _LEGEND_H
    figure = Figure(figsize=(width, height))
    ax = figure.add_axes(
        (left / width, (height - top - grid) / height, grid / width, grid / height)
    )
    figure.text(_PAD / width, 1 - 0.25 / height, title, ha="left", va="center", fontsize=10)
    if not actions:
        ax.set_axis_off()
        ax.text(0.5, 0.5, "no actions", ha="center", va="center", transform=ax.transAxes)
        return figure
    image = [
        [
            _DIAGONAL
            if a == b
            else to_rgb(RELATION_COLOURS[cells[a, b]])
            if (a, b) in cells
            else _BLANK
            for b in actions
        ]
        for a in actions
    ]
    ax.imshow(image, interpolation="nearest", extent=(0, n, n, 0), aspect="auto")
    if cell >= _TEXT_CELL:
        _draw_symbols(figure, ax, actions, cells)
    ax.set_xlim(0, n)
    ax.set_ylim(n, 0)
    ticks = [k + 0.5 for k in range(n)]
    ax.set_xticks(ticks, actions, rotation=90, fontsize=LABEL_PT)
    ax.set_yticks(ticks, actions, fontsize=LABEL_PT)
    ax.xaxis.tick_top()
    ax.tick_params(length=0, pad=2)
    colours = palette(max(i for i, _ in groups) + 1)
    colour_of = {a: colours[i] for i, members in groups for a in members}
    for label in (*ax.get_xticklabels(), *ax.get_yticklabels()):
        label.set_color(colour_of[label.get_text()])
    # Lines between the subtasks, and each subtask's name right of its rows.
    start = 0
    for i, members in groups:
        if not members:  # a subtask whose actions all came earlier (a hand-edited file)
            continue
        end = start + len(members)
        if start:
            ax.axhline(start, color="0.25", linewidth=1.0)
            ax.axvline(start, color="0.25", linewidth=1.0)
        ax.text(
            n + 0.1 / cell,
            (start + end) / 2,
            f"S{i + 1}",
            ha="left",
            va="center",
            fontsize=LABEL_PT + 1,
            fontweight="bold",
            color=colour_of[members[0]],
            gid="subtask",
        )
        start = end
    for spine in ax.spines.values():
        spine.set_color("0.25")
    figure.legend(
        handles=[
            Patch(facecolor=RELATION_COLOURS[r], edgecolor="0.6", label=f"{SYMBOLS[r]} {r}")
            for r in used
        ],
        loc="lower left",
        ncols=columns,
        fontsize=LABEL_PT,
        frameon=False,
        bbox_to_anchor=(_PAD / width, 0.1 / height),
        handlelength=1.2,
        columnspacing=1.0,
    )
    return figure
