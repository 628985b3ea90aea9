"""The sections of ``report.html``: parameters, metrics, STTCs, structure, plan, pictures.

:func:`page_html` puts the page together: the inputs and what had to be left out, the
parameters, the metrics against a truth (when one is given), the STTCs in the order
chosen and the dropped candidates, the subtasks, SSTTCs and durations, the plan of all
actions (or why there is none), and the pictures.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final

from pipeline.model.constraints.task import STTC, TaskConstraints
from pipeline.model.evaluation.scoring import Score, Triple, truth_relation
from pipeline.model.evaluation.truth import Truth
from pipeline.model.planning.plan import Plan, ssttcs_within_one_std, within_one_std
from pipeline.stages.htmlreport import escape, figures_html, flat, num, page, table

__all__ = ["page_html"]

_WORST_TARGETS: Final = 10  # SSTTCs the plan section lists when they are off by > 1 std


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
        f"(<code>ttm-pipe plan</code>, order {escape(plan.parameters.config.order)}): "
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


def page_html(  # noqa: PLR0913 - the report's parts
    model: TaskConstraints,
    inputs: Sequence[tuple[str, str, str]],
    notes: Sequence[str],
    scored: tuple[Score, Truth] | None,
    pictures: Sequence[tuple[str, str, bytes]],
    *,
    plan: Plan | str,
) -> str:
    """The page: ``inputs`` as (kind, path, sha256), ``pictures`` as (file, caption, PNG)."""
    notes_html = "".join(f'<li class="note">{escape(n)}</li>' for n in notes)
    return page(
        "ttm-pipe report",
        [
            "<h1>Temporal task model</h1>",
            table(("input", "path", "sha256"), inputs),
            f"<ul>{notes_html}</ul>" if notes else "",
            "<h2>Parameters</h2>",
            table(("parameter", "value"), flat(model.parameters.as_dict())),
            _metrics_html(*scored) if scored is not None else "",
            _sttcs_html(model, scored),
            _structure_html(model),
            _plan_html(plan),
            figures_html(pictures),
        ],
    )
