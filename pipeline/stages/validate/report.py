"""The validate stage's ``report.html``: the held-out figures, overall and by fold.

:func:`report_html` is the page of a validation: its input and parameters, the overall
figures of the models learned on all the other folds, the learning curve (the figure
``validation.png`` and its table), each fold, and each STTC and SSTTC, the worst first.
:func:`rate_text` and :func:`share_text` write a rate and a share as the page and the
stage's status lines show them.
"""

from __future__ import annotations

from typing import Any, Final

from pipeline.model.evaluation.validation import (
    ONE_STD,
    TWO_STD,
    Calibration,
    Summary,
    Validation,
    Violations,
)
from pipeline.stages.htmlreport import escape, figures_html, flat, page, table

__all__ = ["FIGURE_FILE", "REPORT_FILE", "rate_text", "report_html", "share_text"]

REPORT_FILE: Final = "report.html"
FIGURE_FILE: Final = "validation.png"
_LISTED_DEMOS: Final = 5  # violating demonstrations the report names per STTC


def rate_text(v: Violations) -> str:
    """A violation rate to four places, ``n/a`` when nothing was checked."""
    return "n/a" if v.rate is None else f"{v.rate:.4f}"


def share_text(x: float | None) -> str:
    """A share as a percentage to one place, ``n/a`` when there is none."""
    return "n/a" if x is None else f"{100 * x:.1f}"


def _calibration_cells(c: Calibration) -> tuple[str, str, str]:
    return (str(c.differences), share_text(c.share_1), share_text(c.share_2))


def _summary_rows(summary: Summary) -> list[tuple[str, str]]:
    v, c, own = summary.violations, summary.calibration, summary.component
    return [
        ("STTCs learned (over the folds)", str(len(summary.sttcs))),
        ("held-out observation pairs checked", str(v.checked)),
        ("of them violating their STTC", str(v.violated)),
        ("violation rate", rate_text(v)),
        ("observation pairs left out (no relation under the margin)", str(v.unclassified)),
        ("SSTTCs learned (over the folds)", str(len(summary.ssttcs))),
        ("held-out differences", str(c.differences)),
        (f"within 1 std, % (calibrated: {100 * ONE_STD:.1f})", share_text(c.share_1)),
        (f"within 2 std, % (calibrated: {100 * TWO_STD:.1f})", share_text(c.share_2)),
        ("held-out differences of each SSTTC's own component", str(own.differences)),
        ("of them within 1 std, %", share_text(own.share_1)),
        ("of them within 2 std, %", share_text(own.share_2)),
    ]


def report_html(validation: Validation, doc: dict[str, Any], title: str, figure: bytes) -> str:
    """The page of ``validation``: ``doc`` is its ``validation.json``, ``figure`` its PNG."""
    final = validation.final
    inputs = table(
        ("input", "path", "sha256"),
        [("keypoint table", doc["keypoints"]["path"], doc["keypoints"]["sha256"])],
    )
    about = table(
        ("parameter", "value"),
        [
            ("demonstrations", str(doc["demonstrations"])),
            ("groups", str(doc["groups"])),
            ("ttm-pipe", doc["ttm_pipe"]),
            *flat(doc["parameters"]),
        ],
    )
    intro = (
        "<p>Each fold's model is learned (fit and infer) on the other folds and checked on "
        "the fold's held-out demonstrations. An STTC is checked on every observation pair "
        "of its two actions, classified crisply with the model's equality margin; pairs "
        "that fit no Allen relation under the margin are left out, and a demonstration "
        "without both actions does not count. An SSTTC is checked on every held-out "
        "difference of its keypoints; <em>own component</em>: the differences the "
        "training GMM assigns to the SSTTC's component.</p>"
    )
    folds = table(
        (
            "fold",
            "held out",
            "training",
            "STTCs",
            "checked",
            "violated",
            "rate",
            "SSTTCs",
            "differences",
            "within 1 std, %",
            "within 2 std, %",
        ),
        [
            (
                str(f.fold),
                str(len(f.held_out)),
                str(f.training),
                str(f.sttcs),
                str(f.violations.checked),
                str(f.violations.violated),
                rate_text(f.violations),
                str(f.ssttcs),
                *_calibration_cells(f.calibration),
            )
            for f in final.folds
        ],
    )
    curve = table(
        (
            "share of training",
            "training (mean)",
            "STTCs",
            "violation rate",
            "SSTTCs",
            "within 1 std, %",
            "within 2 std, %",
            "own component: 1 std, %",
            "2 std, %",
        ),
        [
            (
                f"{p.fraction:g}",
                f"{p.summary.mean_training:.1f}",
                str(len(p.summary.sttcs)),
                rate_text(p.summary.violations),
                str(len(p.summary.ssttcs)),
                share_text(p.summary.calibration.share_1),
                share_text(p.summary.calibration.share_2),
                share_text(p.summary.component.share_1),
                share_text(p.summary.component.share_2),
            )
            for p in validation.curve
        ],
    )
    worst = sorted(
        final.sttcs,
        key=lambda c: (-(c.violations.rate or 0.0), -c.violations.violated, c.a1, c.a2),
    )
    sttcs = table(
        ("a1", "relation", "a2", "folds", "demos", "checked", "violated", "rate", "violating"),
        [
            (
                c.a1,
                c.relation,
                c.a2,
                str(c.folds),
                str(c.demos),
                str(c.violations.checked),
                str(c.violations.violated),
                rate_text(c.violations),
                ", ".join(c.violating[:_LISTED_DEMOS])
                + (
                    f" and {len(c.violating) - _LISTED_DEMOS} more"
                    if len(c.violating) > _LISTED_DEMOS
                    else ""
                ),
            )
            for c in worst
        ],
    )
    least = sorted(
        final.ssttcs,
        key=lambda g: (
            g.calibration.share_2 if g.calibration.share_2 is not None else 2.0,
            g.a1,
            g.a2,
        ),
    )
    ssttcs = table(
        (
            "a1",
            "a2",
            "relation",
            "keypoints",
            "folds",
            "differences",
            "within 1 std, %",
            "within 2 std, %",
            "own component",
            "1 std, %",
            "2 std, %",
        ),
        [
            (
                g.a1,
                g.a2,
                g.relation,
                g.keypoints,
                str(g.folds),
                *_calibration_cells(g.calibration),
                *_calibration_cells(g.component),
            )
            for g in least
        ],
    )
    caption = (
        "Held-out violation rate of each STTC and over all, and the share of held-out "
        "differences within 1 and 2 stds of each SSTTC and over all, against the number "
        "of training demonstrations"
    )
    return page(
        f"ttm-pipe validation: {title}",
        [
            f"<h1>Validation: {escape(title)}</h1>",
            intro,
            inputs,
            about,
            "<h2>Overall (learned on all the other folds)</h2>",
            table(("figure", "value"), _summary_rows(final)),
            figures_html([(FIGURE_FILE, caption, figure)], "Learning curve"),
            curve,
            "<h2>Folds</h2>",
            folds,
            f"<h2>STTCs ({len(final.sttcs)}, most violated first)</h2>",
            sttcs,
            f"<h2>SSTTCs ({len(final.ssttcs)}, least within 2 std first)</h2>",
            ssttcs,
        ],
    )
