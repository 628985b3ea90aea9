"""Precision and recall against a swept parameter, per dataset and method."""

from __future__ import annotations

import matplotlib as mpl

mpl.use("Agg")  # files only

import pandas as pd
from matplotlib.figure import Figure

__all__ = ["sweep_figure"]

_STYLE = {"apkm": "-", "symbolic": "--"}
_COLOUR = {"precision": "tab:blue", "recall": "tab:orange"}  # each drawn in this order
_COLUMNS = 5


def sweep_figure(table: pd.DataFrame, parameter: str, epsilon: float) -> Figure:
    """One panel per dataset: precision and recall of each method against ``parameter``.

    ``table`` has the columns dataset, method, ``parameter``, precision, recall,
    subtasks_correct and precedences_correct; a dot marks the values where both are
    right (a correct learning scenario).
    """
    datasets = sorted(table["dataset"].unique())
    # Rows of at most _COLUMNS panels: a task at its noise levels fits in one.
    columns = min(_COLUMNS, len(datasets))
    rows_of = -(-len(datasets) // columns)
    figure = Figure(figsize=(5.2 * columns, 3.8 * rows_of), layout="constrained")
    grid = figure.subplots(rows_of, columns, squeeze=False).ravel()
    for ax in grid[len(datasets) :]:
        ax.set_visible(False)
    for ax, dataset in zip(grid, datasets, strict=False):
        rows = table[table["dataset"] == dataset]
        for method, unsorted in rows.groupby("method", sort=True):
            style = _STYLE.get(str(method), ":")
            group = unsorted.sort_values(parameter)
            for metric, colour in _COLOUR.items():
                ax.plot(
                    group[parameter],
                    group[metric],
                    style,
                    color=colour,
                    label=f"{metric} ({method})",
                )
            right = group[
                group["subtasks_correct"].astype(bool) & group["precedences_correct"].astype(bool)
            ]
            ax.plot(right[parameter], right["precision"], "o", color="tab:blue", markersize=3)
        ax.set_title(
            f"{dataset}\n(epsilon {epsilon} s; dots: subtasks and precedences right)", fontsize=9
        )
        ax.set_xlabel(parameter)
        ax.set_ylim(0, 1.05)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower left")
    return figure
