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
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import pandas as pd

from pipeline._version import __version__
from pipeline.errors import InputError, UsageError
from pipeline.io.atomic import atomic_output
from pipeline.io.digest import sha256_of
from pipeline.io.keypoints import read_keypoints
from pipeline.io.validation import VALIDATION_FILE, validation_document, write_validation
from pipeline.model.constraints.inference import DEFAULT_TAU, infer_constraints
from pipeline.model.constraints.task import Method
from pipeline.model.evaluation.learning import prepare
from pipeline.model.evaluation.validation import (
    DEFAULT_FOLDS,
    DEFAULT_FRACTIONS,
    ONE_STD,
    TWO_STD,
    Calibration,
    CurvePoint,
    FoldResult,
    Summary,
    Validation,
    Violations,
    assign_folds,
    check_model,
    groups_of,
    summarise,
    training_subset,
)
from pipeline.model.mixture import DEFAULT_MIN_STD
from pipeline.model.relations.fuzzy import DEFAULT_EPSILON
from pipeline.plots.validation import validation_figure
from pipeline.stages.checks import Check, learning_checks, raise_first
from pipeline.stages.fitting import DEFAULT_IGNORE, FITTERS, FitOptions, Fitter, fit_table
from pipeline.stages.htmlreport import escape, figures_html, flat, page, png_bytes, table
from pipeline.stages.observations import (
    check_fit_limits,
    learning_observations,
    observation_columns,
)
from pipeline.stages.progress import progress_bar

__all__ = [
    "FIGURE_FILE",
    "REPORT_FILE",
    "ValidateOptions",
    "ValidateResult",
    "parse_fractions",
    "validate",
    "validate_table",
]

REPORT_FILE: Final = "report.html"
FIGURE_FILE: Final = "validation.png"
_LISTED_DEMOS: Final = 5  # violating demonstrations the report names per STTC


@dataclass(frozen=True, slots=True)
class ValidateOptions:
    """Parameters of the validate stage (all recorded in ``validation.json``).

    Attributes:
        folds: Number of folds k.
        group_by: Regular expression on the demonstration id giving its group
            (:func:`~pipeline.model.evaluation.validation.groups_of`); ``None``: one group per
            demonstration.
        fractions: Shares of each fold's training demonstrations the learning curve
            learns from; all of them (1) is always among them.
        method: ``apkm`` or ``symbolic``, as ``ttm-pipe infer --method``.
        epsilon, tau: As ``ttm-pipe infer`` takes them.
        ignore, min_std, max_components, seed, fitter: As ``ttm-pipe fit`` takes them.
        occurrences: Learn and check repeated actions as their occurrences, as
            ``ttm-pipe fit --occurrences``: numbered once over the whole table, so that
            the held-out demonstrations name them as the training ones do.
    """

    folds: int = DEFAULT_FOLDS
    group_by: str | None = None
    fractions: tuple[float, ...] = DEFAULT_FRACTIONS
    method: Method = "apkm"
    epsilon: float = DEFAULT_EPSILON
    tau: float = DEFAULT_TAU
    ignore: tuple[str, ...] = DEFAULT_IGNORE
    min_std: float = DEFAULT_MIN_STD
    max_components: int = 10
    seed: int = 0
    fitter: Fitter = "batched"
    occurrences: bool = False

    def check(self) -> None:
        """Raise :class:`UsageError` for an option out of range."""
        raise_first(
            [
                Check(self.folds < 2, "folds", f"must be at least 2, got {self.folds}"),  # noqa: PLR2004
                *learning_checks(
                    tau=self.tau,
                    epsilon=self.epsilon,
                    min_std=self.min_std,
                    max_components=self.max_components,
                    seed=self.seed,
                    method=self.method,
                    fitter=self.fitter,
                    fitters=FITTERS,
                ),
                Check(
                    not self.fractions or not all(0 < f <= 1 for f in self.fractions),
                    "fractions",
                    f"must lie in (0, 1], got {list(self.fractions)}",
                ),
            ]
        )
        if self.group_by is not None:
            try:
                re.compile(self.group_by)
            except re.error as err:
                msg = f"group_by {self.group_by!r} is not a regular expression: {err}"
                raise UsageError(msg, option="group_by") from err

    def curve(self) -> tuple[float, ...]:
        """The shares of the learning curve, ascending, each once, 1 among them."""
        return tuple(sorted({*self.fractions, 1.0}))

    def fit_options(self) -> FitOptions:
        """The options of the fit of each fold."""
        return FitOptions(
            ignore=self.ignore,
            min_std=self.min_std,
            max_components=self.max_components,
            seed=self.seed,
            fitter=self.fitter,
        )

    def parameters(self) -> dict[str, Any]:
        """The parameters as ``validation.json`` records them."""
        return {
            "folds": self.folds,
            "group_by": self.group_by,
            "fractions": list(self.curve()),
            "method": self.method,
            "epsilon": self.epsilon,
            "tau": self.tau,
            "min_std": self.min_std,
            "max_components": self.max_components,
            "seed": self.seed,
            "fitter": self.fitter,
            "ignore": sorted(set(self.ignore)),
            "occurrences": self.occurrences,
        }


def parse_fractions(text: str) -> tuple[float, ...]:
    """Parse ``--fractions``: shares in (0, 1], comma-separated.

    >>> parse_fractions("0.25, 0.5,1")
    (0.25, 0.5, 1.0)

    Raises:
        UsageError: An item is no number.
    """
    try:
        return tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError as err:
        msg = f"--fractions takes numbers in (0, 1], comma-separated, got {text!r}"
        raise UsageError(msg) from err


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
            f"observation pairs violate theirs (rate {_rate(v)}; {v.unclassified} fit no "
            "relation under the margin, left out)"
        )
        ssttcs = (
            f"validate: {len(final.ssttcs)} SSTTCs: {_share(c.share_1)} % of "
            f"{c.differences} held-out differences within 1 std, {_share(c.share_2)} % "
            f"within 2 (calibrated: {100 * ONE_STD:.1f} %, {100 * TWO_STD:.1f} %); of each "
            f"one's own component: {_share(own.share_1)} %, {_share(own.share_2)} %"
        )
        return [runs, sttcs, ssttcs, f"validate: report -> {self.report}, {self.figure}"]


def _groups(demos: list[str], options: ValidateOptions, source: Path | str) -> dict[str, str]:
    try:
        groups = groups_of(demos, options.group_by)
    except ValueError as err:
        msg = f"--group-by {options.group_by!r}: {err}"
        raise InputError(source, msg) from err
    found = len(set(groups.values()))
    if found < options.folds:
        what = "group" if options.group_by is not None else "demonstration"
        what = f"{what}{'' if found == 1 else 's'}"
        what += " (--group-by)" if options.group_by is not None else ""
        ignored = ", ".join(options.ignore) or "none"
        msg = (
            f"{found} {what} (ignoring {ignored}), fewer than the {options.folds} folds: "
            "pass a smaller --folds"
        )
        raise InputError(source, msg)
    return groups


def validate_table(
    table: pd.DataFrame,
    options: ValidateOptions | None = None,
    source: Path | str = "<DataFrame>",
    *,
    on_fit: Callable[[], None] | None = None,
    jobs: int | None = None,
) -> Validation:
    """Cross-validate the model of a keypoint table (columns of the keypoint schema).

    Each fold's model is learned by :func:`~pipeline.stages.fitting.fit_table` (``jobs`` as
    there) and :func:`~pipeline.model.constraints.inference.infer_constraints`, at each share of
    :meth:`ValidateOptions.curve`; ``on_fit`` is called after each.

    Raises:
        InputError: Fewer demonstrations (or groups) than folds, a demonstration that
            ``group_by`` does not match, or a training set with fewer than two actions
            (naming ``source``).
        UsageError: An option is out of range.
    """
    options = options or ValidateOptions()
    options.check()
    # Numbered over the whole table (fit_table below then finds no repeat to number).
    kept = learning_observations(
        table, options.ignore, occurrences=options.occurrences, source=source
    )
    check_fit_limits(kept, source)
    prepared = prepare(*observation_columns(kept))
    groups = _groups(list(prepared.demos), options, source)
    try:
        folds = assign_folds(groups, options.folds)
    except ValueError as err:  # not reached: _groups checked the count
        raise InputError(source, str(err)) from err
    index = {d: i for i, d in enumerate(prepared.demos)}
    demo_ids = kept["demo_id"].astype(str)
    curve = []
    for fraction in options.curve():
        results = []
        for f, held_out in enumerate(folds):
            others = [d for d in prepared.demos if d not in held_out]  # whole groups
            training = training_subset(others, fraction, f)
            apkm = fit_table(
                kept[demo_ids.isin(training)], options.fit_options(), source=source, jobs=jobs
            )
            model = infer_constraints(
                apkm, epsilon=options.epsilon, tau=options.tau, method=options.method
            )
            checks = {d: check_model(model, apkm, prepared.blocks[index[d]], d) for d in held_out}
            results.append(FoldResult.of(f, len(training), model, checks))
            if on_fit is not None:
                on_fit()
        curve.append(CurvePoint(fraction, summarise(results)))
    return Validation(folds, groups, tuple(curve))


def _rate(v: Violations) -> str:
    return "n/a" if v.rate is None else f"{v.rate:.4f}"


def _share(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.1f}"


def _calibration_cells(c: Calibration) -> tuple[str, str, str]:
    return (str(c.differences), _share(c.share_1), _share(c.share_2))


def _summary_rows(summary: Summary) -> list[tuple[str, str]]:
    v, c, own = summary.violations, summary.calibration, summary.component
    return [
        ("STTCs learned (over the folds)", str(len(summary.sttcs))),
        ("held-out observation pairs checked", str(v.checked)),
        ("of them violating their STTC", str(v.violated)),
        ("violation rate", _rate(v)),
        ("observation pairs left out (no relation under the margin)", str(v.unclassified)),
        ("SSTTCs learned (over the folds)", str(len(summary.ssttcs))),
        ("held-out differences", str(c.differences)),
        (f"within 1 std, % (calibrated: {100 * ONE_STD:.1f})", _share(c.share_1)),
        (f"within 2 std, % (calibrated: {100 * TWO_STD:.1f})", _share(c.share_2)),
        ("held-out differences of each SSTTC's own component", str(own.differences)),
        ("of them within 1 std, %", _share(own.share_1)),
        ("of them within 2 std, %", _share(own.share_2)),
    ]


def _report_html(validation: Validation, doc: dict[str, Any], title: str, figure: bytes) -> str:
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
                _rate(f.violations),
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
                _rate(p.summary.violations),
                str(len(p.summary.ssttcs)),
                _share(p.summary.calibration.share_1),
                _share(p.summary.calibration.share_2),
                _share(p.summary.component.share_1),
                _share(p.summary.component.share_2),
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
                _rate(c.violations),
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
    html = _report_html(validation, doc, title, png)
    output = output_dir / VALIDATION_FILE
    write_validation(doc, output)
    figure = output_dir / FIGURE_FILE
    with atomic_output(figure) as tmp:
        tmp.write_bytes(png)
    report = output_dir / REPORT_FILE
    with atomic_output(report) as tmp:  # last: the set is complete
        tmp.write_text(html, encoding="utf-8")
    return ValidateResult(output, figure, report, validation, time.perf_counter() - began)
