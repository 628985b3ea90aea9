"""The evaluation's figures draw the statistics of the table, computed by hand here."""

from __future__ import annotations

import io

import numpy as np
import pandas as pd
import pytest
from matplotlib.collections import PolyCollection

from pipeline.plots.evaluation import (
    correct_scenarios_figure,
    curve_statistics,
    learning_curve_figure,
    parameter_sweep_figure,
)


def table() -> pd.DataFrame:
    """Two scenarios x two steps x two methods with known values."""
    rows = []
    precision = {("apkm", 1): (0.5, 1.0), ("apkm", 2): (1.0, 1.0)}
    precision |= {("symbolic", 1): (0.2, 0.4), ("symbolic", 2): (0.6, 0.8)}
    for (method, step), values in precision.items():
        for scenario, p in enumerate(values):
            rows.append(
                {
                    "scenario": scenario,
                    "step": step,
                    "method": method,
                    "precision": p,
                    "recall": 1.0,
                    "correct_scenario": (method == "apkm" and step == 2) or scenario == 1,
                }
            )
    return pd.DataFrame(rows)


def test_curve_statistics_are_the_hand_computed_means_stds_and_counts() -> None:
    stats = curve_statistics(table()).set_index(["method", "step"])
    assert stats.loc[("apkm", 1), "precision_mean"] == pytest.approx(0.75)
    assert stats.loc[("apkm", 1), "precision_std"] == pytest.approx(0.25)
    assert stats.loc[("symbolic", 2), "precision_mean"] == pytest.approx(0.7)
    assert stats.loc[("symbolic", 2), "precision_std"] == pytest.approx(0.1)
    assert stats.loc[("apkm", 2), "recall_std"] == 0.0
    assert stats.loc[("apkm", 2), "correct"] == 2
    assert stats.loc[("symbolic", 1), "correct"] == 1
    assert set(stats["scenarios"]) == {2}


def test_the_learning_curve_draws_the_means_and_one_std_bands() -> None:
    figure = learning_curve_figure(table(), "pouring")
    [ax] = figure.axes
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert set(lines) == {
        "precision (APKM)",
        "recall (APKM)",
        "precision (symbolic baseline)",
        "recall (symbolic baseline)",
    }
    assert np.asarray(lines["precision (APKM)"].get_ydata()).tolist() == [0.75, 1.0]
    assert np.asarray(lines["precision (symbolic baseline)"].get_ydata()) == pytest.approx(
        [0.3, 0.7]
    )
    bands = [c for c in ax.collections if isinstance(c, PolyCollection)]
    assert len(bands) == 4
    # The APKM precision band at step 1 spans mean -+ std = 0.5 .. 1.0.
    ys = np.asarray(bands[0].get_paths()[0].vertices)[:, 1].tolist()
    assert min(ys) == pytest.approx(0.5)
    assert max(ys) == pytest.approx(1.0)
    figure.savefig(io.BytesIO(), format="svg")


def test_correct_scenarios_get_one_panel_per_dataset() -> None:
    figure = correct_scenarios_figure({"motor": table(), "muesli": table()})
    assert [ax.get_title().split(":")[0] for ax in figure.axes] == ["motor", "muesli"]
    lines = {line.get_label(): line for line in figure.axes[0].get_lines()}
    assert np.asarray(lines["APKM"].get_ydata()).tolist() == [1, 2]
    assert np.asarray(lines["symbolic baseline"].get_ydata()).tolist() == [1, 1]
    figure.savefig(io.BytesIO(), format="png")


def test_the_sweep_figure_draws_the_final_figures_against_the_parameter() -> None:
    # Given in an unsorted order: the lines run along the parameter all the same.
    sweep = pd.DataFrame(
        {
            "tau": [0.9, 0.5, 0.9, 0.5],
            "method": ["apkm", "apkm", "symbolic", "symbolic"],
            "step": [6] * 4,
            "scenarios": [3] * 4,
            "precision_mean": [1.0, 0.8, 0.9, 0.7],
            "precision_std": [0.0, 0.1, 0.05, 0.2],
            "recall_mean": [1.0] * 4,
            "recall_std": [0.0] * 4,
            "correct": [3, 1, 2, 0],
        }
    )
    figure = parameter_sweep_figure(sweep, "tau", "pouring")
    scores, correct = figure.axes
    assert scores.get_title() == "pouring: after 6 demonstrations (bands: one std)"
    assert correct.get_title() == "pouring: correct learning scenarios of 3"
    lines = {line.get_label(): line for line in scores.get_lines()}
    assert np.asarray(lines["precision (APKM)"].get_xdata()).tolist() == [0.5, 0.9]
    assert np.asarray(lines["precision (APKM)"].get_ydata()).tolist() == [0.8, 1.0]
    assert np.asarray(lines["precision (symbolic baseline)"].get_ydata()).tolist() == [0.7, 0.9]
    bands = [c for c in scores.collections if isinstance(c, PolyCollection)]
    assert len(bands) == 4
    # The symbolic precision band at tau 0.5 spans 0.7 -+ 0.2.
    ys = np.asarray(bands[2].get_paths()[0].vertices)
    at_start = ys[np.isclose(ys[:, 0], 0.5), 1]
    assert min(at_start) == pytest.approx(0.5)
    assert max(at_start) == pytest.approx(0.9)
    counts = {line.get_label(): line for line in correct.get_lines()}
    assert np.asarray(counts["APKM"].get_ydata()).tolist() == [1, 3]
    assert np.asarray(counts["symbolic baseline"].get_ydata()).tolist() == [0, 2]
    figure.savefig(io.BytesIO(), format="svg")
