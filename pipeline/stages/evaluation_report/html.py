"""The evaluation report's HTML sections: inputs, final figures, methods compared, noise sweep."""

from __future__ import annotations

import pandas as pd

from pipeline.io.evaluation import RUN_FILE
from pipeline.io.evaluation_folder import EvaluationRun
from pipeline.io.inputs import locate_recorded
from pipeline.stages.htmlreport import escape, figures_html, flat, num, table

__all__ = ["comparison_html", "final_html", "inputs_html", "noise_html"]


def inputs_html(name: str, run: EvaluationRun) -> str:
    """The section of one run: its inputs (where they are now) and its parameters."""
    doc = run.run

    def shown(kind: str) -> str:
        """Where the input is now (its path is relative to evaluation.json), else as recorded."""
        recorded = str(doc[kind]["path"])
        return str(locate_recorded(recorded, run.folder / RUN_FILE) or recorded)

    inputs = [
        ("evaluation", str(run.folder), ""),
        ("dataset", shown("dataset"), doc["dataset"]["sha256"]),
        ("truth", shown("truth"), doc["truth"]["sha256"]),
    ]
    about = [
        ("demonstrations in the dataset", str(doc["demonstrations"])),
        ("ttm-pipe", doc["ttm_pipe"]),
        *flat(doc["parameters"]),
    ]
    return (
        f"<h2>{escape(name)}</h2>"
        + table(("input", "path", "sha256"), inputs)
        + table(("parameter", "value"), about)
    )


def final_html(final: pd.DataFrame) -> str:
    """The section of the final figures: the rows of ``summary.csv``."""
    rows = [
        (
            r["dataset"],
            r["method"],
            str(r["step"]),
            f"{num(r['precision_mean'])} ± {num(r['precision_std'])}",
            f"{num(r['recall_mean'])} ± {num(r['recall_std'])}",
            f"{r['correct']} of {r['scenarios']}",
            str(r["fp"]),
            str(r["entailed_fp"]),
        )
        for r in final.to_dict("records")
    ]
    head = (
        "dataset",
        "method",
        "demonstrations",
        "precision (mean ± std)",
        "recall (mean ± std)",
        "correct scenarios",
        "FPs",
        "of them entailed",
    )
    note = (
        "<p>Over the scenarios, after the given number of demonstrations (std: over "
        "the scenarios, ddof 0). FPs: the false positives of all scenarios at that step, "
        "the truth's entailed ones included; of them entailed: those the truth entails "
        "by composition.</p>"
    )
    return "<h2>Final figures</h2>" + note + table(head, rows)


def comparison_html(comparison: pd.DataFrame) -> str:
    """The section of the methods compared step by step: the rows of ``comparison.csv``."""
    rows = [
        (
            r["dataset"],
            r["measure"],
            f"{r['method']} against {r['other']}",
            str(r["steps"]),
            f"{r['ahead']} ({r['significantly_ahead']})",
            str(r["level"]),
            f"{r['behind']} ({r['significantly_behind']})",
        )
        for r in comparison.to_dict("records")
    ]
    head = (
        "dataset",
        "measure",
        "methods",
        "steps",
        "ahead (significantly)",
        "level",
        "behind (significantly)",
    )
    note = (
        "<p>At how many steps the first method's mean over the scenarios (for correct "
        "scenarios, their share) is above the other's, level with it or below; "
        "significantly: a paired sign test over the scenarios gives p &lt; 0.05, each "
        "step tested on its own, so that over many steps a few may be so by chance.</p>"
    )
    return "<h2>Methods compared, step by step</h2>" + note + table(head, rows)


def noise_html(sweep: pd.DataFrame, name: str, png: bytes) -> str:
    """The section of the noise sweep: its figure (``png``, the file ``name``) and rows."""
    caption = (
        "Per task: precision and recall (bands: one std) and correct learning scenarios "
        "after the last demonstration, against the boundary sigma of the truth's "
        "annotation noise"
    )
    rows = [
        (
            r["task"],
            repr(float(r["boundary"])),
            r["method"],
            str(r["demos"]),
            str(r["scenarios"]),
            f"{num(r['precision_mean'])} ± {num(r['precision_std'])}",
            f"{num(r['recall_mean'])} ± {num(r['recall_std'])}",
            f"{r['correct_share']:.1f}",
            (
                f"{r['behind_recall']} / {r['behind_correct']} "
                f"({r['significantly_behind_recall']} / {r['significantly_behind_correct']})"
            ),
        )
        for r in sweep.to_dict("records")
    ]
    head = (
        "task",
        "boundary sigma (s)",
        "method",
        "demonstrations",
        "scenarios",
        "precision (mean ± std)",
        "recall (mean ± std)",
        "correct scenarios (%)",
        "steps behind in recall / correct scenarios (significantly)",
    )
    note = (
        "<p>Each evaluation of a task evaluated at two or more boundary sigmas (its "
        "truth's <code>parameters.noise.boundary</code>; 0 for a truth that records no "
        "noise), after its last demonstration (std: over the scenarios, ddof 0). "
        "Evaluations whose truth is not found, or has changed since (sha256), have no "
        "noise level and are left out. Steps behind: at how many of all the steps the "
        "method's mean recall, or its number of correct scenarios, is below the other "
        "method's; significantly: of those, at how many a paired sign test over the "
        "scenarios gives p &lt; 0.05 (each step on its own).</p>"
    )
    section = figures_html([(name, caption, png)], "Noise sweep")
    return section + note + table(head, rows)
