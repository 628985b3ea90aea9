"""``truth.json``: the ground truth of a task (``schemas/truth.schema.json``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pipeline.errors import InputError
from pipeline.io.jsonartefact import read_json_artefact, write_json_artefact
from pipeline.model.evaluation.truth import Ambiguous, Truth, TruthConstraint, TruthParameters

__all__ = ["TRUTH_CONTRACT", "read_truth", "truth_document", "write_truth"]

TRUTH_CONTRACT = "truth.schema.json"
_TAG = "truth/1"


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
            {
                "a1": a.a1,
                "relation": a.relation,
                "a2": a.a2,
                "frequency": a.frequency,
                "kind": a.kind,
            }
            for a in truth.ambiguous
        ],
        "subtasks": [
            {"name": name, "actions": list(actions)}
            for name, actions in zip(truth.subtask_names, truth.subtasks, strict=True)
        ],
        "subtask_precedences": [list(p) for p in truth.subtask_precedences],
        "optional_links": [list(p) for p in truth.optional_links],
        "parameters": truth.parameters.as_dict() if truth.parameters is not None else {},
        "source": source or {},
    }


def write_truth(truth: Truth, path: Path, source: dict[str, Any] | None = None) -> None:
    """Validate and write ``truth`` atomically."""
    write_json_artefact(truth_document(truth, source), path, TRUTH_CONTRACT)


def read_truth(path: Path) -> Truth:
    """Read and validate a truth file.

    Raises:
        InputError: Missing, not JSON, or not matching the schema (naming the key).
    """
    doc = read_json_artefact(path, TRUTH_CONTRACT, _TAG)
    subtasks = tuple(tuple(s["actions"]) for s in doc["subtasks"])
    for i, j in doc["subtask_precedences"]:
        if max(i, j) >= len(subtasks):
            raise InputError(
                path, f"precedence [{i}, {j}] names no subtask", "subtask_precedences"
            )
    known = set(doc["actions"])
    for i, pair in enumerate(doc.get("optional_links", [])):
        if unknown := [a for a in pair if a not in known]:
            raise InputError(path, f"unknown action {unknown[0]!r}", f"optional_links/{i}")
    return Truth(
        task=doc["task"],
        actions=tuple(doc["actions"]),
        sttcs=tuple(
            TruthConstraint(c["a1"], c["relation"], c["a2"], c["kind"]) for c in doc["sttcs"]
        ),
        ambiguous=tuple(
            Ambiguous(a["a1"], a["relation"], a["a2"], a["frequency"], a.get("kind", "common"))
            for a in doc["ambiguous"]
        ),
        subtasks=subtasks,
        subtask_names=tuple(s["name"] for s in doc["subtasks"]),
        subtask_precedences=tuple((i, j) for i, j in doc["subtask_precedences"]),
        parameters=TruthParameters.of(doc.get("parameters", {})),
        optional_links=tuple((a1, a2) for a1, a2 in doc.get("optional_links", [])),
    )
