"""An evaluation's output folder, and the protocol by which a run resumes in it.

The folder of ``ttm-pipe evaluate`` holds ``evaluation.json`` (:data:`RUN_FILE`: the
inputs and parameters, written before any scenario runs), one
``scenarios/scenario_NNNNN.parquet`` per finished scenario (:func:`part_path`) and, once
every scenario is done, ``evaluation.parquet`` (:data:`TABLE_FILE`) and its report
(:mod:`pipeline.io.evaluation` has the files' formats).

A run into a folder (:func:`open_run`) starts it, resumes it when its
``evaluation.json`` records the same inputs and code (by SHA-256) and parameters, or
refuses it, saying what differs; with ``restart`` it discards the earlier scenarios
first. A resumed run reuses the scenarios whose parts are whole and of its run
(:func:`finished_parts`). :func:`read_evaluation_folder` reads a finished folder.
"""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import pyarrow as pa

from pipeline.errors import InputError, OutputError, UsageError
from pipeline.io.evaluation import (
    RUN_FILE,
    TABLE_FILE,
    read_evaluation_run,
    read_evaluation_table,
    write_evaluation_run,
)

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "PARTS",
    "EvaluationRun",
    "finished_parts",
    "open_run",
    "part_path",
    "read_evaluation_folder",
]

PARTS: Final = "scenarios"
"""The folder of the finished scenarios' parts, in an evaluation's folder."""


def part_path(output_dir: Path, scenario: int) -> Path:
    """Return where the scores of one scenario go.

    >>> part_path(Path("ev"), 42).as_posix()
    'ev/scenarios/scenario_00042.parquet'
    """
    return output_dir / PARTS / f"scenario_{scenario:05d}.parquet"


_UNSET: Final[dict[str, Any]] = {"occurrences": False}
"""Parameters recorded only when set, and their value when absent."""


def _value(parameters: dict[str, Any], key: str) -> Any:  # noqa: ANN401 - any parameter
    return parameters.get(key, _UNSET.get(key))


def _differences(found: dict[str, Any], wanted: dict[str, Any]) -> list[str]:
    """What differs between a recorded run and this one, in words."""
    changes = [
        f"the {kind} has changed (sha256)"
        for kind in ("dataset", "truth")
        if found[kind]["sha256"] != wanted[kind]["sha256"]
    ]
    if "code" not in found:
        changes.append("ttm-pipe's code is not recorded there (an older ttm-pipe)")
    elif found["code"] != wanted["code"]:
        changes.append("ttm-pipe's code has changed (sha256 of its sources)")
    old, new = found["parameters"], wanted["parameters"]
    # Over the keys of both: an option recorded only when set differs by its absence.
    changes += [
        f"{key.replace('_', '-')}: {_value(old, key)!r} there, {_value(new, key)!r} now"
        for key in [*new, *(k for k in old if k not in new)]
        if _value(old, key) != _value(new, key)
    ]
    return changes


def open_run(
    output_dir: Path, run: dict[str, Any], *, restart: bool, derived: Sequence[str] = ()
) -> None:
    """Make ``output_dir`` hold this evaluation: new, resumed, or (``restart``) redone.

    ``run`` is the evaluation's ``evaluation.json`` as it is to be written (without its
    schema tag); ``derived`` names the files made of the table (its report), which a
    restart discards with it.

    Raises:
        UsageError: ``output_dir`` holds another evaluation, an unreadable
            ``evaluation.json``, or scenarios without one.
        OutputError: ``evaluation.json`` cannot be written, or (``restart``) the
            earlier evaluation removed.
    """
    run_file, parts = output_dir / RUN_FILE, output_dir / PARTS
    advice = "choose another output folder, or pass --restart to start this one over"
    if restart:
        try:
            if parts.exists():
                shutil.rmtree(parts)
            # the table, and the report of it (written anew at the end)
            for name in (TABLE_FILE, *derived):
                (output_dir / name).unlink(missing_ok=True)
        except OSError as err:
            raise OutputError(output_dir, f"cannot discard the earlier evaluation: {err}") from err
    elif run_file.exists():
        try:
            found = read_evaluation_run(run_file)
        except InputError as err:
            msg = f"{err}; {advice}"
            raise UsageError(msg) from err
        if changes := _differences(found, run):
            listed = "; ".join(changes)
            msg = (
                f"{output_dir} holds an evaluation of other inputs, parameters or code ({listed})"
            )
            msg = f"{msg}: {advice}"
            raise UsageError(msg)
        return
    elif parts.exists():
        msg = f"{parts} holds scenarios of an evaluation without {RUN_FILE}: {advice}"
        raise UsageError(msg)
    write_evaluation_run(run, run_file)


def _finished(path: Path, run: dict[str, Any], scenario: int, rows: int) -> pa.Table | None:
    """The scores of a scenario finished before, or ``None`` if its part is not whole."""
    try:
        table = read_evaluation_table(path, run)
    except InputError:
        return None
    scenarios = table.column("scenario").unique().to_pylist()
    return table if table.num_rows == rows and scenarios == [scenario] else None


def finished_parts(
    output_dir: Path, run: dict[str, Any], scenarios: int, rows: int
) -> dict[int, pa.Table]:
    """The scores of the scenarios of ``run`` finished before, by scenario.

    Those of the first ``scenarios`` whose parts are whole: a score table of ``run``
    (:func:`~pipeline.io.evaluation.read_evaluation_table`) of ``rows`` rows, all of
    that scenario. Any other part is computed again.
    """
    parts: dict[int, pa.Table] = {}
    for s in range(scenarios):
        if (found := _finished(part_path(output_dir, s), run, s, rows)) is not None:
            parts[s] = found
    return parts


@dataclass(frozen=True, slots=True)
class EvaluationRun:
    """A finished evaluation as the report reads it.

    Attributes:
        folder: The evaluation's folder.
        run: Its ``evaluation.json`` (without the schema tag).
        table: Its ``evaluation.parquet``: one row per scenario, step and method.
    """

    folder: Path
    run: dict[str, Any]
    table: pd.DataFrame

    @property
    def name(self) -> str:
        """The truth's task recorded in ``evaluation.json``, else the folder's name."""
        task = self.run.get("task")
        return str(task) if task else self.folder.resolve().name


def read_evaluation_folder(folder: Path) -> EvaluationRun:
    """Read a finished evaluation's folder.

    Raises:
        InputError: The folder is missing, holds no evaluation, an unfinished one (no
            ``evaluation.parquet`` yet), or files that are unreadable or do not belong
            together.
    """
    if not folder.is_dir():
        raise InputError(folder, "no such folder (an output folder of ttm-pipe evaluate)")
    run_file, table_file = folder / RUN_FILE, folder / TABLE_FILE
    if not table_file.is_file():
        reason = (
            f"an unfinished evaluation: no {TABLE_FILE} yet (run the same ttm-pipe "
            "evaluate again to finish it)"
            if run_file.is_file()
            else f"not an evaluation's folder: no {RUN_FILE}, no {TABLE_FILE}"
        )
        raise InputError(folder, reason)
    run = read_evaluation_run(run_file)
    return EvaluationRun(folder, run, read_evaluation_table(table_file, run).to_pandas())
