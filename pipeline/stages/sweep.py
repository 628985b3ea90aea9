"""The parameter sweep: inference and scoring over a grid of tau, on fitted datasets.

For each dataset (an ``apkm.json`` with its ``truth.json``) and each method, infer the
constraints at every tau of the grid and score them. The table goes to ``sweep.csv``,
the picture of precision and recall against tau to ``sweep.png``; the README's choice
of the default tau comes from it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.defaults import METHODS
from pipeline.errors import UsageError
from pipeline.io.apkm import read_apkm
from pipeline.io.atomic import atomic_output
from pipeline.io.truth import read_truth
from pipeline.model.constraints.inference import infer_constraints
from pipeline.model.constraints.task import Method
from pipeline.model.evaluation.scoring import score
from pipeline.plots.sweep import sweep_figure
from pipeline.stages.progress import progress_bar

__all__ = ["SweepResult", "parse_grid", "sweep"]


def parse_grid(text: str) -> tuple[float, ...]:
    """Parse ``start:stop:step`` (stop included) or a comma-separated list.

    >>> parse_grid("0.5:0.7:0.1")
    (0.5, 0.6, 0.7)
    >>> parse_grid("0.3,0.9")
    (0.3, 0.9)
    """
    msg = f"a grid is start:stop:step (step > 0) or a list a,b,c; got {text!r}"
    try:
        values = [float(x) for x in text.replace(":", ",").split(",")]
    except ValueError:
        raise UsageError(msg) from None
    if ":" not in text:
        return tuple(values)
    if len(values) != 3 or values[2] <= 0 or values[1] < values[0]:  # noqa: PLR2004
        raise UsageError(msg)
    start, stop, step = values
    count = int(np.floor((stop - start) / step + 1e-9)) + 1
    return tuple(round(start + i * step, 10) for i in range(count))


@dataclass(frozen=True, slots=True)
class SweepResult:
    """What a sweep wrote."""

    table: Path
    picture: Path
    rows: pd.DataFrame


def sweep(  # noqa: PLR0913 - the grid, the datasets and the methods are all the user's
    apkm_paths: Sequence[Path | str],
    truth_paths: Sequence[Path | str],
    output: Path | str,
    taus: Sequence[float],
    *,
    methods: Sequence[Method] = METHODS,
    epsilon: float = 0.1,
) -> SweepResult:
    """Score inference at every tau on every dataset; write ``sweep.csv`` and ``sweep.png``.

    Raises:
        UsageError: The numbers of APKM and truth files differ, or a tau is out of [0, 1].
        InputError: A file cannot be read.
    """
    if len(apkm_paths) != len(truth_paths) or not apkm_paths:
        msg = "give one --truth per APKM file, in the same order"
        raise UsageError(msg)
    if not all(0 <= t <= 1 for t in taus):
        msg = "every tau must lie in [0, 1]"
        raise UsageError(msg)
    output = Path(output)
    rows = []
    datasets = [(Path(a), Path(t)) for a, t in zip(apkm_paths, truth_paths, strict=True)]
    with progress_bar() as progress:
        task = progress.add_task("sweep", total=len(datasets) * len(methods) * len(taus))
        for apkm_path, truth_path in datasets:
            apkm, _ = read_apkm(apkm_path)
            truth = read_truth(truth_path)
            for method in methods:
                for tau in taus:
                    model = infer_constraints(apkm, epsilon=epsilon, tau=tau, method=method)
                    result = score(model, truth)
                    rows.append(
                        {
                            "dataset": truth.label,
                            "method": method,
                            "tau": tau,
                            "precision": result.precision,
                            "recall": result.recall,
                            "tp": result.tp,
                            "fp": result.fp,
                            "fn": result.fn,
                            "subtasks_correct": result.subtasks_correct,
                            "precedences_correct": result.precedences_correct,
                        }
                    )
                    progress.advance(task)
    table = pd.DataFrame(rows)
    csv_path, png_path = output / "sweep.csv", output / "sweep.png"
    with atomic_output(csv_path) as tmp:
        table.to_csv(tmp, index=False, float_format="%.6f", lineterminator="\n")
    figure = sweep_figure(table, "tau", epsilon)
    with atomic_output(png_path) as tmp:
        figure.savefig(tmp, format="png", dpi=110, metadata={"Software": None})
    return SweepResult(csv_path, png_path, table)
