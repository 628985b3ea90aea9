"""``ttm-pipe evaluate --sweep``: the same learning scenarios over a grid of one parameter.

Each value of the grid is a whole evaluation (:func:`~pipeline.stages.evaluate.evaluate`)
into its own folder, ``DIR/<parameter>=<value>/``, so each point resumes on its own and
holds its own report. Then ``DIR/sweep.csv`` gathers the last step's figures of every
point and method, and ``DIR/sweep.png`` and ``.svg`` draw them against the parameter
(:func:`~pipeline.plots.evaluation.parameter_sweep_figure`).

tau and epsilon change only the inference of each step, min-std the GMMs' fits; every
point learns from scratch all the same (the scenarios' draws are the same at every
point: they depend on the seed alone).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Final, Literal

import pandas as pd

from pipeline.errors import UsageError
from pipeline.io.atomic import atomic_output
from pipeline.plots.evaluation import parameter_sweep_figure
from pipeline.stages.evaluate import EvaluateOptions, EvaluateResult, evaluate
from pipeline.stages.evaluation_report.summary import SCORE_COLUMNS
from pipeline.stages.htmlreport import png_bytes, svg_bytes
from pipeline.stages.sweep import parse_grid

__all__ = [
    "PARAMETERS",
    "EvaluateSweepResult",
    "ParameterGrid",
    "SweptParameter",
    "evaluate_sweep",
    "parse_sweep",
]

SweptParameter = Literal["tau", "epsilon", "min_std"]
"""The parameters a sweep can vary (fields of :class:`EvaluateOptions`)."""

PARAMETERS: Final[dict[str, SweptParameter]] = {
    "tau": "tau",
    "epsilon": "epsilon",
    "min-std": "min_std",
}
"""The parameters by their option names."""


@dataclass(frozen=True, slots=True)
class ParameterGrid:
    """The values of one parameter to evaluate at.

    Attributes:
        parameter: The field of :class:`EvaluateOptions` that varies.
        settings: Its values, in the order given, each once.
    """

    parameter: SweptParameter
    settings: tuple[float, ...]

    @property
    def option(self) -> str:
        """The parameter's option name (``min-std``)."""
        return self.parameter.replace("_", "-")

    def folder(self, value: float) -> str:
        """The name of the folder of one point: ``<option>=<value>``.

        >>> ParameterGrid("min_std", (0.01,)).folder(0.01)
        'min-std=0.01'
        """
        return f"{self.option}={value!r}"

    def options_at(self, options: EvaluateOptions, value: float) -> EvaluateOptions:
        """``options`` with the parameter set to ``value``.

        >>> ParameterGrid("epsilon", (0.2,)).options_at(EvaluateOptions(), 0.2).epsilon
        0.2
        """
        match self.parameter:
            case "tau":
                return replace(options, tau=value)
            case "epsilon":
                return replace(options, epsilon=value)
            case "min_std":
                return replace(options, min_std=value)


def parse_sweep(text: str) -> ParameterGrid:
    """Parse ``--sweep``: ``<parameter>=<grid>``, the grid as ``ttm-pipe sweep`` takes it.

    >>> parse_sweep("tau=0.5:0.6:0.05")
    ParameterGrid(parameter='tau', settings=(0.5, 0.55, 0.6))
    >>> parse_sweep("min-std=0.01,0.02").folder(0.02)
    'min-std=0.02'

    Raises:
        UsageError: Another parameter, a bad grid, or a value given twice.
    """
    name, sep, grid = text.partition("=")
    name = name.strip()
    if not sep or name.replace("_", "-") not in PARAMETERS:
        known = ", ".join(f"{p}=GRID" for p in PARAMETERS)
        msg = f"--sweep takes {known}; got {text!r}"
        raise UsageError(msg)
    try:
        values = parse_grid(grid.strip())
    except UsageError as err:
        msg = f"--sweep {name}: {err}"
        raise UsageError(msg) from None
    if twice := sorted({v for v in values if values.count(v) > 1}):
        msg = f"--sweep {name}: the grid holds {twice[0]!r} twice"
        raise UsageError(msg)
    return ParameterGrid(PARAMETERS[name.replace("_", "-")], values)


@dataclass(frozen=True, slots=True)
class EvaluateSweepResult:
    """What a sweep wrote.

    Attributes:
        table: ``sweep.csv``.
        figures: ``sweep.png`` and ``sweep.svg``.
        points: Per value of the grid, in its order, the evaluation's result.
        rows: The rows of ``sweep.csv``.
    """

    table: Path
    figures: tuple[Path, Path]
    points: tuple[EvaluateResult, ...]
    rows: pd.DataFrame


def _rows(
    grid: ParameterGrid, value: float, result: EvaluateResult, scenarios: int
) -> list[dict[str, object]]:
    return [
        {
            grid.parameter: value,
            "method": f.method,
            "step": result.demos,
            "scenarios": scenarios,
            "precision_mean": f.precision,
            "precision_std": f.precision_std,
            "recall_mean": f.recall,
            "recall_std": f.recall_std,
            "correct": f.correct,
        }
        for f in result.final
    ]


def evaluate_sweep(  # noqa: PLR0913 - keyword-only execution settings, as evaluate's
    dataset: Path | str,
    truth: Path | str,
    output_dir: Path | str,
    grid: ParameterGrid,
    options: EvaluateOptions | None = None,
    *,
    jobs: int | None = None,
    scheduler: str | None = None,
    restart: bool = False,
    show_progress: bool = True,
    on_point: Callable[[str, EvaluateResult], None] | None = None,
) -> EvaluateSweepResult:
    """Evaluate at every value of ``grid``; write the points, ``sweep.csv`` and the figure.

    Args:
        dataset: As for :func:`~pipeline.stages.evaluate.evaluate`.
        truth: As for :func:`~pipeline.stages.evaluate.evaluate`.
        output_dir: Folder for one folder per point, ``sweep.csv``, ``sweep.png`` and
            ``sweep.svg``.
        grid: The parameter and its values; ``options``' own value of it is not used.
        options: The other parameters, the same at every point.
        jobs: As for :func:`~pipeline.stages.evaluate.evaluate`, at each point.
        scheduler: As for :func:`~pipeline.stages.evaluate.evaluate`.
        restart: Start every point over.
        show_progress: Show each point's progress bar on stderr (if it is a terminal).
        on_point: Called with the point's folder name and result as each one finishes.

    Raises:
        UsageError: A value of the grid is out of range (before any point runs), or
            as :func:`~pipeline.stages.evaluate.evaluate` raises it.
        InputError: As :func:`~pipeline.stages.evaluate.evaluate` raises it.
        OutputError: A file cannot be written.
    """
    options = options or EvaluateOptions()
    if not grid.settings:
        msg = f"--sweep {grid.option} names no value"
        raise UsageError(msg)
    points = [grid.options_at(options, v) for v in grid.settings]
    for value, point in zip(grid.settings, points, strict=True):
        try:
            point.check()
        except UsageError as err:
            msg = f"--sweep {grid.folder(value)}: {err.flagged()}"
            raise UsageError(msg) from None
    output_dir = Path(output_dir)
    results, rows = [], []
    for value, point in zip(grid.settings, points, strict=True):
        result = evaluate(
            dataset,
            truth,
            output_dir / grid.folder(value),
            point,
            jobs=jobs,
            scheduler=scheduler,
            restart=restart,
            show_progress=show_progress,
        )
        results.append(result)
        rows += _rows(grid, value, result, point.scenarios)
        if on_point is not None:
            on_point(grid.folder(value), result)
    table = pd.DataFrame(rows, columns=[grid.parameter, *SCORE_COLUMNS])
    csv_path = output_dir / "sweep.csv"
    # the parameter as given (0.0136, not 0.013600); the figures to 6 decimals
    written = table.assign(**{grid.parameter: [repr(v) for v in table[grid.parameter]]})
    with atomic_output(csv_path) as tmp:
        written.to_csv(tmp, index=False, float_format="%.6f", lineterminator="\n")
    figure = parameter_sweep_figure(table, grid.parameter, results[0].task)
    png, svg = output_dir / "sweep.png", output_dir / "sweep.svg"
    for path, data in ((png, png_bytes(figure)), (svg, svg_bytes(figure))):
        with atomic_output(path) as tmp:
            tmp.write_bytes(data)
    return EvaluateSweepResult(csv_path, (png, svg), tuple(results), table)
