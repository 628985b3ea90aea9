"""The evaluation's report: learning curves, correct scenarios and final figures.

Reads one or more folders written by ``ttm-pipe evaluate`` (:mod:`pipeline.io.evaluation`:
``evaluation.json`` and the finished ``evaluation.parquet``), one dataset each, and
writes into an output folder:

- ``learning_curve_<dataset>.png`` and ``.svg``: mean precision and recall with bands
  of one std against the number of demonstrations, both methods
  (:func:`~pipeline.plots.evaluation.learning_curve_figure`);
- ``correct_scenarios.png`` and ``.svg``: correct learning scenarios against the number
  of demonstrations, one panel per dataset
  (:func:`~pipeline.plots.evaluation.correct_scenarios_figure`);
- ``summary.csv``: the final figures
  (:func:`~pipeline.stages.evaluation_report.summary.final_figures`) of every dataset;
- ``comparison.csv``: for every dataset evaluated with both methods, the one against the
  other at every step, and where significantly
  (:func:`~pipeline.stages.evaluation_report.summary.method_comparison`); none when no
  dataset has two methods;
- a noise sweep, when evaluations of one task were made at two or more annotation-noise
  levels (:func:`~pipeline.stages.evaluation_report.summary.noise_sweep`): ``noise_sweep.csv``,
  each evaluation's last step against its truth's boundary sigma, and
  ``noise_sweep.png`` and ``.svg``
  (:func:`~pipeline.plots.evaluation.noise_sweep_figure`); none of them otherwise;
- ``report.html``, last: one self-contained page with each run's inputs and parameters,
  the figures as PNG data URIs, the tables of final figures, of the methods compared and
  of the noise sweep.

A dataset is named by the truth's task that ``evaluation.json`` records, else by its
folder; datasets of the same name (the noise levels of one task among them) are told
apart by their folders. The same inputs give the same bytes
(:mod:`pipeline.stages.htmlreport`).

The package holds the run that reads the folders and writes the files; its parts are
the figures' numbers (:mod:`~pipeline.stages.evaluation_report.summary`) and the page's
sections (:mod:`~pipeline.stages.evaluation_report.html`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import pandas as pd

from pipeline.io.atomic import atomic_output
from pipeline.io.evaluation_folder import EvaluationRun, read_evaluation_folder
from pipeline.plots.evaluation import (
    correct_scenarios_figure,
    learning_curve_figure,
    noise_sweep_figure,
)
from pipeline.stages.evaluation_report.html import (
    comparison_html,
    final_html,
    inputs_html,
    noise_html,
)
from pipeline.stages.evaluation_report.summary import (
    COMPARISON_COLUMNS,
    SUMMARY_COLUMNS,
    final_figures,
    method_comparison,
    noise_sweep,
)
from pipeline.stages.htmlreport import (
    figures_html,
    page,
    png_bytes,
    safe_name,
    svg_bytes,
)

__all__ = [
    "COMPARISON_FILE",
    "NOISE_SWEEP_FILE",
    "REPORT_FILE",
    "SUMMARY_FILE",
    "EvaluationReportResult",
    "evaluation_report",
]

SUMMARY_FILE: Final = "summary.csv"
COMPARISON_FILE: Final = "comparison.csv"
REPORT_FILE: Final = "report.html"
NOISE_SWEEP_FILE: Final = "noise_sweep.csv"
_NOISE_SWEEP_STEM: Final = "noise_sweep"


@dataclass(frozen=True, slots=True)
class EvaluationReportResult:
    """What an evaluation report wrote.

    Attributes:
        html: ``report.html``.
        summary: ``summary.csv``.
        figures: The PNG and SVG files, in the order the report shows them.
        datasets: The datasets' names, in the order of the runs given.
        final: The rows of ``summary.csv``
            (:func:`~pipeline.stages.evaluation_report.summary.final_figures`, with ``dataset``).
        noise_sweep: ``noise_sweep.csv``; ``None`` when no task has two noise levels.
        sweep: Its rows (:func:`~pipeline.stages.evaluation_report.summary.noise_sweep`);
            ``None`` with it.
        comparison: ``comparison.csv``; ``None`` when no dataset has two methods.
        compared: Its rows
            (:func:`~pipeline.stages.evaluation_report.summary.method_comparison`, with
            ``dataset``); ``None`` with it.
    """

    html: Path
    summary: Path
    figures: tuple[Path, ...]
    datasets: tuple[str, ...]
    final: pd.DataFrame
    noise_sweep: Path | None = None
    sweep: pd.DataFrame | None = None
    comparison: Path | None = None
    compared: pd.DataFrame | None = None


def _names(runs: Sequence[EvaluationRun]) -> list[str]:
    """Each run's name; where names clash, the folders', then numbered."""
    names = [r.name for r in runs]
    names = [
        r.folder.resolve().name if names.count(n) > 1 else n
        for r, n in zip(runs, names, strict=True)
    ]
    unique: list[str] = []
    for n in names:
        k, name = 1, n
        while name in unique:
            k += 1
            name = f"{n} ({k})"
        unique.append(name)
    return unique


def evaluation_report(runs: Sequence[Path], output_dir: Path) -> EvaluationReportResult:
    """Write the figures, ``summary.csv`` and ``report.html`` of evaluations.

    With a dataset evaluated with both methods, also ``comparison.csv``; with
    evaluations of a task at two or more noise levels, ``noise_sweep.csv``,
    ``noise_sweep.png`` and ``noise_sweep.svg``
    (:func:`~pipeline.stages.evaluation_report.summary.noise_sweep`).

    Args:
        runs: Output folders of ``ttm-pipe evaluate``, one dataset each (at least one).
        output_dir: Folder to write into (made if missing; may be a run's own folder);
            other files in it are kept.

    Raises:
        InputError: A folder holds no finished evaluation, or its files (or a truth's
            noise, :func:`~pipeline.stages.evaluation_report.summary.noise_level`) are unreadable.
        ValueError: ``runs`` is empty (a bug of the caller).
        OutputError: A file cannot be written.
    """
    if not runs:
        msg = "an evaluation report needs at least one evaluation"
        raise ValueError(msg)
    read = [read_evaluation_folder(Path(folder)) for folder in runs]
    names = _names(read)
    tables = dict(zip(names, (r.table for r in read), strict=True))

    pictures: list[tuple[str, str, bytes, bytes]] = []  # stem, caption, PNG, SVG
    for name, scores in tables.items():
        figure = learning_curve_figure(scores, name)
        caption = f"{name}: mean precision and recall against the number of demonstrations"
        stem = f"learning_curve_{safe_name(name)}"
        pictures.append((stem, caption, png_bytes(figure), svg_bytes(figure)))
    figure = correct_scenarios_figure(tables)
    caption = "Correct learning scenarios (subtasks and precedences right), per dataset"
    pictures.append(("correct_scenarios", caption, png_bytes(figure), svg_bytes(figure)))

    final = pd.concat(
        [final_figures(scores).assign(dataset=name) for name, scores in tables.items()],
        ignore_index=True,
    )[list(SUMMARY_COLUMNS)]
    comparisons = [method_comparison(scores) for scores in tables.values()]
    compared = pd.concat(
        [c.assign(dataset=name) for name, c in zip(names, comparisons, strict=True)],
        ignore_index=True,
    )[list(COMPARISON_COLUMNS)]
    sweep = noise_sweep(read, comparisons)
    noise: tuple[bytes, bytes] | None = None  # PNG, SVG
    if len(sweep):
        figure = noise_sweep_figure(sweep)
        noise = (png_bytes(figure), svg_bytes(figure))

    written: list[Path] = []
    shown = [(stem, png, svg) for stem, _, png, svg in pictures]
    if noise is not None:
        shown.append((_NOISE_SWEEP_STEM, *noise))
    for stem, png, svg in shown:
        for suffix, data in ((".png", png), (".svg", svg)):
            with atomic_output(output_dir / f"{stem}{suffix}") as tmp:
                tmp.write_bytes(data)
            written.append(output_dir / f"{stem}{suffix}")
    summary = output_dir / SUMMARY_FILE
    with atomic_output(summary) as tmp:
        final.to_csv(tmp, index=False, float_format="%.6f", lineterminator="\n")
    comparison = None
    if len(compared):
        comparison = output_dir / COMPARISON_FILE
        with atomic_output(comparison) as tmp:
            compared.to_csv(tmp, index=False, lineterminator="\n")
    sweep_file = None
    if noise is not None:
        sweep_file = output_dir / NOISE_SWEEP_FILE
        # the sigma as recorded (0.05, not 0.050000); the figures to 6 decimals
        text = sweep.assign(boundary=[repr(float(b)) for b in sweep["boundary"]])
        with atomic_output(sweep_file) as tmp:
            text.to_csv(tmp, index=False, float_format="%.6f", lineterminator="\n")
    sections = [
        "<h1>Learning scenarios</h1>",
        *(inputs_html(name, run) for name, run in zip(names, read, strict=True)),
        figures_html([(f"{s}.png", c, png) for s, c, png, _ in pictures], "Figures"),
        final_html(final),
        *([comparison_html(compared)] if comparison is not None else []),
        *([noise_html(sweep, f"{_NOISE_SWEEP_STEM}.png", noise[0])] if noise is not None else []),
    ]
    html = output_dir / REPORT_FILE
    with atomic_output(html) as tmp:  # last: the set is complete
        tmp.write_text(page("ttm-pipe evaluation", sections), encoding="utf-8")
    return EvaluationReportResult(
        html=html,
        summary=summary,
        figures=tuple(written),
        datasets=tuple(names),
        final=final,
        noise_sweep=sweep_file,
        sweep=sweep if sweep_file is not None else None,
        comparison=comparison,
        compared=compared if comparison is not None else None,
    )
