"""The pure-symbolic baseline: relations counted crisply over the observation pairs.

The paper compares its fuzzy relations with the approach of its authors' earlier work:
each observation pair of two actions is classified crisply into the one Allen relation
whose four point conditions its keypoint differences meet, with the equality margin,
and a relation's degree is its share of the classified pairs (docs/design.md,
"Baseline"). A pair matching no relation (an action no longer than twice the margin)
is left out of the count, as the truth leaves it out.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Final

import numpy as np
from numpy.typing import NDArray

from pipeline.model.apkm import PairModel
from pipeline.model.relations.allen import (
    KEYPOINTS,
    RELATIONS,
    Keypoints,
    PointRelation,
    Relation,
    check_epsilon,
    point_conditions,
)
from pipeline.model.relations.fuzzy import DEFAULT_EPSILON

__all__ = ["frequencies", "relation_counts", "relation_counts_of", "symbolic_degrees"]

_POINT_CODE: Final[dict[PointRelation, int]] = {"before": 0, "equals": 1, "after": 2}
# The four point relations of a row as a base-3 number (ss most significant) -> index
# of the relation they define in RELATIONS, -1 for the 81 - 13 combinations of none.
_ROW_RELATION: Final = np.full(3 ** len(KEYPOINTS), -1, dtype=np.int64)
for _i, _r in enumerate(RELATIONS):
    _code = 0
    for _k in KEYPOINTS:
        _code = 3 * _code + _POINT_CODE[point_conditions(_r)[_k]]
    _ROW_RELATION[_code] = _i


def symbolic_degrees(pair: PairModel, eps: float = DEFAULT_EPSILON) -> dict[Relation, float]:
    """Return the relative frequency of each crisp Allen relation over observation pairs.

    The pure-symbolic baseline (docs/design.md, "Baseline"): row i of the aligned samples is
    one observation pair; its relation is the one whose four point conditions hold for
    (ss, se, es, ee) of the row with equality margin ``eps`` (as
    :func:`~pipeline.model.relations.allen.classify` decides). Rows that match no relation (an
    interval no longer than ``2 * eps``) are left out of the count.

    Args:
        pair: APKM of (a1, a2) with ``samples``: keypoints -> (m,) seconds.
        eps: Equality margin (s).

    Returns:
        Every relation -> its share of the classified rows (all 0 if none is).

    Raises:
        ValueError: ``eps`` is negative or NaN.
    """
    return frequencies(relation_counts(pair.samples, eps))


def relation_counts(
    samples: Mapping[Keypoints, NDArray[np.float64]], eps: float = DEFAULT_EPSILON
) -> NDArray[np.int64]:
    """(13,) how many rows of aligned samples each crisp relation holds on, RELATIONS order.

    Counts add up over demonstrations, so a learner that adds one demonstration at a
    time classifies only its rows (:mod:`pipeline.model.evaluation.learning`).

    Raises:
        ValueError: ``eps`` is negative or NaN.
    """
    rows = np.stack([np.asarray(samples[k], dtype=np.float64) for k in KEYPOINTS])
    counts: NDArray[np.int64] = relation_counts_of([rows], eps)[0]
    return counts


def relation_counts_of(
    blocks: Sequence[NDArray[np.float64]], eps: float = DEFAULT_EPSILON
) -> NDArray[np.int64]:
    """(P, 13) :func:`relation_counts` of each (4, m_p) block of aligned samples at once.

    A learning step adds one demonstration's rows to every pair it holds; classifying
    them in one pass instead of one call per pair saves a third of the baseline's time.

    Raises:
        ValueError: ``eps`` is negative or NaN.
    """
    check_epsilon(eps)
    if not blocks:
        return np.zeros((0, len(RELATIONS)), dtype=np.int64)
    rows = np.concatenate(blocks, axis=1)
    codes = np.zeros(rows.shape[1], dtype=np.int64)
    for d in rows:
        codes = 3 * codes + np.where(np.abs(d) <= eps, 1, np.where(d < 0.0, 0, 2))
    found = _ROW_RELATION[codes]
    owner = np.repeat(np.arange(len(blocks)), [b.shape[1] for b in blocks])
    classified = found >= 0
    cells = owner[classified] * len(RELATIONS) + found[classified]
    counts = np.bincount(cells, minlength=len(blocks) * len(RELATIONS))
    return counts.reshape(len(blocks), len(RELATIONS)).astype(np.int64)


def frequencies(counts: NDArray[np.int64]) -> dict[Relation, float]:
    """Each relation's share of ``counts`` (all 0 if there are none): symbolic degrees."""
    held = counts.tolist()  # Python ints: a numpy scalar apiece cost more than the sum
    total = sum(held)
    if not total:
        return dict.fromkeys(RELATIONS, 0.0)
    return {r: c / total for r, c in zip(RELATIONS, held, strict=True)}
