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

The same inputs give the same bytes: no timestamps, PNGs without dates at a fixed dpi.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import pandas as pd

from pipeline.errors import InfeasibleError, InputError, UsageError
from pipeline.io.apkm import read_apkm
from pipeline.io.atomic import atomic_output
from pipeline.io.constraints import read_constraints
from pipeline.io.digest import sha256_of
from pipeline.io.inputs import check_recorded, recorded_path
from pipeline.io.keypoints import read_keypoints
from pipeline.io.truth import read_truth
from pipeline.model.apkm import APKM
from pipeline.model.constraints.inference import SEPARATING
from pipeline.model.constraints.task import STTC, TaskConstraints
from pipeline.model.evaluation.scoring import Score, Triple, score, score_dict, truth_relation
from pipeline.model.evaluation.truth import Truth
from pipeline.model.planning.plan import Plan, ssttcs_within_one_std, within_one_std
from pipeline.plots.gmm import gmm_panel
from pipeline.plots.graph import constraint_graph_figure
from pipeline.plots.matrix import relation_matrix_figure
from pipeline.plots.timeline import timeline_figure
from pipeline.stages.htmlreport import (
    escape,
    figures_html,
    flat,
    num,
    page,
    png_bytes,
    safe_name,
    table,
)
from pipeline.stages.observations import apply_occurrences, kept_observations, table_repeats
from pipeline.stages.planning import plan_model, plan_timeline

__all__ = ["ReportResult", "report"]

_GMM_PAIRS: Final = 4
_TOUCHING: Final = frozenset({"meets", "met_by"})
_WORST_TARGETS: Final = 10  # SSTTCs the plan section lists when they are off by > 1 std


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


@dataclass
class _Inputs:
    """What the stage found by following the recorded inputs."""

    notes: list[str] = field(default_factory=list)
    rows: list[tuple[str, str, str]] = field(default_factory=list)  # kind, path, sha256
    apkm: APKM | None = None
    keypoints: pd.DataFrame | None = None
    gmms: bool = True  # the APKM's samples file can be read: its GMMs can be drawn

    def follow(self, referrer: Path, ref: Mapping[str, Any], kind: str, lost: str) -> Path | None:
        """Locate the input ``ref`` of ``referrer``; note a missing (``lost``) or changed one."""
        found = check_recorded(ref, referrer, kind)
        if found.path is None:
            self.notes.append(f"{found.problem}; {lost}")
            return None
        self.rows.append((kind, str(found.path), found.sha256))
        if found.problem is not None:
            self.notes.append(f"{found.problem}; what is drawn from it may not match")
        return found.path


def _default_pairs(model: TaskConstraints) -> list[tuple[str, str]]:
    """The pairs of the strongest STTCs that are not before/after, else the strongest.

    Relations that overlap in time (contains, overlaps, ...) come before meets and
    met_by: their GMMs show the most (the offsets a robot must keep).
    """
    ranked = sorted(model.sttcs, key=lambda c: (c.relation in _TOUCHING, -c.degree, c.a1, c.a2))
    tying = [c for c in ranked if c.relation not in SEPARATING]
    return [(c.a1, c.a2) for c in (tying or ranked)[:_GMM_PAIRS]]


def _load_inputs(path: Path) -> _Inputs:
    """Follow constraints.json to the APKM and the keypoint table, as far as they exist."""
    found = _Inputs()
    ref = json.loads(path.read_bytes())["input"]
    apkm_path = found.follow(path, ref, "APKM", "no GMMs and no timelines")
    if apkm_path is None:
        return found
    try:
        found.apkm, keypoints_ref = read_apkm(apkm_path)
    except InputError as err:
        found.notes.append(f"the APKM cannot be read ({err}); GMMs and timelines left out")
        return found
    # The GMM pictures draw the samples; the samples file is read (and checked) whole on
    # first access, so a missing or changed one is found here, and noted, as the APKM is.
    first = next(iter(found.apkm.pairs.values()), None)
    try:
        if first is not None:
            first.samples["ss"]  # the access reads the file
    except InputError as err:
        found.gmms = False
        found.notes.append(f"the APKM's samples cannot be read ({err}); GMMs left out")
    keypoints_path = found.follow(apkm_path, keypoints_ref, "keypoint table", "no timelines")
    if keypoints_path is None:
        return found
    try:
        keypoints = read_keypoints(keypoints_path)
    except InputError as err:
        found.notes.append(f"the keypoint table cannot be read ({err}); no timelines")
        return found
    if found.apkm.parameters.get("occurrences"):
        # The timelines name the occurrences the model learned, as the fit numbered them.
        ignore = found.apkm.parameters.get("ignore", [])
        numbered = {r.action for r in table_repeats(kept_observations(keypoints, ignore))}
        keypoints = apply_occurrences(keypoints, keypoints_path, numbered)
    found.keypoints = keypoints
    return found


def _triples(title: str, triples: Sequence[Triple]) -> str:
    if not triples:
        return f"<p>{escape(title)}: none.</p>"
    return f"<p>{escape(title)}:</p>" + table(("a1", "relation", "a2"), triples)


def _sttc_row(c: STTC) -> tuple[str, str, str, str]:
    return (c.a1, c.relation, c.a2, num(c.degree))


def _metrics_html(result: Score, truth: Truth) -> str:
    rows = [
        ("precision", num(result.precision)),
        ("recall", num(result.recall)),
        ("true positives", str(result.tp)),
        ("false positives (entailed ones included)", str(result.fp)),
        ("false negatives", str(result.fn)),
        ("entailed false positives", str(len(result.entailed_fps))),
        ("on ambiguous pairs (not scored)", str(len(result.ambiguous_hits))),
        ("subtask partition correct", "yes" if result.subtasks_correct else "no"),
        ("subtask precedences correct", "yes" if result.precedences_correct else "no"),
        ("correct learning scenario", "yes" if result.correct_scenario else "no"),
    ]
    true_subtasks = [
        (name, ", ".join(s)) for name, s in zip(truth.subtask_names, truth.subtasks, strict=True)
    ]
    order = [
        (truth.subtask_names[i], "before", truth.subtask_names[j])
        for i, j in truth.subtask_precedences
    ]
    return (
        f"<h2>Metrics against the truth of {escape(truth.task)}</h2>"
        + table(("metric", "value"), rows)
        + _triples("False negatives (truth STTCs not inferred)", result.false_negatives)
        + _triples("Entailed false positives (implied by the truth)", result.entailed_fps)
        + "<p>Subtasks of the truth:</p>"
        + table(("subtask", "actions"), true_subtasks)
        + (table(("subtask", "", "subtask"), order) if order else "")
    )


def _sttcs_html(model: TaskConstraints, scored: tuple[Score, Truth] | None) -> str:
    head = ["a1", "relation", "a2", "degree"]
    rows = [list(_sttc_row(c)) for c in model.sttcs]
    classes: list[str] = []
    if scored is not None:
        result, truth = scored
        head += ["score", "truth"]
        for c, row in zip(model.sttcs, rows, strict=True):
            verdict = result.verdict(c.a1, c.relation, c.a2) or ""
            row += [verdict, truth_relation(truth, c.a1, c.a2)]
            classes.append(verdict.replace(" ", "-"))
    dropped = [
        (
            *_sttc_row(d.candidate),
            "; ".join(f"{c.a1} {c.relation} {c.a2}" for c in d.conflicts_with),
        )
        for d in model.dropped
    ]
    return (
        f"<h2>STTCs ({len(model.sttcs)}, in the order chosen)</h2>"
        + table(head, rows, classes)
        + f"<h2>Dropped candidates ({len(model.dropped)})</h2>"
        + table(("a1", "relation", "a2", "degree", "conflicts with"), dropped)
    )


def _structure_html(model: TaskConstraints) -> str:
    subtasks = [(f"S{i + 1}", ", ".join(s)) for i, s in enumerate(model.subtasks)]
    order = [(f"S{i + 1}", "before", f"S{j + 1}") for i, j in model.subtask_precedences]
    ssttcs = [
        (
            s.a1,
            s.relation,
            s.a2,
            s.keypoints,
            f"{s.mean:.3f} ± {s.std:.3f}",
            num(s.weight),
            str(s.n),
        )
        for s in model.ssttcs
    ]
    durations = [
        (a, str(d.n), *(num(x) for x in (d.mean, d.std, d.min, d.max)))
        for a, d in sorted(model.durations.items())
    ]
    merged = [
        (
            " | ".join(", ".join(part) for part in m.parts),
            "; ".join(f"{a1} {r} {a2}" for a1, r, a2 in m.because),
        )
        for m in model.merged_subtasks
    ]
    return (
        f"<h2>Subtasks ({len(model.subtasks)})</h2>"
        + table(("subtask", "actions"), subtasks)
        + (table(("subtask", "", "subtask"), order) if order else "<p>No precedences.</p>")
        + (
            "<p>Merged into one subtask, because the before-STTCs ordered them both ways "
            "(so that the precedences form no cycle):</p>"
            + table(("parts", "ordered both ways by"), merged)
            if merged
            else ""
        )
        + f"<h2>SSTTCs ({len(model.ssttcs)})</h2>"
        + table(("a1", "relation", "a2", "keypoints", "mean ± std [s]", "weight", "n"), ssttcs)
        + "<h2>Durations [s]</h2>"
        + table(("action", "n", "mean", "std", "min", "max"), durations)
    )


def _plan_html(plan: Plan | str) -> str:
    """The plan of every action, or why there is none."""
    if isinstance(plan, str):
        return f"<h2>Plan</h2><p>No plan of all actions: {escape(plan)}</p>"
    means = {t.a1: t.mean for t in plan.targets if t.keypoints == "duration"}
    rows = [
        (a.action, a.hand, num(a.start), num(a.end), num(a.duration), num(means[a.action]))
        for a in plan.actions
    ]
    within, ssttcs = ssttcs_within_one_std(plan)
    beyond = [t for t in plan.targets if t.keypoints != "duration" and not within_one_std(plan, t)]
    worst = sorted(beyond, key=lambda t: -abs(t.deviation) / max(t.std, 1e-9))[:_WORST_TARGETS]
    off = [
        (t.a1, t.relation or "", t.a2, t.keypoints, f"{t.mean:.3f} ± {t.std:.3f}", num(t.value))
        for t in worst
    ]
    return (
        "<h2>Plan</h2>"
        f"<p>All {len(plan.actions)} actions on their hands in {plan.makespan:.2f} s "
        f"(<code>ttm-pipe plan</code>, order {escape(plan.parameters['order'])}): "
        f"{len(plan.sttcs)} STTCs held; {within} of {ssttcs} SSTTC means met within "
        "one std. The picture is plan.png.</p>"
        + table(("action", "hand", "start", "end", "duration", "mean duration"), rows)
        + (
            "<p>SSTTCs the constraints keep more than one std from their mean:</p>"
            + table(("a1", "relation", "a2", "keypoints", "mean ± std [s]", "plan [s]"), off)
            if off
            else ""
        )
    )


def _html(  # noqa: PLR0913 - the report's parts
    model: TaskConstraints,
    inputs: Sequence[tuple[str, str, str]],
    notes: Sequence[str],
    scored: tuple[Score, Truth] | None,
    pictures: Sequence[tuple[str, str, bytes]],
    *,
    plan: Plan | str,
) -> str:
    notes_html = "".join(f'<li class="note">{escape(n)}</li>' for n in notes)
    return page(
        "ttm-pipe report",
        [
            "<h1>Temporal task model</h1>",
            table(("input", "path", "sha256"), inputs),
            f"<ul>{notes_html}</ul>" if notes else "",
            "<h2>Parameters</h2>",
            table(("parameter", "value"), flat(model.parameters)),
            _metrics_html(*scored) if scored is not None else "",
            _sttcs_html(model, scored),
            _structure_html(model),
            _plan_html(plan),
            figures_html(pictures),
        ],
    )


def _pictures(  # noqa: PLR0913, PLR0917 - the inputs the pictures are drawn from
    model: TaskConstraints,
    apkm: APKM | None,
    keypoints: pd.DataFrame | None,
    chosen: Sequence[tuple[str, str]],
    demos: int,
    hands: Mapping[str, str] | None,
) -> list[tuple[str, str, bytes]]:
    """(file name, caption, PNG) of every picture."""
    graph = constraint_graph_figure(model, hands=hands)
    pictures = [
        ("graph.png", "The constraint graph, by subtask and hand", png_bytes(graph)),
        (
            "matrix.png",
            "Every STTC as a relation matrix",
            png_bytes(relation_matrix_figure(model)),
        ),
    ]
    names = {"graph.png", "matrix.png", "timeline.png"}
    eps = float(model.parameters.get("epsilon", 0.1))
    for a1, a2 in chosen:
        pair = apkm.pair(a1, a2) if apkm is not None else None
        if pair is None:
            continue
        name, k = f"gmm_{safe_name(a1)}__{safe_name(a2)}.png", 1
        while name in names:  # two ids with the same safe name
            k += 1
            name = f"gmm_{safe_name(a1)}__{safe_name(a2)}_{k}.png"
        names.add(name)
        caption = f"The GMMs of ({a1}, {a2}), equality margin {eps:g} s"
        resolution = float(apkm.parameters.get("resolution", 0.0)) if apkm is not None else 0.0
        pictures.append((name, caption, png_bytes(gmm_panel(pair, eps, resolution))))
    if keypoints is not None and demos > 0:
        shown = sorted(keypoints["demo_id"].unique())[:demos]
        caption = f"The first {len(shown)} demonstrations"
        pictures.append(("timeline.png", caption, png_bytes(timeline_figure(keypoints, shown))))
    return pictures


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
    found = _load_inputs(constraints_path)
    inputs += found.rows
    chosen = list(pairs) or _default_pairs(model)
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
    pictures = _pictures(model, drawn, found.keypoints, chosen, demos, hands)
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
    text = _html(model, inputs, found.notes, scored, pictures, plan=planned)
    with atomic_output(output_dir / "report.html") as tmp:  # last: the set is complete
        tmp.write_text(text, encoding="utf-8")
    return ReportResult(
        html=output_dir / "report.html",
        metrics=output_dir / "metrics.json",
        pictures=tuple(written),
        notes=tuple(found.notes),
        score=result,
    )
