"""The evaluation's figures: learning curves over the steps of the learning scenarios.

Both take the evaluation table (one row per scenario, step and method; the columns of
:meth:`pipeline.model.evaluation.learning.StepResult.metrics`), as the paper draws them:

- :func:`learning_curve_figure`: mean precision and recall over the scenarios against
  the number of demonstrations, with a band of one standard deviation, both methods on
  one figure (the paper's figure on its synthetic dataset);
- :func:`correct_scenarios_figure`: how many scenarios are correct learning scenarios
  (subtasks and precedences right) against the number of demonstrations, both methods,
  one panel per dataset (the paper's comparison of its two datasets).

:func:`parameter_sweep_figure` draws the final figures of several evaluations that
differ in one parameter (``ttm-pipe evaluate --sweep``) against that parameter;
:func:`noise_sweep_figure` those of evaluations of one task at several annotation-noise
levels (``ttm-pipe evaluation-report``) against the boundary sigma, one row per task.
"""

from __future__ import annotations

from collections.abc import Mapping

import matplotlib as mpl

mpl.use("Agg")  # files only

import pandas as pd
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

__all__ = [
    "correct_scenarios_figure",
    "curve_statistics",
    "learning_curve_figure",
    "noise_sweep_figure",
    "parameter_sweep_figure",
]

_STYLE = {"apkm": "-", "symbolic": "--"}
_LABEL = {"apkm": "APKM", "symbolic": "symbolic baseline"}
_COLOUR = {"precision": "tab:blue", "recall": "tab:orange"}


def curve_statistics(table: pd.DataFrame) -> pd.DataFrame:
    """Per method and step: mean and std of precision and recall, and correct scenarios.

    The standard deviation is the population one (ddof 0): with one scenario it is 0,
    not undefined.

    >>> t = pd.DataFrame(
    ...     {
    ...         "scenario": [0, 1],
    ...         "step": [1, 1],
    ...         "method": ["apkm"] * 2,
    ...         "precision": [0.5, 1.0],
    ...         "recall": [1.0, 1.0],
    ...         "correct_scenario": [False, True],
    ...     }
    ... )
    >>> row = curve_statistics(t).iloc[0]
    >>> float(row["precision_mean"]), float(row["precision_std"]), int(row["correct"])
    (0.75, 0.25, 1)
    """
    grouped = table.groupby(["method", "step"], sort=True)
    stats = grouped.agg(
        precision_mean=("precision", "mean"),
        precision_std=("precision", lambda s: float(s.std(ddof=0))),
        recall_mean=("recall", "mean"),
        recall_std=("recall", lambda s: float(s.std(ddof=0))),
        correct=("correct_scenario", "sum"),
        scenarios=("scenario", "nunique"),
    )
    stats["correct"] = stats["correct"].astype(int)
    return stats.reset_index()


def learning_curve_figure(table: pd.DataFrame, title: str) -> Figure:
    """Mean precision and recall +- one std against the number of demonstrations."""
    stats = curve_statistics(table)
    figure = Figure(figsize=(6.4, 4.0), layout="constrained")
    ax = figure.subplots()
    for method, rows in stats.groupby("method", sort=True):
        style = _STYLE.get(str(method), ":")
        for metric, colour in _COLOUR.items():
            mean, std = rows[f"{metric}_mean"], rows[f"{metric}_std"]
            label = f"{metric} ({_LABEL.get(str(method), method)})"
            ax.plot(rows["step"], mean, style, color=colour, label=label)
            ax.fill_between(rows["step"], mean - std, mean + std, color=colour, alpha=0.12)
    scenarios = int(stats["scenarios"].max()) if len(stats) else 0
    ax.set_title(f"{title}: {scenarios} learning scenarios (bands: one std)", fontsize=9)
    ax.set_xlabel("demonstrations")
    ax.set_ylim(0, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    return figure


def correct_scenarios_figure(tables: Mapping[str, pd.DataFrame]) -> Figure:
    """Correct learning scenarios against the number of demonstrations, per dataset."""
    names = sorted(tables)
    figure = Figure(figsize=(5.2 * max(1, len(names)), 3.8), layout="constrained")
    axes = figure.subplots(1, max(1, len(names)), squeeze=False)[0]
    for ax, name in zip(axes, names, strict=False):
        stats = curve_statistics(tables[name])
        for method, rows in stats.groupby("method", sort=True):
            ax.plot(
                rows["step"],
                rows["correct"],
                _STYLE.get(str(method), ":"),
                color="tab:green" if method == "apkm" else "tab:gray",
                label=_LABEL.get(str(method), str(method)),
            )
        scenarios = int(stats["scenarios"].max()) if len(stats) else 0
        ax.set_title(f"{name}: correct learning scenarios of {scenarios}", fontsize=9)
        ax.set_xlabel("demonstrations")
        ax.set_ylim(0, max(1, scenarios) * 1.05)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    return figure


def parameter_sweep_figure(table: pd.DataFrame, parameter: str, title: str) -> Figure:
    """Final precision and recall +- one std, and correct scenarios, against ``parameter``.

    ``table`` has one row per value of ``parameter`` and method, with the columns
    ``parameter``, method, step, scenarios, precision_mean, precision_std, recall_mean,
    recall_std and correct (those of :func:`curve_statistics` at the last step). Left
    panel: the means, with bands of one std; right panel: the correct scenarios. A dot
    marks each value evaluated.
    """
    figure = Figure(figsize=(10.4, 3.8), layout="constrained")
    scores, correct = figure.subplots(1, 2)
    for method, unsorted in table.groupby("method", sort=True):
        rows = unsorted.sort_values(parameter)
        style = f"{_STYLE.get(str(method), ':')}o"
        label = _LABEL.get(str(method), str(method))
        for metric, colour in _COLOUR.items():
            mean, std = rows[f"{metric}_mean"], rows[f"{metric}_std"]
            scores.plot(
                rows[parameter],
                mean,
                style,
                color=colour,
                markersize=3,
                label=f"{metric} ({label})",
            )
            scores.fill_between(rows[parameter], mean - std, mean + std, color=colour, alpha=0.12)
        colour = "tab:green" if method == "apkm" else "tab:gray"
        correct.plot(
            rows[parameter], rows["correct"], style, color=colour, markersize=3, label=label
        )
    steps = int(table["step"].max()) if len(table) else 0
    scenarios = int(table["scenarios"].max()) if len(table) else 0
    scores.set_title(f"{title}: after {steps} demonstrations (bands: one std)", fontsize=9)
    scores.set_ylim(0, 1.05)
    correct.set_title(f"{title}: correct learning scenarios of {scenarios}", fontsize=9)
    correct.set_ylim(0, max(1, scenarios) * 1.05)
    correct.yaxis.set_major_locator(MaxNLocator(integer=True))
    for ax in (scores, correct):
        ax.set_xlabel(parameter)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    return figure


def noise_sweep_figure(table: pd.DataFrame) -> Figure:
    """Final precision, recall and correct scenarios against the boundary sigma, per task.

    ``table`` has one row per evaluation and method, with the columns task, boundary
    (the std of the truth's boundary noise, seconds), method, demos, scenarios,
    precision_mean, precision_std, recall_mean, recall_std and correct_share (percent of
    the scenarios), all at each evaluation's last step. One row of panels per task,
    sorted: precision with a band of one std, recall with one, and the share of correct
    learning scenarios; both methods on each, in the colours of
    :func:`learning_curve_figure` and :func:`correct_scenarios_figure`. A dot marks each
    evaluation.
    """
    tasks = sorted(str(t) for t in table["task"].unique())
    figure = Figure(figsize=(15.6, 3.8 * max(1, len(tasks))), layout="constrained")
    axes = figure.subplots(max(1, len(tasks)), 3, squeeze=False)
    for (precision, recall, correct), task in zip(axes, tasks, strict=False):
        rows_of_task = table[table["task"] == task]
        for method, unsorted in rows_of_task.groupby("method", sort=True):
            rows = unsorted.sort_values("boundary", kind="stable")
            style = f"{_STYLE.get(str(method), ':')}o"
            label = _LABEL.get(str(method), str(method))
            for ax, metric in ((precision, "precision"), (recall, "recall")):
                mean, std = rows[f"{metric}_mean"], rows[f"{metric}_std"]
                colour = _COLOUR[metric]
                ax.plot(rows["boundary"], mean, style, color=colour, markersize=3, label=label)
                ax.fill_between(rows["boundary"], mean - std, mean + std, color=colour, alpha=0.12)
            correct.plot(
                rows["boundary"],
                rows["correct_share"],
                style,
                color="tab:green" if method == "apkm" else "tab:gray",
                markersize=3,
                label=label,
            )
        steps = sorted({int(s) for s in rows_of_task["demos"]})
        after = f"after {steps[0]}" if len(steps) == 1 else f"after {steps[0]}-{steps[-1]}"
        precision.set_title(
            f"{task}: precision {after} demonstrations (band: one std)", fontsize=9
        )
        recall.set_title(f"{task}: recall {after} demonstrations (band: one std)", fontsize=9)
        correct.set_title(f"{task}: correct learning scenarios (%)", fontsize=9)
        for ax in (precision, recall):
            ax.set_ylim(0, 1.05)
        correct.set_ylim(0, 105)
        for ax in (precision, recall, correct):
            ax.set_xlabel("boundary sigma (s)")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="lower left")
    return figure
