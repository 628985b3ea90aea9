"""The cross-validation's figure: held-out checks against the number of training demos.

:func:`validation_figure` draws, for each point of the learning curve (the folds learned
from a share of their training demonstrations, :mod:`pipeline.model.evaluation.validation`), at the
mean number of demonstrations learned from:

- left, the held-out violation rate of every STTC (thin grey lines) and over all of
  them (bold): a converged model keeps it flat, a model that has not seen enough
  demonstrations still changes;
- right, the share of held-out differences within one and two stds of each SSTTC's mean
  (thin lines) and over all of them (bold; dashed: over the differences of each
  SSTTC's own component), against the 68.3 % and 95.4 % of a calibrated Gaussian.
"""

from __future__ import annotations

import math

import matplotlib as mpl

mpl.use("Agg")  # files only

from matplotlib.figure import Figure

from pipeline.model.evaluation.validation import ONE_STD, TWO_STD, Calibration, Validation

__all__ = ["validation_figure"]

_COLOUR = {1: "tab:blue", 2: "tab:orange"}


def _value(x: float | None) -> float:
    return math.nan if x is None else x  # a gap in the line where nothing was checked


def _within(c: Calibration | None, k: int) -> float:
    """The share of ``c`` within ``k`` std (1 or 2); NaN for none."""
    if c is None:
        return math.nan
    return _value(c.share_1 if k == 1 else c.share_2)


def validation_figure(validation: Validation, title: str) -> Figure:
    """Violation rates and calibration against the mean number of training demos."""
    curve = validation.curve
    x = [p.summary.mean_training for p in curve]
    figure = Figure(figsize=(10.4, 3.8), layout="constrained")
    rates, shares = figure.subplots(1, 2)
    figure.suptitle(f"{title}: {len(validation.folds)}-fold cross-validation", fontsize=10)

    sttc_rates = [
        {(c.a1, c.relation, c.a2): c.violations.rate for c in p.summary.sttcs} for p in curve
    ]
    highest = 0.0
    for key in sorted({key for point in sttc_rates for key in point}):
        ys = [_value(point.get(key)) for point in sttc_rates]
        highest = max([highest, *(y for y in ys if not math.isnan(y))])
        rates.plot(x, ys, "-", color="tab:gray", alpha=0.35, linewidth=0.7)
    overall = [_value(p.summary.violations.rate) for p in curve]
    highest = max([highest, *(y for y in overall if not math.isnan(y))])
    rates.plot(x, overall, "-o", color="tab:red", markersize=3, label="all STTCs")
    rates.plot([], [], "-", color="tab:gray", alpha=0.6, linewidth=0.7, label="each STTC")
    rates.set_ylim(0, max(0.05, 1.1 * highest))
    last = curve[-1].summary.violations
    rates.set_title(
        f"STTCs: held-out violation rate ({last.violated} of {last.checked} at the right)",
        fontsize=9,
    )
    rates.set_ylabel("violated / checked observation pairs")

    calibrations = [
        {(g.a1, g.a2, g.relation, g.keypoints): g.calibration for g in p.summary.ssttcs}
        for p in curve
    ]
    for gaussian in sorted({g for point in calibrations for g in point}):
        for k, colour in _COLOUR.items():
            ys = [_within(point.get(gaussian), k) for point in calibrations]
            shares.plot(x, ys, "-", color=colour, alpha=0.12, linewidth=0.6)
    for k, colour in _COLOUR.items():
        every = [_within(p.summary.calibration, k) for p in curve]
        own = [_within(p.summary.component, k) for p in curve]
        shares.plot(x, every, "-o", color=colour, markersize=3, label=f"within {k} std")
        shares.plot(
            x, own, "--", color=colour, linewidth=1, label=f"within {k} std, own component"
        )
        expected = ONE_STD if k == 1 else TWO_STD
        shares.axhline(expected, color=colour, linestyle=":", linewidth=0.8)
    shares.set_ylim(0, 1.05)
    shares.set_title(
        f"SSTTCs: held-out differences within 1 and 2 std (dotted: {ONE_STD:.1%}, {TWO_STD:.1%})",
        fontsize=9,
    )
    shares.set_ylabel("share of held-out differences")
    for ax in (rates, shares):
        ax.set_xlabel("training demonstrations (mean over the folds)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    return figure
