"""``ttm-pipe evaluate --sweep``: one evaluation per value, sweep.csv and its figure.

A tiny evaluation (two scenarios of four pouring demonstrations, the planner's of
``test_evaluate``) at two values of tau.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import error_line
from test_evaluate import TRUTH, write_keypoints, write_labels
from typer.testing import Result

from pipeline.errors import UsageError
from pipeline.stages.evaluate_sweep import ParameterGrid, parse_sweep

Cli = Callable[..., Result]

TINY = ("--scenarios", "2", "--demos", "4", "-j", "1")


@pytest.fixture(scope="module")
def keypoints(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_keypoints(write_labels(tmp_path_factory.mktemp("pouring") / "labels", 6))


def final_rows(folder: Path, tau: float) -> list[dict[str, object]]:
    """The last step's figures of an evaluation, from its table by hand."""
    table = pd.read_parquet(folder / "evaluation.parquet")
    last = table[table["step"] == table["step"].max()]
    return [
        {
            "tau": tau,
            "method": method,
            "step": 4,
            "scenarios": 2,
            "precision_mean": group["precision"].mean(),
            "precision_std": np.std(group["precision"].to_numpy()),
            "recall_mean": group["recall"].mean(),
            "recall_std": np.std(group["recall"].to_numpy()),
            "correct": int(group["correct_scenario"].sum()),
        }
        for method, group in last.groupby("method")
    ]


@pytest.mark.slow
def test_a_sweep_of_tau_evaluates_each_value_in_its_own_folder(
    cli: Cli, keypoints: Path, tmp_path: Path
) -> None:
    out = tmp_path / "sweep"
    args = ("evaluate", keypoints, "--truth", TRUTH, "-o", out, *TINY, "--sweep", "tau=0.5,0.95")
    result = cli(*args)
    assert result.exit_code == 0, result.output
    points = [out / "tau=0.5", out / "tau=0.95"]
    for point in points:
        assert {"evaluation.json", "evaluation.parquet", "report.html"} <= {
            p.name for p in point.iterdir()
        }
    lines = result.stderr.splitlines()
    assert lines[0].startswith("evaluate: tau=0.5: 2 scenarios x 4 demonstrations (2 methods) ")
    assert lines[3] == f"evaluate: tau=0.5: report -> {points[0] / 'report.html'}"
    assert lines[-1] == (
        f"evaluate: tau at 2 values -> {out / 'sweep.csv'}, {out / 'sweep.png'}, "
        f"{out / 'sweep.svg'}"
    )
    expected = pd.DataFrame(final_rows(points[0], 0.5) + final_rows(points[1], 0.95))
    got = pd.read_csv(out / "sweep.csv")
    assert list(got.columns) == list(expected.columns)
    assert got[["tau", "method", "step", "scenarios", "correct"]].to_numpy().tolist() == (
        expected[["tau", "method", "step", "scenarios", "correct"]].to_numpy().tolist()
    )
    for column in ("precision_mean", "precision_std", "recall_mean", "recall_std"):
        assert got[column].to_numpy() == pytest.approx(expected[column].to_numpy(), abs=1e-6)
    # A lower tau takes weaker candidates: different models, so different tables.
    assert not pd.read_parquet(points[0] / "evaluation.parquet").equals(
        pd.read_parquet(points[1] / "evaluation.parquet")
    )
    assert (out / "sweep.png").read_bytes().startswith(b"\x89PNG")
    svg = (out / "sweep.svg").read_text(encoding="utf-8")
    assert "<!-- pouring: correct learning scenarios of 2 -->" in svg

    # The same command again: every point is finished, nothing is recomputed.
    again = cli(*args)
    assert again.exit_code == 0, again.output
    assert again.stderr.count("(0 computed, 2 reused, ") == 2
    assert pd.read_csv(out / "sweep.csv").equals(got)


def test_grids_are_parsed_with_the_option_names() -> None:
    assert parse_sweep("epsilon=0.05:0.15:0.05") == ParameterGrid("epsilon", (0.05, 0.1, 0.15))
    grid = parse_sweep("min-std=0.0136,0.03")
    assert grid == ParameterGrid("min_std", (0.0136, 0.03))
    assert grid.folder(0.0136) == "min-std=0.0136"
    with pytest.raises(UsageError, match=r"holds 0\.5 twice"):
        parse_sweep("tau=0.5,0.5")


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (
            ("--sweep", "tau=0.9:0.5:0.1"),
            (
                "error: --sweep tau: a grid is start:stop:step (step > 0) or a list a,b,c; "
                "got '0.9:0.5:0.1'"
            ),
        ),
        (("--sweep", "tau=0.5,1.5"), "error: --sweep tau=1.5: --tau must lie in [0, 1], got 1.5"),
        (
            ("--sweep", "gamma=1,2"),
            "error: --sweep takes tau=GRID, epsilon=GRID, min-std=GRID; got 'gamma=1,2'",
        ),
        (
            ("--sweep", "min-std=0.01", "--min-std", "0.02"),
            "error: --min-std and --sweep min-std=... both set min-std: give one",
        ),
    ],
)
def test_a_bad_grid_is_one_error_line(
    cli: Cli, keypoints: Path, tmp_path: Path, args: tuple[str, ...], expected: str
) -> None:
    out = tmp_path / "sweep"
    line = error_line(cli("evaluate", keypoints, "--truth", TRUTH, "-o", out, *TINY, *args))
    assert line == expected
    assert not out.exists()
