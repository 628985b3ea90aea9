"""``truth.json``: the ground truth of a task (``schemas/truth.schema.json``)."""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path
from typing import Any

from jsonschema import Draft202012Validator
from jsonschema.exceptions import best_match

from pipeline.errors import InputError
from pipeline.io.atomic import atomic_output
from pipeline.io.contracts import load_json_contract
from pipeline.model.truth import Ambiguous, Truth, TruthConstraint

__all__ = ["TRUTH_CONTRACT", "read_truth", "truth_document", "write_truth"]

TRUTH_CONTRACT = "truth.schema.json"
_TAG = "truth/1"


@cache
def _validator() -> Draft202012Validator:
    return Draft202012Validator(load_json_contract(TRUTH_CONTRACT))


def truth_document(truth: Truth, source: dict[str, Any] | None = None) -> dict[str, Any]:
    """Return the JSON document of ``truth``."""
    return {
        "schema": _TAG,
        "task": truth.task,
        "actions": list(truth.actions),
        "sttcs": [
            {"a1": c.a1, "relation": c.relation, "a2": c.a2, "kind": c.kind} for c in truth.sttcs
        ],
        "ambiguous": [
            {"a1": a.a1, "relation": a.relation, "a2": a.a2, "frequency": a.frequency}
            for a in truth.ambiguous
        ],
        "subtasks": [
            {"name": name, "actions": list(actions)}
            for name, actions in zip(truth.subtask_names, truth.subtasks, strict=True)
        ],
        "subtask_precedences": [list(p) for p in truth.subtask_precedences],
        "parameters": truth.parameters,
        "source": source or {},
    }


def write_truth(truth: Truth, path: Path, source: dict[str, Any] | None = None) -> None:
    """Validate and write ``truth`` atomically (stable key order, 2-space indent)."""
    doc = truth_document(truth, source)
    error = best_match(_validator().iter_errors(doc))
    if error is not None:  # pragma: no cover - the model builds valid truths
        msg = f"truth breaks {TRUTH_CONTRACT}: {error.message}"
        raise ValueError(msg)
    with atomic_output(path) as tmp:
        tmp.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")


def read_truth(path: Path) -> Truth:
    """Read and validate a truth file.

    Raises:
        InputError: Missing, not JSON, or not matching the schema (naming the key).
    """
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as err:
        raise InputError(path, "no such file") from err
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(path, f"not a JSON file: {err}") from err
    error = best_match(_validator().iter_errors(doc))
    if error is not None:
        where = "/".join(str(p) for p in error.absolute_path) or "top level"
        raise InputError(path, f"does not match the truth schema: {error.message}", where)
    subtasks = tuple(tuple(s["actions"]) for s in doc["subtasks"])
    for i, j in doc["subtask_precedences"]:
        if max(i, j) >= len(subtasks):
            raise InputError(
                path, f"precedence [{i}, {j}] names no subtask", "subtask_precedences"
            )
    return Truth(
        task=doc["task"],
        actions=tuple(doc["actions"]),
        sttcs=tuple(
            TruthConstraint(c["a1"], c["relation"], c["a2"], c["kind"]) for c in doc["sttcs"]
        ),
        ambiguous=tuple(
            Ambiguous(a["a1"], a["relation"], a["a2"], a["frequency"]) for a in doc["ambiguous"]
        ),
        subtasks=subtasks,
        subtask_names=tuple(s["name"] for s in doc["subtasks"]),
        subtask_precedences=tuple((i, j) for i, j in doc["subtask_precedences"]),
        parameters=doc.get("parameters", {}),
    )
