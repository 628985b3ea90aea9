"""The report stage: ``constraints.json`` (and a truth) in, one self-contained HTML out.

``report.html`` holds everything learned (parameters, STTCs, dropped candidates,
subtasks, SSTTCs, durations), the metrics against a truth, the plan of all actions
(:mod:`pipeline.stages.planning`), and pictures embedded as PNG data URIs: the constraint
graph (by subtask, each action in the lane of the hand the plan gives it), the relation
matrix of every STTC, the GMMs of a few action pairs, timelines of the first
demonstrations and of the plan. The pictures are also written next to it as PNG files (for a
README) and the metrics as ``metrics.json``.

The GMMs and timelines need the APKM and the keypoint table: the stage follows the
``input`` recorded in ``constraints.json`` to ``apkm.json`` and that one's to
``keypoints.parquet``. A relative path is taken from the folder of the file that records
it, then (files of earlier versions) from the working folder. A file that is missing
leaves its pictures out, one that has changed since (its SHA-256 differs) is drawn
anyway, and the report says so in both cases (:attr:`ReportResult.notes`, shown in the
page and printed by the command). ``metrics.json`` records the constraints and the
truth relative to its own folder.

The stage's parts: the inputs it follows (:mod:`~pipeline.stages.report.inputs`), the
pictures (:mod:`~pipeline.stages.report.pictures`) and the page's sections
(:mod:`~pipeline.stages.report.sections`); here, the run that scores, plans and writes.

The same inputs give the same bytes: no timestamps, PNGs without dates at a fixed dpi.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.errors import InfeasibleError, InputError, UsageError
from pipeline.io.atomic import atomic_output
from pipeline.io.constraints import read_constraints
from pipeline.io.digest import sha256_of
from pipeline.io.inputs import recorded_path
from pipeline.io.truth import read_truth
from pipeline.model.constraints.task import TaskConstraints
from pipeline.model.evaluation.scoring import Score, score, score_dict
from pipeline.model.planning.plan import Plan
from pipeline.stages.htmlreport import png_bytes
from pipeline.stages.planning import plan_model, plan_timeline
from pipeline.stages.report.inputs import load_inputs
from pipeline.stages.report.pictures import default_pairs, draw_pictures
from pipeline.stages.report.sections import page_html

__all__ = ["ReportResult", "report"]


@dataclass(frozen=True, slots=True)
class ReportResult:
    """What a report run wrote.

    Attributes:
        html: ``report.html``.
        metrics: ``metrics.json``.
        pictures: The PNG files written next to them.
        notes: What the report had to leave out, and why (also shown in it).
        score: The score against the truth, if one was given.
    """

    html: Path
    metrics: Path
    pictures: tuple[Path, ...]
    notes: tuple[str, ...]
    score: Score | None


def _plan(model: TaskConstraints) -> Plan | str:
    """The plan of all actions, or why there is none (the report shows either)."""
    try:
        return plan_model(model)
    except (InfeasibleError, UsageError) as err:
        return str(err)


def _metrics(
    model: TaskConstraints,
    inputs: Sequence[tuple[str, str, str]],
    result: Score | None,
    metrics_path: Path,
) -> dict[str, Any]:
    """The content of metrics.json: inputs (paths relative to it), counts, the score."""
    refs = {
        kind: {"path": recorded_path(path, metrics_path), "sha256": digest}
        for kind, path, digest in inputs
    }
    doc: dict[str, Any] = {
        "schema": "metrics/1",
        "constraints": refs["constraints"],
        "truth": refs.get("truth"),
        "counts": {
            "actions": len(model.actions),
            "sttcs": len(model.sttcs),
            "dropped": len(model.dropped),
            "subtasks": len(model.subtasks),
            "subtask_precedences": len(model.subtask_precedences),
            "merged_subtasks": len(model.merged_subtasks),
            "ssttcs": len(model.ssttcs),
        },
    }
    return doc | score_dict(result) if result is not None else doc


def report(
    constraints_path: Path | str,
    output_dir: Path | str,
    truth_path: Path | str | None = None,
    pairs: Sequence[tuple[str, str]] = (),
    demos: int = 3,
) -> ReportResult:
    """Write ``report.html``, ``metrics.json`` and the pictures of a model to ``output_dir``.

    Args:
        constraints_path: The learned model (``constraints.json``).
        output_dir: Folder to write into (made if missing); other files in it are kept.
        truth_path: A ``truth.json`` to score against.
        pairs: Action pairs whose four GMMs to draw (default: those of the up to four
            strongest STTCs that are not before/after, else of the four strongest).
        demos: How many demonstrations (the first by id) to draw as timelines.

    Raises:
        InputError: ``constraints_path`` or ``truth_path`` is missing or invalid, or the
            truth's STTCs contradict each other.
        UsageError: A pair of ``pairs`` has no APKM (its actions never co-occur).
        OutputError: A file cannot be written.
    """
    constraints_path, output_dir = Path(constraints_path), Path(output_dir)
    model = read_constraints(constraints_path)
    inputs = [("constraints", str(constraints_path), sha256_of(constraints_path))]
    scored = None
    if truth_path is not None:
        truth = read_truth(Path(truth_path))
        inputs.append(("truth", str(truth_path), sha256_of(Path(truth_path))))
        try:
            scored = (score(model, truth), truth)
        except InfeasibleError as err:
            raise InputError(truth_path, str(err)) from err
    found = load_inputs(constraints_path)
    inputs += found.rows
    chosen = list(pairs) or default_pairs(model)
    if found.apkm is not None:
        for a1, a2 in chosen:
            if found.apkm.pair(a1, a2) is None and pairs:
                msg = f"no APKM of ({a1!r}, {a2!r}) in {found.rows[0][1]}: they never co-occur"
                raise UsageError(msg)
            if found.apkm.pair(a1, a2) is None:  # an APKM changed since the constraints
                found.notes.append(f"{found.rows[0][1]} has no GMMs of ({a1}, {a2}): left out")
    elif pairs:
        found.notes.append("no APKM: the GMMs of the chosen pairs are left out")
    planned = _plan(model)
    # The graph puts each action in the lane of the hand the plan gives it.
    hands = {a.action: a.hand for a in planned.actions} if isinstance(planned, Plan) else None
    drawn = found.apkm if found.gmms else None
    pictures = draw_pictures(model, drawn, found.keypoints, chosen, demos, hands)
    if isinstance(planned, Plan):
        caption = "The plan of all actions, one row per hand"
        pictures.append(("plan.png", caption, png_bytes(plan_timeline(planned))))
    result = scored[0] if scored is not None else None

    written: list[Path] = []
    for name, _, png in pictures:
        with atomic_output(output_dir / name) as tmp:
            tmp.write_bytes(png)
        written.append(output_dir / name)
    with atomic_output(output_dir / "metrics.json") as tmp:
        metrics = _metrics(model, inputs, result, output_dir / "metrics.json")
        text = json.dumps(metrics, indent=1, allow_nan=False)
        tmp.write_text(text + "\n", encoding="utf-8")
    text = page_html(model, inputs, found.notes, scored, pictures, plan=planned)
    with atomic_output(output_dir / "report.html") as tmp:  # last: the set is complete
        tmp.write_text(text, encoding="utf-8")
    return ReportResult(
        html=output_dir / "report.html",
        metrics=output_dir / "metrics.json",
        pictures=tuple(written),
        notes=tuple(found.notes),
        score=result,
    )
