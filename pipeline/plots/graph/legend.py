"""The graph's legend: what its three kinds of arrow mean."""

from __future__ import annotations

import matplotlib as mpl

mpl.use("Agg")  # files only: no display is needed or wanted

from matplotlib.lines import Line2D

__all__ = ["legend_entries"]


def legend_entries() -> list[Line2D]:
    """The legend's lines, top-down: tying arrows, before-arrows, precedences."""
    return [
        Line2D([], [], color="black", linewidth=1.2, label="ties a subtask: read u relation v"),
        Line2D(
            [],
            [],
            color="0.45",
            linestyle="--",
            linewidth=0.9,
            label="before (left out where a chain of the drawn ones implies it)",
        ),
        Line2D(
            [],
            [],
            color="0.3",
            linewidth=3.0,
            label="subtask precedence: every action of one before every action of the other",
        ),
    ]
