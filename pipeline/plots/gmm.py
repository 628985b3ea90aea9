"""The GMMs of an action pair's APKM, shaded by fuzzy time point relation.

As in the paper's figure ``fig:gmm-example`` (section "Estimating Degrees of
Memberships to Temporal Relations"): the samples of one keypoint difference
``d = t1 - t2`` as a density histogram, the mixture density ``f`` in black, and its
area split by the point relation it counts for, with the equality margin
``[-eps, eps]`` between dashed lines.

**What is shaded.** The degrees of :func:`pipeline.model.relations.fuzzy.point_degrees` are the
mass of the mixture with each component cut to the observed range of the differences
and renormalised there (its weight as fitted): that density, ``f``, is the black curve,
zero outside the samples' range. Its area (which is 1) is cut into three:

* red, ``before``: under ``f`` left of ``-eps``;
* blue, ``equals``: under ``f`` within ``[-eps, eps]``;
* green, ``after``: under ``f`` right of ``eps``.

So each coloured area is exactly the degree of its relation, and the legend quotes
them. A set of one distinct value is a point mass there: its one component is drawn
at the floor std, all in the colour of the value's relation. The density is drawn on a
grid that is dense around each component and at the ends of the range, so the shaded
polygons hold their degrees to well within 1e-3.
"""

from __future__ import annotations

from typing import Final

import matplotlib as mpl

mpl.use("Agg")  # files only: no display is needed or wanted

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from numpy.typing import NDArray
from scipy.stats import norm

from pipeline.model.apkm import PairModel
from pipeline.model.mixture import Mixture
from pipeline.model.relations.allen import KEYPOINTS, Keypoints, PointRelation
from pipeline.model.relations.fuzzy import counted_margin, point_degrees
from pipeline.plots.timeline import shown

__all__ = ["COLOURS", "KEYPOINT_LABELS", "gmm_figure", "gmm_panel", "mixture_densities"]

COLOURS: Final[dict[PointRelation, str]] = {
    "before": "#d62728",
    "equals": "#1f77b4",
    "after": "#2ca02c",
}
"""Fill colour of each point relation, as in the paper's figure."""

KEYPOINT_LABELS: Final[dict[Keypoints, str]] = {
    "ss": "start(a1) - start(a2)",
    "se": "start(a1) - end(a2)",
    "es": "end(a1) - start(a2)",
    "ee": "end(a1) - end(a2)",
}

_TAIL: Final = 8.0  # stds past each component: the mass beyond is below 1e-15
_GRID: Final = 1500  # points over the whole axis
_LOCAL: Final = 400  # more points within each component's +-_TAIL stds
_ALPHA: Final = 0.45


def mixture_densities(
    m: Mixture, x: NDArray[np.float64], support: tuple[float, float]
) -> NDArray[np.float64]:
    """Return the density ``f`` of ``m`` cut to ``support`` at ``x``, (n,), 1/s.

    Each component is restricted to ``support`` (seconds) and renormalised there, its
    weight as fitted; a support of one point gives the uncut density.
    """
    lo, hi = support
    parts = m.weights[:, None] * norm.pdf(x[None, :], m.means[:, None], m.stds[:, None])
    if hi <= lo:
        whole: NDArray[np.float64] = parts.sum(axis=0)
        return whole
    inside = norm.cdf(hi, m.means, m.stds) - norm.cdf(lo, m.means, m.stds)
    within = (x >= lo) & (x <= hi)
    cut = parts / np.maximum(inside, np.finfo(float).tiny)[:, None]
    return np.where(within, cut.sum(axis=0), 0.0)


def _grid(m: Mixture, support: tuple[float, float], eps: float) -> NDArray[np.float64]:
    lo = min(support[0], float(np.min(m.means - _TAIL * m.stds)), -eps)
    hi = max(support[1], float(np.max(m.means + _TAIL * m.stds)), eps)
    lo, hi = lo - 0.03 * (hi - lo), hi + 0.03 * (hi - lo)  # the margin's lines off the frame
    # The density jumps at the ends of the range: points just inside and outside them.
    edges = [
        support[0],
        support[1],
        np.nextafter(support[0], -np.inf),
        np.nextafter(support[1], np.inf),
    ]
    pieces = [np.linspace(lo, hi, _GRID), np.array([-eps, eps, *edges])]
    pieces += [
        np.linspace(mu - _TAIL * sd, mu + _TAIL * sd, _LOCAL)
        for mu, sd in zip(m.means, m.stds, strict=True)
    ]
    return np.unique(np.concatenate(pieces))


def _fill(
    ax: Axes,
    x: NDArray[np.float64],
    band: tuple[NDArray[np.float64], NDArray[np.float64]],
    relation: PointRelation,
) -> None:
    """Fill between the lower and upper curve of ``band`` over ``x``."""
    lower, upper = band
    if len(x) < 2:  # noqa: PLR2004 - a polygon needs two points on the axis
        return
    area = ax.fill_between(
        x, lower, upper, color=COLOURS[relation], alpha=_ALPHA, linewidth=0, label=f"_{relation}"
    )
    area.set_gid(relation)


def _draw(  # noqa: PLR0913 - the axes, the pair and how to read its labels
    ax: Axes,
    pair: PairModel,
    keypoints: Keypoints,
    eps: float,
    title: str,
    *,
    resolution: float,
) -> None:
    """Draw one GMM of ``pair`` into ``ax`` (see the module docstring)."""
    samples = np.asarray(pair.samples[keypoints], dtype=np.float64)
    m = pair.mixtures[keypoints]
    support = (float(samples.min()), float(samples.max()))
    degrees = point_degrees(m, eps, support, resolution)
    cut = counted_margin(eps, resolution)  # where the degrees are cut; eps on a frame grid
    x = _grid(m, support, cut)
    f = mixture_densities(m, x, support)
    bins = int(np.clip(np.ceil(2 * np.sqrt(samples.size)), 5, 60))
    ax.hist(
        samples,
        bins=bins,
        density=True,
        color="0.8",
        edgecolor="0.6",
        linewidth=0.5,
        label="samples",
    )
    zero = np.zeros_like(x)
    if support[1] <= support[0]:  # one value: all of it is that value's relation
        value = support[0]
        relation: PointRelation = (
            "before" if value < -cut else "after" if value > cut else "equals"
        )
        _fill(ax, x, (zero, f), relation)
    else:
        left, right = x <= -cut, x >= cut
        middle = ~(x < -cut) & ~(x > cut)
        _fill(ax, x[left], (zero[left], f[left]), "before")
        _fill(ax, x[middle], (zero[middle], f[middle]), "equals")
        _fill(ax, x[right], (zero[right], f[right]), "after")
    (curve,) = ax.plot(x, f, color="black", linewidth=1.2, label="mixture density f (cut)")
    margin, _ = (ax.axvline(e, color="0.3", linestyle="--", linewidth=0.9) for e in (-eps, eps))
    margin.set_label(f"±eps = {eps:g} s")
    # Proxies: a relation whose area is too small to draw still shows its degree.
    shades = [
        Patch(color=COLOURS[r], alpha=_ALPHA, label=f"{r} {degrees[r]:.3f}") for r in COLOURS
    ]
    bars = Patch(facecolor="0.8", edgecolor="0.6", label=f"samples (n={samples.size})")
    handles = [bars, *shades, curve, margin]
    ax.set_xlabel(f"{KEYPOINT_LABELS[keypoints]} [s]")
    ax.set_ylabel("density [1/s]")
    ax.set_ylim(bottom=0)
    ax.set_title(shown(title or f"{pair.a1} | {pair.a2}: {keypoints}"), fontsize=9)
    ax.legend(handles=handles, fontsize=7, frameon=False, loc="upper right")


def gmm_figure(
    pair: PairModel,
    keypoints: Keypoints,
    eps: float,
    ax_title: str = "",
    resolution: float = 0.0,
) -> Figure:
    """Draw the GMM of one keypoint difference of ``pair``, shaded by point relation.

    Args:
        pair: The APKM of (a1, a2): samples and GMMs of ss, se, es, ee (seconds).
        keypoints: Which of the four differences.
        eps: Equality margin (s).
        ax_title: Title of the plot (default: the pair and the keypoints).
        resolution: Frame period (s) of the labels, 0 for none: the shading is cut
            where the degrees are (:func:`~pipeline.model.relations.fuzzy.counted_margin`).
    """
    figure = Figure(figsize=(7, 4), layout="constrained")
    _draw(figure.add_subplot(), pair, keypoints, eps, ax_title, resolution=resolution)
    return figure


def gmm_panel(pair: PairModel, eps: float, resolution: float = 0.0) -> Figure:
    """Draw all four GMMs of ``pair`` (ss, se / es, ee) in a 2 x 2 panel."""
    figure = Figure(figsize=(11, 7.5), layout="constrained")
    axes = figure.subplots(2, 2, squeeze=False)
    for ax, keypoints in zip(axes.ravel(), KEYPOINTS, strict=True):
        title = f"{keypoints}: {KEYPOINT_LABELS[keypoints]}"
        _draw(ax, pair, keypoints, eps, title, resolution=resolution)
    figure.suptitle(shown(f"APKM of a1 = {pair.a1!r}, a2 = {pair.a2!r} (n = {pair.n} pairs)"))
    return figure
