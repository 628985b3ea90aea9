"""``constraints.json``: the learned task constraints (``schemas/constraints.schema.json``)."""

from __future__ import annotations

from graphlib import CycleError, TopologicalSorter
from pathlib import Path
from typing import Any, Final, cast

from pipeline.errors import InputError
from pipeline.io.apkm import check_seconds, duration_document, read_durations
from pipeline.io.jsonartefact import read_json_artefact, write_json_artefact
from pipeline.model.constraints.subtasks import SEPARATING, Merge
from pipeline.model.constraints.task import (
    SSTTC,
    STTC,
    Dropped,
    InferParameters,
    PairDegrees,
    TaskConstraints,
)
from pipeline.model.relations.allen import RELATIONS, Relation

__all__ = ["CONSTRAINTS_CONTRACT", "read_constraints", "write_constraints"]

CONSTRAINTS_CONTRACT: Final = "constraints.schema.json"
_TAG: Final = "constraints/1"


def _sttc(c: STTC) -> dict[str, Any]:
    return {"a1": c.a1, "relation": c.relation, "a2": c.a2, "degree": float(c.degree)}


def constraints_document(model: TaskConstraints, source: dict[str, str]) -> dict[str, Any]:
    """Return the JSON document of ``model``."""
    return {
        "schema": _TAG,
        "parameters": model.parameters.as_dict(),
        "input": source,
        "actions": list(model.actions),
        "relations": [
            {"a1": p.a1, "a2": p.a2, "degrees": {r: float(p.degrees[r]) for r in RELATIONS}}
            for p in model.relations
        ],
        "sttcs": [_sttc(c) for c in model.sttcs],
        "dropped": [
            {**_sttc(d.candidate), "conflicts_with": [_sttc(c) for c in d.conflicts_with]}
            for d in model.dropped
        ],
        "subtasks": [list(s) for s in model.subtasks],
        "subtask_precedences": [list(p) for p in model.subtask_precedences],
        "merged_subtasks": [
            {"parts": [list(p) for p in m.parts], "because": [list(c) for c in m.because]}
            for m in model.merged_subtasks
        ],
        "ssttcs": [
            {
                "a1": s.a1,
                "a2": s.a2,
                "relation": s.relation,
                "keypoints": s.keypoints,
                "mean": float(s.mean),
                "std": float(s.std),
                "weight": float(s.weight),
                "n": s.n,
            }
            for s in model.ssttcs
        ],
        "durations": {a: duration_document(d) for a, d in sorted(model.durations.items())},
    }


def write_constraints(model: TaskConstraints, path: Path, source: dict[str, str]) -> None:
    """Write ``model`` atomically, with the APKM file it was inferred from."""
    write_json_artefact(constraints_document(model, source), path, CONSTRAINTS_CONTRACT)


def _read_sttc(doc: dict[str, Any]) -> STTC:
    return STTC(doc["a1"], doc["relation"], doc["a2"], doc["degree"])


def _check_actions(path: Path, doc: dict[str, Any]) -> None:
    """Every action named is one of the file's; pairs relate two distinct ones."""
    actions = set(doc["actions"])
    for key in ("sttcs", "ssttcs", "relations"):
        for i, item in enumerate(doc[key]):
            for name in (item["a1"], item["a2"]):
                if name not in actions:
                    raise InputError(path, f"unknown action {name!r}", f"{key}/{i}")
            # Inference relates distinct actions only; a planner fed "a before a" would
            # report a conflict that is the file's fault, without naming the file.
            if item["a1"] == item["a2"]:
                raise InputError(path, f"relates {item['a1']!r} to itself", f"{key}/{i}")
    named = [(f"subtasks/{i}", s) for i, s in enumerate(doc["subtasks"])]
    for i, merge in enumerate(doc.get("merged_subtasks", [])):
        named += [(f"merged_subtasks/{i}/parts", [a for p in merge["parts"] for a in p])]
        named += [(f"merged_subtasks/{i}/because", [c[0], c[2]]) for c in merge["because"]]
        if bad := [c[1] for c in merge["because"] if c[1] not in SEPARATING]:
            msg = f"{bad[0]!r} is not a relation that orders two subtasks (before, after)"
            raise InputError(path, msg, f"merged_subtasks/{i}/because")
    for where, names in named:
        if unknown := [a for a in names if a not in actions]:
            raise InputError(path, f"unknown action {unknown[0]!r}", where)


def _check_order(path: Path, precedences: list[list[int]], subtasks: int) -> None:
    """The precedences name subtasks of the file and form no cycle."""
    order: TopologicalSorter[int] = TopologicalSorter()
    for i, (a, b) in enumerate(precedences):
        if max(a, b) >= subtasks:
            raise InputError(path, f"[{a}, {b}] names no subtask", f"subtask_precedences/{i}")
        order.add(b, a)
    try:
        order.prepare()
    except CycleError as err:  # written by a version before precedences were made acyclic
        found = err.args[1][:-1]  # [a, b, ..., a]: each before the next
        first = found.index(min(found))
        cycle = " before ".join(f"subtask {i}" for i in [*found[first:], *found[: first + 1]])
        msg = f"the precedences form a cycle: {cycle}"
        raise InputError(path, msg, "subtask_precedences") from err


def read_constraints(path: Path) -> TaskConstraints:
    """Read and check a constraints file.

    Raises:
        InputError: Missing, not of this version, breaks the schema, or names an action
            or subtask that is not in it.
    """
    doc = read_json_artefact(path, CONSTRAINTS_CONTRACT, _TAG)
    _check_actions(path, doc)
    for i, item in enumerate(doc["ssttcs"]):
        check_seconds(path, f"ssttcs/{i}", [item["mean"], item["std"]])
    subtasks = tuple(tuple(s) for s in doc["subtasks"])
    _check_order(path, doc["subtask_precedences"], len(subtasks))
    return TaskConstraints(
        actions=tuple(doc["actions"]),
        relations=tuple(PairDegrees(p["a1"], p["a2"], p["degrees"]) for p in doc["relations"]),
        sttcs=tuple(_read_sttc(c) for c in doc["sttcs"]),
        dropped=tuple(
            Dropped(_read_sttc(d), tuple(_read_sttc(c) for c in d["conflicts_with"]))
            for d in doc["dropped"]
        ),
        subtasks=subtasks,
        subtask_precedences=tuple((a, b) for a, b in doc["subtask_precedences"]),
        ssttcs=tuple(
            SSTTC(
                s["a1"],
                s["a2"],
                s["relation"],
                s["keypoints"],
                s["mean"],
                s["std"],
                s["weight"],
                s["n"],
            )
            for s in doc["ssttcs"]
        ),
        durations=read_durations(doc["durations"], path),
        parameters=InferParameters.of(doc["parameters"]),
        merged_subtasks=tuple(
            Merge(
                tuple(tuple(p) for p in m["parts"]),
                tuple(cast("tuple[str, Relation, str]", tuple(c)) for c in m["because"]),
            )
            for m in doc.get("merged_subtasks", [])
        ),
    )
