"""The validate stage: k-fold cross-validation of the learned model, no truth needed.

The demonstrations of a keypoint table are split into folds, by demonstration or by
group (``--group-by``: a regular expression on the demonstration id, e.g. the subject,
so that no person is on both sides; :func:`~pipeline.model.evaluation.validation.assign_folds`).
For each fold a model is learned on the other folds with the fit and infer stages' own
code (:func:`~pipeline.stages.fitting.fit_table`,
:func:`~pipeline.model.constraints.inference.infer_constraints`), then its STTCs and SSTTCs are
checked on each held-out demonstration (:mod:`pipeline.model.evaluation.validation`). The learning
curve does the same from shares of each fold's training demonstrations.

The output folder gets ``validation.json`` (:mod:`pipeline.io.validation`), the figure
``validation.png`` (:mod:`pipeline.plots.validation`) and, last, ``report.html``. All
is computed before anything is written, and every file goes through a temporary one.

The stage's parts: its parameters (:mod:`~pipeline.stages.validate.options`), the fold
loop (:mod:`~pipeline.stages.validate.folds`) and the page
(:mod:`~pipeline.stages.validate.report`); here, the run that reads the table and writes
the files.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from pipeline._version import __version__
from pipeline.io.atomic import atomic_output
from pipeline.io.digest import sha256_of
from pipeline.io.keypoints import read_keypoints
from pipeline.io.validation import VALIDATION_FILE, validation_document, write_validation
from pipeline.model.evaluation.validation import ONE_STD, TWO_STD, Validation
from pipeline.plots.validation import validation_figure
from pipeline.stages.htmlreport import png_bytes
from pipeline.stages.progress import progress_bar
from pipeline.stages.validate.folds import validate_table
from pipeline.stages.validate.options import ValidateOptions, parse_fractions
from pipeline.stages.validate.report import (
    FIGURE_FILE,
    REPORT_FILE,
    rate_text,
    report_html,
    share_text,
)

__all__ = [
    "FIGURE_FILE",
    "REPORT_FILE",
    "ValidateOptions",
    "ValidateResult",
    "parse_fractions",
    "validate",
    "validate_table",
]


@dataclass(frozen=True, slots=True)
class ValidateResult:
    """What a validate run did and wrote.

    Attributes:
        output: ``validation.json``.
        figure: ``validation.png``.
        report: ``report.html``.
        validation: The figures.
        seconds: Wall time of the run.
    """

    output: Path
    figure: Path
    report: Path
    validation: Validation
    seconds: float

    def lines(self) -> list[str]:
        """The status lines of the run: what ran, the overall figures, the report."""
        final, curve = self.validation.final, self.validation.curve
        folds = len(self.validation.folds)
        v, c, own = final.violations, final.calibration, final.component
        runs = (
            f"validate: {folds} folds of {len(self.validation.groups)} demonstrations, "
            f"{folds * len(curve)} fits ({len(curve)} points of the learning curve) -> "
            f"{self.output} ({self.seconds:.1f} s)"
        )
        sttcs = (
            f"validate: {len(final.sttcs)} STTCs: {v.violated} of {v.checked} held-out "
            f"observation pairs violate theirs (rate {rate_text(v)}; {v.unclassified} fit no "
            "relation under the margin, left out)"
        )
        ssttcs = (
            f"validate: {len(final.ssttcs)} SSTTCs: {share_text(c.share_1)} % of "
            f"{c.differences} held-out differences within 1 std, {share_text(c.share_2)} % "
            f"within 2 (calibrated: {100 * ONE_STD:.1f} %, {100 * TWO_STD:.1f} %); of each "
            f"one's own component: {share_text(own.share_1)} %, {share_text(own.share_2)} %"
        )
        return [runs, sttcs, ssttcs, f"validate: report -> {self.report}, {self.figure}"]


def validate(
    keypoints: Path | str,
    output_dir: Path | str,
    options: ValidateOptions | None = None,
    *,
    show_progress: bool = True,
    jobs: int | None = None,
) -> ValidateResult:
    """Cross-validate the model of the keypoint table ``keypoints``; write ``output_dir``.

    Args:
        keypoints: A keypoint table (``keypoints.parquet``).
        output_dir: Folder for ``validation.json``, ``validation.png`` and
            ``report.html`` (made if missing; other files in it are kept).
        options: The parameters.
        show_progress: Show a progress bar of the fits on stderr (if it is a terminal).
        jobs: Worker processes of each fit, as ``ttm-pipe fit --jobs``.

    Raises:
        InputError: The table cannot be read, or has fewer demonstrations (or groups)
            than folds, or a demonstration ``group_by`` does not match.
        UsageError: An option is out of range.
        OutputError: A file cannot be written.
    """
    began = time.perf_counter()
    options = options or ValidateOptions()
    options.check()
    keypoints, output_dir = Path(keypoints), Path(output_dir)
    table_ = read_keypoints(keypoints)
    with progress_bar() as progress:
        task = progress.add_task(
            "validate", total=options.folds * len(options.curve()), visible=show_progress
        )
        validation = validate_table(
            table_, options, keypoints, on_fit=lambda: progress.advance(task), jobs=jobs
        )
    source = {"path": str(keypoints), "sha256": sha256_of(keypoints)}
    doc = validation_document(validation, source, options.parameters(), __version__)
    title = keypoints.parent.name or keypoints.stem
    png = png_bytes(validation_figure(validation, title))
    html = report_html(validation, doc, title, png)
    output = output_dir / VALIDATION_FILE
    write_validation(doc, output)
    figure = output_dir / FIGURE_FILE
    with atomic_output(figure) as tmp:
        tmp.write_bytes(png)
    report = output_dir / REPORT_FILE
    with atomic_output(report) as tmp:  # last: the set is complete
        tmp.write_text(html, encoding="utf-8")
    return ValidateResult(output, figure, report, validation, time.perf_counter() - began)
