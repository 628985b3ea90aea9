"""The fit stage: ``keypoints.parquet`` in, ``apkm.json`` out.

:func:`fit` reads the table as :class:`~pipeline.io.observations.Observations`, without
pandas, and fits it with the step that :func:`~pipeline.stages.fitting.fit_table`, the
in-memory fit of a keypoint DataFrame, ends in (:mod:`pipeline.stages.fitting`). Both
learn from the observations of :mod:`pipeline.stages.observations`: the kept rows, with
repeated actions numbered by occurrence when asked. Their names are importable from
here too, as they were before they moved.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pipeline.io.apkm import write_apkm
from pipeline.io.inputs import input_ref
from pipeline.io.keypoints import read_observations
from pipeline.model.apkm import pair_count
from pipeline.model.occurrences import Repeat
from pipeline.stages.fitting import (
    DEFAULT_IGNORE,
    FITTERS,
    FitOptions,
    Fitter,
    default_fit_jobs,
    fit_columns,
    fit_table,
)
from pipeline.stages.observations import (
    apply_occurrences,
    check_fit_limits,
    column_repeats,
    kept_columns,
    kept_observations,
    learning_observations,
    numbered_columns,
    observation_columns,
    resolution_of,
    table_repeats,
)
from pipeline.stages.parallel import parallel_map
from pipeline.stages.progress import progress_bar

__all__ = [
    "DEFAULT_IGNORE",
    "FITTERS",
    "FitOptions",
    "FitResult",
    "Fitter",
    "apply_occurrences",
    "check_fit_limits",
    "default_fit_jobs",
    "fit",
    "fit_table",
    "kept_observations",
    "learning_observations",
    "observation_columns",
    "resolution_of",
    "table_repeats",
]


@dataclass(frozen=True, slots=True)
class FitResult:
    """What a fit run wrote.

    ``repeats`` are the actions (as labelled, the ignored ones left out) that occur more
    than once on a hand of a demonstration, with or without ``occurrences``.
    """

    output: Path
    actions: int
    pairs: int
    demos: int
    repeats: tuple[Repeat, ...] = ()


def fit(  # noqa: PLR0913 - keyword-only execution settings
    keypoints: Path | str,
    output: Path | str,
    options: FitOptions | None = None,
    *,
    show_progress: bool = True,
    jobs: int | None = None,
    scheduler: str | None = None,
) -> FitResult:
    """Fit the APKM of the keypoint table in ``keypoints`` and write it to ``output``.

    ``jobs`` worker processes fit the pairs (default: :func:`default_fit_jobs`), or the
    workers of the Dask scheduler at ``scheduler`` (``tcp://host:port``); ``apkm.json``
    is the same.

    Raises:
        InputError: The table cannot be read, has no two actions left to pair, or (with
            ``occurrences``) an occurrence's id is already the label of another action.
        UsageError: An option is out of range, or the scheduler cannot be reached.
        OutputError: The output cannot be written.
    """
    options = options or FitOptions()
    options.check()
    mapper = parallel_map(default_fit_jobs(options) if jobs is None else jobs, scheduler)
    keypoints, output = Path(keypoints), Path(output)
    table = read_observations(keypoints)
    demos = len(table.demo.names)
    kept = kept_columns(table, options.ignore)
    del table  # the whole table is not needed while the fit holds its samples
    found = column_repeats(kept)
    if options.occurrences:
        kept = numbered_columns(kept, keypoints, {r.action for r in found})
    with progress_bar() as progress:
        total = pair_count(kept.action.names)
        task = progress.add_task("fit", total=total, visible=show_progress)
        apkm = fit_columns(kept, options, lambda: progress.advance(task), keypoints, mapper)
    write_apkm(apkm, output, input_ref(keypoints, output))
    return FitResult(output, len(apkm.actions), len(apkm.pairs), demos, found)
