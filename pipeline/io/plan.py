"""``plan.json`` (``schemas/plan.schema.json``) and a plan as annotation messages.

A plan is written as JSON and, for Foxglove and ``ttm-pipe extract``, as a ROS 2 MCAP
file of ``ActionSegment`` messages: one demonstration whose segments are the planned
actions, on the hands the plan gives them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Final

from pipeline.io.atomic import atomic_output
from pipeline.io.jsonartefact import read_json_artefact, write_json_artefact
from pipeline.io.writers import write_mcap_ros2
from pipeline.model.actions import Observation
from pipeline.model.constraints.task import STTC
from pipeline.model.planning.plan import Plan, PlannedAction, PlanParameters, PlanTarget
from pipeline.model.timebase import NS_PER_S

__all__ = [
    "PLAN_CONTRACT",
    "plan_document",
    "plan_observations",
    "read_plan",
    "write_plan",
    "write_plan_mcap",
]

PLAN_CONTRACT: Final = "plan.schema.json"
_TAG: Final = "plan/1"


def plan_document(plan: Plan, source: dict[str, str]) -> dict[str, Any]:
    """The JSON form of ``plan``, made from the model in ``source`` (path, sha256)."""
    return {
        "schema": _TAG,
        "parameters": plan.parameters.as_dict(),
        "input": source,
        "actions": [
            {
                "action": a.action,
                "hand": a.hand,
                "start": a.start,
                "end": a.end,
                "duration": round(a.duration, 9),
            }
            for a in plan.actions
        ],
        "orders": {hand: list(order) for hand, order in sorted(plan.orders.items())},
        "sttcs": [
            {"a1": c.a1, "relation": c.relation, "a2": c.a2, "degree": float(c.degree)}
            for c in plan.sttcs
        ],
        "targets": [
            {
                "a1": t.a1,
                "a2": t.a2,
                "relation": t.relation,
                "keypoints": t.keypoints,
                "mean": t.mean,
                "std": t.std,
                "weight": t.weight,
                "value": round(t.value, 9) + 0.0,  # + 0.0: no -0.0 in the artefact
                "deviation": round(t.deviation, 9) + 0.0,
            }
            for t in plan.targets
        ],
        "cost": round(plan.cost, 9),
        "makespan": plan.makespan,
    }


def write_plan(plan: Plan, path: Path, source: dict[str, str]) -> None:
    """Write ``plan`` atomically, with the constraints file it was made from."""
    write_json_artefact(plan_document(plan, source), path, PLAN_CONTRACT)


def read_plan(path: Path) -> Plan:
    """Read and check a plan file.

    Raises:
        InputError: Missing, not of this version, or breaks the schema.
    """
    doc = read_json_artefact(path, PLAN_CONTRACT, _TAG)
    return Plan(
        actions=tuple(
            PlannedAction(a["action"], a["hand"], a["start"], a["end"]) for a in doc["actions"]
        ),
        sttcs=tuple(STTC(c["a1"], c["relation"], c["a2"], c["degree"]) for c in doc["sttcs"]),
        targets=tuple(
            PlanTarget(
                t["a1"],
                t["a2"],
                t["relation"],
                t["keypoints"],
                t["mean"],
                t["std"],
                t["weight"],
                t["value"],
            )
            for t in doc["targets"]
        ),
        orders={"left": tuple(doc["orders"]["left"]), "right": tuple(doc["orders"]["right"])},
        cost=doc["cost"],
        parameters=PlanParameters.of(doc["parameters"]),
    )


def plan_observations(plan: Plan, demo_id: str = "plan", origin_ns: int = 0) -> list[Observation]:
    """The plan as one demonstration's segments, times in ns from ``origin_ns``.

    An action id is ``verb`` or ``verb object`` (:func:`~pipeline.model.actions.action_id`):
    splitting it at its first space gives back the same id when it is read again.
    """
    observations = []
    for a in plan.actions:
        verb, _, obj = a.action.partition(" ")
        start, end = (origin_ns + round(t * NS_PER_S) for t in (a.start, a.end))
        observations.append(Observation(demo_id, a.hand, verb, obj, start, end))
    return observations


def write_plan_mcap(plan: Plan, path: Path, demo_id: str = "plan", origin_ns: int = 0) -> None:
    """Write the plan as ROS 2 ``ActionSegment`` messages in an MCAP file, atomically."""
    with atomic_output(path) as tmp:
        write_mcap_ros2(tmp, plan_observations(plan, demo_id, origin_ns))
