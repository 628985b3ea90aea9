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

from typing import Final

import numpy as np
from scipy.stats import norm

from pipeline.model.allen import (
    KEYPOINTS,
    RELATIONS,
    Keypoints,
    PointRelation,
    Relation,
    converse,
    point_conditions,
)
from pipeline.model.apkm import PairModel
from pipeline.model.mixture import Mixture

__all__ = [
    "BASE_RELATIONS",
    "DEFAULT_EPSILON",
    "allen_degrees",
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
    check_epsilon(eps)
    outside = np.abs(m.means) > eps
    weights, means, stds = m.weights[outside], m.means[outside], m.stds[outside]
    # Mass of each kept Gaussian below -eps and above eps; sf is the upper tail computed
    # directly, which keeps its precision where 1 - cdf would cancel.
    below = norm.cdf((-eps - means) / stds)
    above = norm.sf((eps - means) / stds)
    before = float(np.sum(weights * below))
    after = float(np.sum(weights * above))
    # Weights summing to 1 only up to rounding could push a degree a few ulps past 1.
    before, after = min(before, 1.0), min(after, 1.0)
    return {"before": before, "equals": max(0.0, 1.0 - before - after), "after": after}


def _conjunction(points: dict[Keypoints, dict[PointRelation, float]], relation: Relation) -> float:
    """Łukasiewicz weak conjunction (min) of the four point conditions of ``relation``."""
    conditions = point_conditions(relation)
    return min(points[k][conditions[k]] for k in KEYPOINTS)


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
    direct = {k: point_degrees(pair.mixtures[k], eps) for k in KEYPOINTS}
    mirrored_pair = pair.mirrored()
    mirrored = {k: point_degrees(mirrored_pair.mixtures[k], eps) for k in KEYPOINTS}
    degrees: dict[Relation, float] = {}
    for r in RELATIONS:
        if r in BASE_RELATIONS:
            degrees[r] = _conjunction(direct, r)
        else:
            degrees[r] = _conjunction(mirrored, converse(r))
    return degrees
