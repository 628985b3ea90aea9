"""Fuzzy time point and time interval relations of an APKM.

The paper (section "Estimating Degrees of Memberships to Temporal Relations") turns
each GMM of keypoint differences ``d = t1 - t2`` into degrees of membership to the three
time point relations, and the four GMMs of an action pair into degrees of membership to
the 13 Allen relations (docs/design.md, "Infer", steps 1 and 2).

**Point relations.** The degree of ``before`` is the mixture's mass below ``-eps``,
that of ``after`` its mass above ``eps``, and ``equals`` is what lies between. The
paper first drops the components whose mean lies inside the margin and gives their
whole weight to ``equals``; we integrate them like the others. The two agree for a
component narrower than the margin (the keypoints of a shared cut, or synchronised
ones); they part for a wide component that merely centres near zero: two hands that
set off independently, about 0.3 s after the start each, have start differences
spread over +-0.5 s, and the paper's rule calls all of it ``equals`` (degree 1.0 for
``approach cup starts approach milk``, which a third of the observations show). Each
Gaussian's mass is a difference of normal CDFs, so no numerical integration is
needed.

**Support.** The paper integrates each Gaussian over the whole line. A keypoint
difference has bounded support, though: the end-end difference of two actions of one
hand that meet is minus a duration, never above minus the shortest one. One Gaussian
fitted to such a skewed set puts part of its mass beyond every observation, and when
that tail crosses the margin it costs a relation that holds in every observation pair
(``approach bulb meets lift bulb`` at 0.90 under labels with 0.25 s of boundary noise,
while every pair showed it). Each component is therefore cut to the range of the
differences it was fitted to, and renormalised there: its weight is EM's, its shape
within the observations the Gaussian's, and nothing is claimed beyond what was seen.
A set of one distinct value is a point mass there, as the crisp relation of it is.

**Frames.** Labels made on video lie on its frames, and the crisp classifier counts a
difference of exactly ``eps`` (3 frames at 30 fps for 0.1 s) as equal. A density fitted
to such values is integrated to half a frame past the last frame inside the margin
(:func:`counted_margin`), or it would give half of that frame's observations to
before or after: on the motor benchmark with 0.05 s of boundary noise, ``hold housing``
and ``lift motor``, which 93 % of 35 demonstrations' observation pairs keep together,
got a degree of 0.89 of not being ordered apart.

**Interval relations.** An Allen relation is the conjunction of four point relations
(:func:`pipeline.model.relations.allen.point_conditions`, the grey conditions of Table II
included, since they change a fuzzy conjunction); the conjunction is Łukasiewicz's weak
one, the minimum. The paper writes out the seven base relations; an inverse relation of
(a1, a2) is its base relation on the mirrored APKM of (a2, a1), which is how it is
computed here.

**Patterns no relation has.** Under the margin some combinations of point relations
describe no interval pair: an action labelled shorter than the margin starts and ends
"at the same time" as the other's start (``ss`` and ``es`` both equal). Boundary noise
makes such labels (an action of 0.3 s cut to two frames), and the symbolic baseline
leaves those observation pairs out of its counts, as the truth does. The APKM's degrees
are marginal, per keypoint, so it cannot drop the rows; its analogue is to leave out
the mass the 13 relations do not take: when a pair's degrees sum to less than 1 they
are divided by their sum (unless it is below a half: a pair whose mass mostly fits no
relation keeps its low degrees rather than have rounding noise magnified). Without
that, 5 two-frame ``place knife`` labels in 30 muesli demonstrations (0.2 s of noise)
held ``cut banana meets place knife`` at 0.83, against the baseline's 25 of 25. Where
the degrees sum to 1 or more (the minimum overlaps the relations it conjoins) nothing
changes; no degree is ever lowered.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final, NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtr

from pipeline.defaults import DEFAULT_EPSILON
from pipeline.model.apkm import PairModel
from pipeline.model.mixture import Mixture
from pipeline.model.relations.allen import (
    KEYPOINTS,
    RELATIONS,
    Keypoints,
    PointRelation,
    Relation,
    check_epsilon,
    converse,
    mirror,
    point_conditions,
)

__all__ = [
    "BASE_RELATIONS",
    "DEFAULT_EPSILON",
    "Components",
    "allen_degrees",
    "allen_degrees_of",
    "allen_degrees_of_components",
    "point_degrees",
]


# RELATIONS lists the seven the paper defines directly first, then their converses.
BASE_RELATIONS: Final[tuple[Relation, ...]] = RELATIONS[:7]
"""The relations the paper defines directly; the other six are their converses."""


def counted_margin(eps: float, resolution: float = 0.0) -> float:
    """Return where the mass of a GMM is cut to count as a crisp margin ``eps`` counts.

    Labels made on video lie on frames of ``resolution`` seconds, so a difference of two
    is a whole number of frames, and ``|d| <= eps`` holds for the frames up to
    ``floor(eps / resolution)``. A density fitted to such values stands for each frame
    over half a frame either side of it (the continuity correction of a lattice
    distribution), so it is integrated out to half a frame past the last frame inside
    the margin. Without a frame grid (``resolution`` 0) the margin is ``eps`` itself.

    >>> counted_margin(0.1, 1 / 30), counted_margin(0.1, 1 / 25), counted_margin(0.1)
    (0.11666666666666667, 0.1, 0.1)
    """
    if resolution <= 0.0:
        return eps
    frames = np.floor(eps / resolution + 1e-9)  # 0.1 s is 3 frames of 1/30 s, not 2.99..
    return float((frames + 0.5) * resolution)


def point_degrees(
    m: Mixture,
    eps: float = DEFAULT_EPSILON,
    support: tuple[float, float] | None = None,
    resolution: float = 0.0,
) -> dict[PointRelation, float]:
    """Return the degrees of membership of a GMM of ``t1 - t2`` to the point relations.

    Args:
        m: GMM of the differences (k components; means and stds in seconds).
        eps: Equality margin (s).
        support: (least, greatest) difference observed (s): each component is cut to
            it (see the module docstring); ``None``: the whole real line, as the paper
            integrates.
        resolution: Frame period (s) of the labels, 0 for none (:func:`counted_margin`).

    Returns:
        ``before``, ``equals``, ``after``, each in [0, 1], summing to 1.

    A component centred inside the margin gives its tails beyond it to before and after
    (the paper would give all of its weight to equals):

    >>> m = Mixture(np.array([0.5, 0.5]), np.array([-1.0, 0.05]), np.array([0.1, 0.1]), 10)
    >>> {r: round(d, 4) for r, d in point_degrees(m, 0.1).items()}
    {'before': 0.5334, 'equals': 0.3123, 'after': 0.1543}

    A tail beyond every observation is not evidence: differences seen between -0.9 and
    -0.2 s are all "before", however wide the component fitted to them.

    >>> m = Mixture(np.array([1.0]), np.array([-0.5]), np.array([0.3]), 10)
    >>> round(point_degrees(m, 0.1)["before"], 3), point_degrees(m, 0.1, (-0.9, -0.2))["before"]
    (0.909, 1.0)

    Raises:
        ValueError: ``eps`` is negative or NaN.
    """
    bounds = None if support is None else np.array([support], dtype=np.float64)
    before, equals, after = _point_degrees_of([m], eps, bounds, resolution)[0]
    return {"before": float(before), "equals": float(equals), "after": float(after)}


def _mass(lo: NDArray[np.float64], hi: NDArray[np.float64]) -> NDArray[np.float64]:
    """Standard normal mass of [lo, hi] (z units, lo <= hi), precise in either tail.

    ``ndtr`` is the standard normal CDF as a bare ufunc (scipy.stats.norm spends 20x as
    long checking arguments). Above the mean the mass is taken from the upper tail,
    ``ndtr(-lo) - ndtr(-hi)``, which keeps its digits where ``ndtr(hi) - ndtr(lo)``
    would cancel.
    """
    upper = lo > 0.0
    mass = np.where(upper, ndtr(-lo) - ndtr(-hi), ndtr(hi) - ndtr(lo))
    return np.maximum(mass, 0.0)


def _point_degrees_of(
    mixtures: Sequence[Mixture],
    eps: float,
    support: NDArray[np.float64] | None = None,
    resolution: float = 0.0,
) -> NDArray[np.float64]:
    """(n, 3) degrees of n GMMs to before, equals and after, as :func:`point_degrees`.

    ``support`` is (n, 2): each GMM's least and greatest observed difference, or
    ``None`` for the whole line. All the components go through one vectorised CDF,
    which is what makes scoring every step of a learning scenario affordable.
    """
    check_epsilon(eps)
    if not mixtures:
        return np.zeros((0, 3))
    components = Components(
        np.concatenate([m.weights for m in mixtures]),
        np.concatenate([m.means for m in mixtures]),
        np.concatenate([m.stds for m in mixtures]),
        np.repeat(np.arange(len(mixtures)), [m.components for m in mixtures]),
        len(mixtures),
    )
    return _point_degrees_of_components(components, eps, support, resolution)


class Components(NamedTuple):
    """The components of n GMMs, one after the other (what the degrees integrate).

    Attributes:
        weights, means, stds: (c,) every component's (seconds).
        owner: (c,) the GMM each belongs to, 0 .. n - 1, ascending.
        mixtures: n.
    """

    weights: NDArray[np.float64]
    means: NDArray[np.float64]
    stds: NDArray[np.float64]
    owner: NDArray[np.intp]
    mixtures: int

    @classmethod
    def of_table(
        cls,
        weights: NDArray[np.float64],
        means: NDArray[np.float64],
        stds: NDArray[np.float64],
        k: NDArray[np.intp],
    ) -> Components:
        """The components of n GMMs held as (n, K) arrays, GMM i in its first ``k[i]`` columns.

        In the order :func:`_point_degrees_of` concatenates them, so the degrees come out
        the same to the last bit.
        """
        real = np.arange(weights.shape[1])[None, :] < k[:, None]
        owner = np.repeat(np.arange(len(k)), k)
        return cls(weights[real], means[real], stds[real], owner, len(k))


def _point_degrees_of_components(
    components: Components,
    eps: float,
    support: NDArray[np.float64] | None = None,
    resolution: float = 0.0,
) -> NDArray[np.float64]:
    """(n, 3) degrees to before, equals and after of the GMMs ``components`` make up."""
    weights, means, stds, owner, count = components
    if support is None:
        lo, hi = np.full_like(means, -np.inf), np.full_like(means, np.inf)
    else:
        lo, hi = support[owner, 0], support[owner, 1]
    # Each Gaussian restricted to [lo, hi] and renormalised there: its weight stays
    # what EM gave it, only its tails beyond the observations are given back to it.
    z_lo, z_hi = (lo - means) / stds, (hi - means) / stds
    total = _mass(z_lo, z_hi)
    margin = counted_margin(eps, resolution)
    z_minus, z_plus = (-margin - means) / stds, (margin - means) / stds
    below = _mass(z_lo, np.maximum(np.minimum(z_hi, z_minus), z_lo))
    above = _mass(np.minimum(np.maximum(z_lo, z_plus), z_hi), z_hi)
    # A component with no mass inside the support (a single observed value: lo = hi)
    # is a point mass at the observation nearest its mean.
    point = np.clip(means, lo, hi)
    degenerate = total <= _NO_MASS
    share_below = np.where(degenerate, point < -eps, below / np.where(degenerate, 1.0, total))
    share_above = np.where(degenerate, point > eps, above / np.where(degenerate, 1.0, total))
    before = np.bincount(owner, weights * share_below, count)
    after = np.bincount(owner, weights * share_above, count)
    # Weights summing to 1 only up to rounding could push a degree a few ulps past 1.
    before, after = np.minimum(before, 1.0), np.minimum(after, 1.0)
    return np.stack([before, np.maximum(0.0, 1.0 - before - after), after], axis=1)


_NO_MASS: Final = 1e-12  # below this a component's mass in its support is rounding noise


# Row r of _CONDITIONS: the point relation (0 before, 1 equals, 2 after) each keypoint
# (KEYPOINTS order) must have for the base relation r, read on the pair itself or, for
# an inverse relation, on the mirrored pair.
_POINT_INDEX: Final[dict[PointRelation, int]] = {"before": 0, "equals": 1, "after": 2}
_KEY_INDEX: Final[dict[Keypoints, int]] = {k: i for i, k in enumerate(KEYPOINTS)}


def _condition_table() -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
    codes = np.zeros((len(RELATIONS), len(KEYPOINTS)), dtype=np.intp)
    on_mirror = np.zeros(len(RELATIONS), dtype=bool)
    for i, r in enumerate(RELATIONS):
        base = r if r in BASE_RELATIONS else converse(r)
        on_mirror[i] = base != r
        conditions = point_conditions(base)
        codes[i] = [_POINT_INDEX[conditions[k]] for k in KEYPOINTS]
    return codes, on_mirror


_CONDITIONS, _ON_MIRROR = _condition_table()
# The mirrored pair's point degrees, from the pair's: keypoints se and es swap (allen's
# mirror) and negating every GMM swaps before and after.
_MIRROR_KEYS: Final = np.array([_KEY_INDEX[mirror(k)] for k in KEYPOINTS])
_FLIPPED: Final = np.array([2, 1, 0])


def allen_degrees_of(
    pairs: Sequence[PairModel], eps: float = DEFAULT_EPSILON, resolution: float = 0.0
) -> NDArray[np.float64]:
    """Return the degrees of many pairs to the 13 relations, (P, 13) in RELATIONS order.

    Each value is the one :func:`allen_degrees` defines, for all pairs at once. The
    mirrored pair's point degrees are read off the pair's own, se and es swapped and
    before and after swapped (:func:`allen_degrees` explains why): that changes no
    number beyond the order of a sum.

    Raises:
        ValueError: ``eps`` is negative or NaN.
    """
    # The samples' range, not the samples: inference reads no sample.
    support = np.array([p.support[k] for p in pairs for k in KEYPOINTS], dtype=np.float64).reshape(
        -1, 2
    )
    mixtures = [p.mixtures[k] for p in pairs for k in KEYPOINTS]
    points = _point_degrees_of(mixtures, eps, support, resolution)
    return _allen_of_points(points.reshape(len(pairs), len(KEYPOINTS), 3))


def allen_degrees_of_components(
    components: Components,
    support: NDArray[np.float64],
    eps: float = DEFAULT_EPSILON,
    resolution: float = 0.0,
) -> NDArray[np.float64]:
    """:func:`allen_degrees_of` for P pairs whose 4P GMMs are ``components``.

    The GMMs go pair after pair, each pair's in KEYPOINTS order, and ``support`` is
    (4P, 2), their least and greatest observed differences: what the learner holds
    after a step, without a mixture object or a pair model per set.

    Raises:
        ValueError: ``eps`` is negative or NaN.
    """
    check_epsilon(eps)
    points = _point_degrees_of_components(components, eps, support, resolution)
    return _allen_of_points(points.reshape(-1, len(KEYPOINTS), 3))


def _allen_of_points(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """(P, 13) degrees to the relations of P pairs from their (P, 4, 3) point degrees."""
    mirrored = points[:, _MIRROR_KEYS][:, :, _FLIPPED]
    keys = np.arange(len(KEYPOINTS))
    direct: NDArray[np.float64] = points[:, keys, _CONDITIONS].min(axis=2)  # (P, 13)
    inverse: NDArray[np.float64] = mirrored[:, keys, _CONDITIONS].min(axis=2)
    degrees: NDArray[np.float64] = np.where(_ON_MIRROR[None, :], inverse, direct)
    # Mass on point patterns that no relation has is left out (module docstring).
    total = degrees.sum(axis=1, keepdims=True)
    return degrees / np.where((total >= _LEAST_FITTING) & (total < 1.0), total, 1.0)


_LEAST_FITTING: Final = 0.5  # a pair mostly off every relation keeps its low degrees


def allen_degrees(
    pair: PairModel, eps: float = DEFAULT_EPSILON, resolution: float = 0.0
) -> dict[Relation, float]:
    """Return the degrees of membership of (a1, a2) to all 13 fuzzy Allen relations.

    A base relation r is ``min`` over the keypoints k of (ss, se, es, ee) of the degree
    of ``pair.mixtures[k]`` to the point relation ``point_conditions(r)[k]``; an inverse
    relation r of (a1, a2) is the base relation ``converse(r)`` of the mirrored model
    (a2, a1), as the paper defines it. Where the 13 degrees sum to between 1/2 and 1 they
    are divided by their sum, the mass of point patterns no relation has left out (see the
    module docstring).

    Mirroring negates each GMM and swaps se and es, and negating a GMM swaps its
    ``before`` and ``after`` degrees (the margin is symmetric), while
    ``point_conditions`` of an inverse relation are the flipped, swapped conditions of
    its base relation: both ways give the same number, up to rounding (the mirrored
    mixture sums its components in the other order). ``tests/model/test_fuzzy.py``
    checks this.

    Args:
        pair: The APKM of (a1, a2): GMMs of ss, se, es, ee (seconds).
        eps: Equality margin (s).
        resolution: Frame period (s) of the labels, 0 for none (:func:`counted_margin`).

    Returns:
        Every relation in :data:`~pipeline.model.relations.allen.RELATIONS` order -> degree in
        [0, 1].

    >>> from pipeline.model.apkm import fit_apkm
    >>> apkm = fit_apkm(["d", "d"], ["a", "b"], np.array([0.0, 1.0]), np.array([1.0, 2.0]))
    >>> d = allen_degrees(apkm.pairs["a", "b"])
    >>> round(d["meets"], 4), round(d["met_by"], 4), round(d["before"], 4)
    (1.0, 0.0, 0.0)

    Raises:
        ValueError: ``eps`` is negative or NaN.
    """
    row = allen_degrees_of([pair], eps, resolution)[0]
    return {r: float(d) for r, d in zip(RELATIONS, row, strict=True)}
