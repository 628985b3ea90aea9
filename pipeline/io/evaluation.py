"""The artefacts of a learning-scenario evaluation: its run file and its score tables.

* ``evaluation.json`` (``schemas/evaluation.schema.json``): the inputs' paths and
  SHA-256, and the parameters; written before any scenario runs, so that a later run
  into the same folder knows whether it may resume.
* ``scenarios/scenario_NNNNN.parquet`` and ``evaluation.parquet``
  (``schemas/evaluation_table.schema.json``): the scores, one row per scenario, step and
  method; a part per scenario, then all of them sorted in one table. Each table's
  metadata holds the inputs, the parameters and the run's key (:func:`run_key`): a part
  counts for a run only if its key is the run's.

Every file is written to a temporary name and renamed: an interrupted run leaves whole
files only.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Final

import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.errors import InputError
from pipeline.io.atomic import atomic_output
from pipeline.io.contracts import load_json_contract
from pipeline.io.jsonartefact import read_json_artefact, write_json_artefact
from pipeline.io.table_contracts import table_schema, table_tag
from pipeline.io.tables import read_tagged_table

__all__ = [
    "EVALUATION_CONTRACT",
    "RUN_FILE",
    "TABLE_CONTRACT",
    "TABLE_FILE",
    "evaluation_schema",
    "evaluation_table",
    "read_evaluation_run",
    "read_evaluation_table",
    "run_key",
    "sort_table",
    "write_evaluation_run",
    "write_evaluation_table",
]

EVALUATION_CONTRACT: Final = "evaluation.schema.json"
TABLE_CONTRACT: Final = "evaluation_table.schema.json"
RUN_FILE: Final = "evaluation.json"
"""Name of the run file in an evaluation's folder."""
TABLE_FILE: Final = "evaluation.parquet"
"""Name of the whole score table in an evaluation's folder (written last)."""
_RUN_TAG: Final = "evaluation/1"


def evaluation_schema() -> pa.Schema:
    """Return the Arrow schema of the score tables (no metadata; no column is nullable)."""
    return table_schema(TABLE_CONTRACT)


def run_key(run: Mapping[str, Any]) -> str:
    """Return the key of an evaluation run: the SHA-256 of what its scores depend on.

    That is the parameters, the inputs' digests and the code's (``code``; runs recorded
    before it was have no such key, and keep the key they had), not the inputs' paths
    (a moved dataset gives the same scores) nor the version of ttm-pipe, which commits
    between two releases share.

    >>> doc = {
    ...     "parameters": {"seed": 0},
    ...     "dataset": {"path": "a", "sha256": "0" * 64},
    ...     "truth": {"path": "t", "sha256": "1" * 64},
    ... }
    >>> run_key(doc) == run_key(doc | {"dataset": {"path": "b", "sha256": "0" * 64}})
    True
    """
    what = {
        "parameters": run["parameters"],
        "dataset": run["dataset"]["sha256"],
        "truth": run["truth"]["sha256"],
    }
    if "code" in run:  # an older run's key stays what it was
        what["code"] = run["code"]
    text = json.dumps(what, sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def evaluation_table(rows: Sequence[Mapping[str, Any]], run: Mapping[str, Any]) -> pa.Table:
    """Build a score table of ``rows`` (``StepResult.metrics`` of a learning scenario).

    Rows are sorted by the contract's ``sort_by``; the run's inputs, parameters and key
    go into the metadata.

    Raises:
        ValueError: A row lacks a column or holds a value of another type (a bug).
    """
    schema = evaluation_schema()
    columns = {name: [row[name] for row in rows] for name in schema.names}
    table = pa.table(columns, schema=schema.with_metadata(_metadata(run)))
    return sort_table(table)


def sort_table(table: pa.Table) -> pa.Table:
    """Return ``table`` sorted by the contract's ``sort_by`` (stable)."""
    keys = load_json_contract(TABLE_CONTRACT)["sort_by"]
    return table.sort_by([(name, "ascending") for name in keys])


def _metadata(run: Mapping[str, Any]) -> dict[str, str]:
    inputs = {"dataset": run["dataset"], "truth": run["truth"]}
    return {
        "ttm.schema": table_tag(TABLE_CONTRACT),
        "ttm.inputs": json.dumps(inputs, sort_keys=True),
        "ttm.parameters": json.dumps(run["parameters"], sort_keys=True, allow_nan=False),
        "ttm.run": run_key(run),
    }


def write_evaluation_table(table: pa.Table, path: Path) -> None:
    """Write a score table atomically (the same table gives the same bytes).

    Raises:
        ValueError: The table's columns are not the contract's (a bug of the caller).
        OutputError: The file cannot be written.
    """
    if not table.schema.remove_metadata().equals(evaluation_schema()):
        msg = f"score table has schema {table.schema}, expected {evaluation_schema()}"
        raise ValueError(msg)
    with atomic_output(path) as tmp:
        pq.write_table(table, tmp, compression="zstd", write_statistics=True)


def read_evaluation_table(path: Path, run: Mapping[str, Any] | None = None) -> pa.Table:
    """Read a score table; with ``run``, check that it holds that run's scores.

    Raises:
        InputError: The file is missing, not Parquet, not a score table of this
            version, or (with ``run``) of another run.
    """
    table = read_tagged_table(
        path, "score", table_tag(TABLE_CONTRACT), evaluation_schema(), str(TABLE_CONTRACT)
    )
    metadata = table.schema.metadata or {}
    if run is not None and metadata.get(b"ttm.run", b"").decode() != run_key(run):
        raise InputError(path, "holds the scores of another evaluation (ttm.run differs)")
    return table


def write_evaluation_run(run: Mapping[str, Any], path: Path) -> None:
    """Validate and write ``evaluation.json`` atomically.

    Raises:
        ValueError: ``run`` breaks the schema (a bug of the caller).
        OutputError: The file cannot be written.
    """
    write_json_artefact({"schema": _RUN_TAG, **run}, path, EVALUATION_CONTRACT)


def read_evaluation_run(path: Path) -> dict[str, Any]:
    """Read and validate ``evaluation.json``; return it without its schema tag.

    Raises:
        InputError: Missing, not JSON, of another version, or not matching the schema.
    """
    doc = read_json_artefact(path, EVALUATION_CONTRACT, _RUN_TAG)
    return {k: v for k, v in doc.items() if k != "schema"}
