"""Fuzzy time point and time interval relations of an APKM.

The paper (section "Estimating Degrees of Memberships to Temporal Relations") turns
each GMM of keypoint differences ``d = t1 - t2`` into degrees of membership to the three
time point relations, and the four GMMs of an action pair into degrees of membership to
the 13 Allen relations (DESIGN.md, "Infer", steps 1 and 2).

**Point relations.** Components whose mean lies inside the equality margin
``[-eps, eps]`` stand for observations where the two keypoints coincide; they are left
out, and the rest, with their weights as they are (not renormalised), give the density
``f_ne``. The mass of ``f_ne`` below ``-eps`` is the degree of ``before``, above ``eps``
that of ``after``, and whatever is left, including the whole weight of the dropped
components and the tails of the others that fall inside the margin, that of ``equals``.
Each Gaussian's mass is a difference of normal CDFs, so no numerical integration is
needed.

**Interval relations.** An Allen relation is the conjunction of four point relations
(:func:`pipeline.model.allen.point_conditions`, the grey conditions of Table II
included, since they change a fuzzy conjunction); the conjunction is Łukasiewicz's weak
one, the minimum. The paper writes out the seven base relations; an inverse relation of
(a1, a2) is its base relation on the mirrored APKM of (a2, a1), which is how it is
computed here.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtr

from pipeline.model.allen import (
    KEYPOINTS,
    RELATIONS,
    Keypoints,
    PointRelation,
    Relation,
    converse,
    mirror,
    point_conditions,
)
from pipeline.model.apkm import PairModel
from pipeline.model.mixture import Mixture

__all__ = [
    "BASE_RELATIONS",
    "DEFAULT_EPSILON",
    "allen_degrees",
    "allen_degrees_of",
    "check_epsilon",
    "point_degrees",
]

DEFAULT_EPSILON: Final = 0.1
"""Equality margin (s): two keypoints closer than this count as simultaneous."""

# RELATIONS lists the seven the paper defines directly first, then their converses.
BASE_RELATIONS: Final[tuple[Relation, ...]] = RELATIONS[:7]
"""The relations the paper defines directly; the other six are their converses."""


def check_epsilon(eps: float) -> None:
    """Raise ValueError unless the equality margin ``eps`` (s) is >= 0 (NaN is not).

    >>> check_epsilon(0.0)
    """
    if not eps >= 0.0:  # also rejects NaN
        msg = f"equality margin eps must be >= 0 seconds, got {eps}"
        raise ValueError(msg)


def point_degrees(m: Mixture, eps: float = DEFAULT_EPSILON) -> dict[PointRelation, float]:
    """Return the degrees of membership of a GMM of ``t1 - t2`` to the point relations.

    Args:
        m: GMM of the differences (k components; means and stds in seconds).
        eps: Equality margin (s); components with ``|mean| <= eps`` are dropped.

    Returns:
        ``before``, ``equals``, ``after``, each in [0, 1], summing to 1.

    The dropped components' weight goes to ``equals``, not spread over the others:

    >>> m = Mixture(np.array([0.5, 0.5]), np.array([-1.0, 0.05]), np.array([0.1, 0.1]), 10)
    >>> {r: round(d, 4) for r, d in point_degrees(m, 0.1).items()}
    {'before': 0.5, 'equals': 0.5, 'after': 0.0}

    Raises:
        ValueError: ``eps`` is negative or NaN.
    """
    before, equals, after = _point_degrees_of([m], eps)[0]
    return {"before": float(before), "equals": float(equals), "after": float(after)}


def _point_degrees_of(mixtures: Sequence[Mixture], eps: float) -> NDArray[np.float64]:
    """(n, 3) degrees of n GMMs to before, equals and after, as :func:`point_degrees`.

    All the components go through one vectorised CDF, which is what makes scoring every
    step of a learning scenario affordable.
    """
    check_epsilon(eps)
    if not mixtures:
        return np.zeros((0, 3))
    weights = np.concatenate([m.weights for m in mixtures])
    means = np.concatenate([m.means for m in mixtures])
    stds = np.concatenate([m.stds for m in mixtures])
    owner = np.repeat(np.arange(len(mixtures)), [m.components for m in mixtures])
    kept = np.where(np.abs(means) > eps, weights, 0.0)
    # Mass of each kept Gaussian below -eps and above eps. ndtr is the standard normal
    # CDF as a bare ufunc (scipy.stats.norm spends 20x as long checking arguments); the
    # upper tail is ndtr of the negated bound, which keeps its precision where 1 - cdf
    # would cancel.
    before = np.bincount(owner, kept * ndtr((-eps - means) / stds), len(mixtures))
    after = np.bincount(owner, kept * ndtr((means - eps) / stds), len(mixtures))
    # Weights summing to 1 only up to rounding could push a degree a few ulps past 1.
    before, after = np.minimum(before, 1.0), np.minimum(after, 1.0)
    return np.stack([before, np.maximum(0.0, 1.0 - before - after), after], axis=1)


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
    pairs: Sequence[PairModel], eps: float = DEFAULT_EPSILON
) -> NDArray[np.float64]:
    """Return the degrees of many pairs to the 13 relations, (P, 13) in RELATIONS order.

    Each value is the one :func:`allen_degrees` defines, for all pairs at once. The
    mirrored pair's point degrees are read off the pair's own, se and es swapped and
    before and after swapped (:func:`allen_degrees` explains why): that changes no
    number beyond the order of a sum.

    Raises:
        ValueError: ``eps`` is negative or NaN.
    """
    degrees = _point_degrees_of([p.mixtures[k] for p in pairs for k in KEYPOINTS], eps)
    points = degrees.reshape(len(pairs), len(KEYPOINTS), 3)
    mirrored = points[:, _MIRROR_KEYS][:, :, _FLIPPED]
    keys = np.arange(len(KEYPOINTS))
    direct: NDArray[np.float64] = points[:, keys, _CONDITIONS].min(axis=2)  # (P, 13)
    inverse: NDArray[np.float64] = mirrored[:, keys, _CONDITIONS].min(axis=2)
    return np.where(_ON_MIRROR[None, :], inverse, direct)


def allen_degrees(pair: PairModel, eps: float = DEFAULT_EPSILON) -> dict[Relation, float]:
    """Return the degrees of membership of (a1, a2) to all 13 fuzzy Allen relations.

    A base relation r is ``min`` over the keypoints k of (ss, se, es, ee) of the degree
    of ``pair.mixtures[k]`` to the point relation ``point_conditions(r)[k]``; an inverse
    relation r of (a1, a2) is the base relation ``converse(r)`` of the mirrored model
    (a2, a1), as the paper defines it.

    Mirroring negates each GMM and swaps se and es, and negating a GMM swaps its
    ``before`` and ``after`` degrees (the margin is symmetric), while
    ``point_conditions`` of an inverse relation are the flipped, swapped conditions of
    its base relation: both ways give the same number, up to rounding (the mirrored
    mixture sums its components in the other order). ``tests/model/test_fuzzy.py``
    checks this.

    Args:
        pair: The APKM of (a1, a2): GMMs of ss, se, es, ee (seconds).
        eps: Equality margin (s).

    Returns:
        Every relation in :data:`~pipeline.model.allen.RELATIONS` order -> degree in
        [0, 1].

    >>> from pipeline.model.apkm import fit_apkm
    >>> apkm = fit_apkm(["d", "d"], ["a", "b"], np.array([0.0, 1.0]), np.array([1.0, 2.0]))
    >>> d = allen_degrees(apkm.pairs["a", "b"])
    >>> round(d["meets"], 4), round(d["met_by"], 4), round(d["before"], 4)
    (1.0, 0.0, 0.0)

    Raises:
        ValueError: ``eps`` is negative or NaN.
    """
    row = allen_degrees_of([pair], eps)[0]
    return {r: float(d) for r, d in zip(RELATIONS, row, strict=True)}
