"""How the constraint graph looks: colours, font sizes, spacings, and measuring text.

Sizes are in inches, and one data unit of the figure is one inch. Every piece of the
graph (an action, a subtask, a label) is measured as a :class:`Box`, so that the layout
can tell where names and labels would overlap before anything is drawn.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Final

import matplotlib as mpl

mpl.use("Agg")  # files only: no display is needed or wanted

from matplotlib.colors import to_hex
from matplotlib.font_manager import FontProperties
from matplotlib.textpath import TextToPath

from pipeline.model.relations.allen import Relation

__all__ = [
    "BOLD",
    "BOW",
    "BOW_STEP",
    "GAP",
    "HEAD_H",
    "LABEL_PT",
    "LANE_GAP",
    "LEGEND_LINE",
    "MAX_SIDE",
    "NAME_PT",
    "NODE_H",
    "NODE_PAD",
    "PAD",
    "RELATION_COLOURS",
    "SLOT_GAP",
    "STACK_GAP",
    "TITLE_H",
    "TITLE_PT",
    "TRACK",
    "Box",
    "counted",
    "palette",
    "text_width",
]

# Converse pairs share a hue, the base relation darker; the ordering ones stay pale:
# they are most of the STTCs and tie nothing.
RELATION_COLOURS: Final[dict[Relation, str]] = {
    "before": "#dce6f2", "after": "#f2e6d8",
    "meets": "#74c476", "met_by": "#c7e9c0",
    "overlaps": "#fd8d3c", "overlapped_by": "#fdd0a2",
    "starts": "#9e9ac8", "started_by": "#dadaeb",
    "during": "#fb6a4a", "contains": "#fcbba1",
    "finishes": "#e6c229", "finished_by": "#f7e9a8",
    "equals": "#b0b0b0",
}  # fmt: skip

NAME_PT: Final = 8.0  # font size of action names
LABEL_PT: Final = 7.0  # of relation labels
NODE_H: Final = 0.3
NODE_PAD: Final = 0.1  # either side of a name inside its box
SLOT_GAP: Final = 0.7  # between neighbours of a lane: room for a relation label
LANE_GAP: Final = 0.8  # between lane centres: room for labels of arrows across
PAD: Final = 0.15  # inside a subtask box
TITLE_H: Final = 0.3  # the subtask's name at the top of its box
STACK_GAP: Final = 0.45  # between subtask boxes
TRACK: Final = 0.18  # between the precedence arrows in the left margin
BOW: Final = 0.2  # how far an arrow to a lane's next but one bends out of the lane
BOW_STEP: Final = 0.08  # and further for each action it passes
HEAD_H: Final = 0.35  # the figure's title
LEGEND_LINE: Final = 0.2
TITLE_PT: Final = NAME_PT + 1  # a subtask's name, in bold
BOLD: Final = 1.12  # how much wider bold text is than text_width's regular
MAX_SIDE: Final = 100.0  # inches; beyond that (hundreds of actions) the figure shrinks
GAP: Final = 0.03  # between an arrow's ends and the boxes it joins
_TEXT: Final = TextToPath()
_MEASURED_SLACK: Final = 1.06  # Agg's hinted text is a few % wider than its outline


@dataclass(frozen=True, slots=True)
class Box:
    """An axis-aligned rectangle: centre ``(x, y)``, width and height (inches)."""

    x: float
    y: float
    w: float
    h: float

    @property
    def left(self) -> float:
        """The left edge."""
        return self.x - self.w / 2

    @property
    def top(self) -> float:
        """The top edge."""
        return self.y + self.h / 2

    @property
    def bottom(self) -> float:
        """The bottom edge."""
        return self.y - self.h / 2

    def overlaps(self, other: Box) -> bool:
        """Whether the two share more than an edge.

        >>> Box(0, 0, 2, 2).overlaps(Box(1.4, 0, 1, 1))
        True
        >>> Box(0, 0, 2, 2).overlaps(Box(2, 0, 2, 2))
        False
        """
        return (
            abs(self.x - other.x) * 2 < self.w + other.w
            and abs(self.y - other.y) * 2 < self.h + other.h
        )


@cache
def text_width(text: str, points: float) -> float:
    """The width in inches of ``text`` at ``points``, as Agg draws it (about).

    >>> round(text_width("hold cup", 8.0), 2)
    0.51
    """
    width, _, _ = _TEXT.get_text_width_height_descent(
        text, FontProperties(size=points), ismath=False
    )
    return width / 72 * _MEASURED_SLACK


def counted(n: int, noun: str) -> str:
    """``n noun`` or ``n nouns``.

    >>> counted(1, "subtask"), counted(3, "subtask")
    ('1 subtask', '3 subtasks')
    """
    return f"{n} {noun}{'' if n == 1 else 's'}"


def palette(n: int) -> list[str]:
    """The colours of ``n`` subtasks, by index (matplotlib's tab10, repeated)."""
    colours = [to_hex(c) for c in mpl.colormaps["tab10"].colors]  # type: ignore[attr-defined]
    return [colours[i % len(colours)] for i in range(n)]
