"""Allen's interval algebra: the 13 relations, their time point conditions, composition.

An Allen relation between intervals a1 = [s1, e1] and a2 = [s2, e2] is a conjunction of
four time point relations, one on each keypoint difference of the ordered pair (a1, a2):
``ss = s1 - s2``, ``se = s1 - e2``, ``es = e1 - s2``, ``ee = e1 - e2`` (the paper's
Table II, ``tab:allen-original``, section "Fundamentals"; docs/design.md, "Fit"). Times are
in one unit throughout (seconds in the pipeline), and so is the equality margin ``eps``.

Relation sets are 13-bit masks (bit i is ``RELATIONS[i]``) so that path consistency can
intersect and compose them with integer operations.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable
from typing import Final, Literal, get_args

__all__ = [
    "ALL",
    "COMPOSITION",
    "KEYPOINTS",
    "KEYPOINTS_BY_NAME",
    "KEYPOINT_NAMES",
    "RELATIONS",
    "KeypointName",
    "Keypoints",
    "PointRelation",
    "Relation",
    "check_epsilon",
    "classify",
    "compose",
    "compose_masks",
    "converse",
    "converse_mask",
    "mask",
    "mirror",
    "necessary_conditions",
    "point_conditions",
    "point_relation",
    "relations_of",
]

Relation = Literal[
    "before",
    "meets",
    "overlaps",
    "starts",
    "during",
    "finishes",
    "equals",
    "after",
    "met_by",
    "overlapped_by",
    "started_by",
    "contains",
    "finished_by",
]
# In this order: bit i of a relation mask is RELATIONS[i].
RELATIONS: Final[tuple[Relation, ...]] = get_args(Relation)

Keypoints = Literal["ss", "se", "es", "ee"]
KEYPOINTS: Final[tuple[Keypoints, ...]] = get_args(Keypoints)
KeypointName = Literal["start-start", "start-end", "end-start", "end-end"]
KEYPOINT_NAMES: Final[dict[Keypoints, KeypointName]] = {
    "ss": "start-start",
    "se": "start-end",
    "es": "end-start",
    "ee": "end-end",
}
"""The words for each keypoint difference, as SSTTCs, plans and task specs write them."""
KEYPOINTS_BY_NAME: Final[dict[KeypointName, Keypoints]] = {n: k for k, n in KEYPOINT_NAMES.items()}
PointRelation = Literal["before", "equals", "after"]

ALL: Final[int] = (1 << len(RELATIONS)) - 1

_INDEX: Final[dict[Relation, int]] = {r: i for i, r in enumerate(RELATIONS)}
_INVERSE: Final[dict[Relation, Relation]] = {
    "before": "after",
    "meets": "met_by",
    "overlaps": "overlapped_by",
    "starts": "started_by",
    "during": "contains",
    "finishes": "finished_by",
    "equals": "equals",
}
_CONVERSE: Final[dict[Relation, Relation]] = _INVERSE | {v: k for k, v in _INVERSE.items()}
_FLIP: Final[dict[PointRelation, PointRelation]] = {
    "before": "after",
    "equals": "equals",
    "after": "before",
}
_MIRROR: Final[dict[Keypoints, Keypoints]] = {"ss": "ss", "se": "es", "es": "se", "ee": "ee"}

# Table II row by row: the conditions on (ss, se, es, ee) and, apart, the black ones.
# The grey ones follow from s < e of both intervals; the fuzzy relations (docs/design.md,
# "Infer" step 2) need all four, the SSTTCs (step 5) only the black, necessary ones.
_BASE: Final[dict[Relation, tuple[tuple[PointRelation, ...], tuple[Keypoints, ...]]]] = {
    "before": (("before", "before", "before", "before"), ("es",)),
    "meets": (("before", "before", "equals", "before"), ("es",)),
    "overlaps": (("before", "before", "after", "before"), ("ss", "es", "ee")),
    "starts": (("equals", "before", "after", "before"), ("ss", "ee")),
    "during": (("after", "before", "after", "before"), ("ss", "ee")),
    "finishes": (("after", "before", "after", "equals"), ("ss", "ee")),
    "equals": (("equals", "before", "after", "equals"), ("ss", "ee")),
}


def _check(r: str) -> Relation:
    """Return ``r`` as a :data:`Relation`, or raise ValueError naming the valid ones."""
    for known in RELATIONS:
        if r == known:
            return known
    msg = f"unknown Allen relation {r!r}; expected one of {', '.join(RELATIONS)}"
    raise ValueError(msg)


def converse(r: Relation) -> Relation:
    """Return the converse of ``r``: a ``r`` b iff b ``converse(r)`` a.

    >>> converse("during")
    'contains'
    >>> converse("met_by")
    'meets'
    >>> converse("equals")
    'equals'
    """
    return _CONVERSE[_check(r)]


def mirror(k: Keypoints) -> Keypoints:
    """Return the keypoints of (a1, a2) that ``k`` of (a2, a1) negates.

    The APKM of (a2, a1) is (-ss, -es, -se, -ee) of (a1, a2) (docs/design.md, "Fit"):
    ``s2 - e1 = -(e1 - s2)``, so se and es swap, ss and ee stay.

    >>> mirror("se"), mirror("ee")
    ('es', 'ee')
    """
    return _MIRROR[k]


def _conditions_and_necessary() -> dict[
    Relation, tuple[dict[Keypoints, PointRelation], tuple[Keypoints, ...]]
]:
    """All 13 rows of Table II; an inverse is its base relation on the mirrored pair.

    ``converse(r)(a1, a2)`` is ``r(a2, a1)``, whose condition on keypoints k of (a2, a1)
    is the flipped condition on ``mirror(k)`` of (a1, a2).
    """
    rows: dict[Relation, tuple[dict[Keypoints, PointRelation], tuple[Keypoints, ...]]] = {}
    for r, (conditions, necessary) in _BASE.items():
        base = dict(zip(KEYPOINTS, conditions, strict=True))
        rows[r] = (base, necessary)
        inverse = {k: _FLIP[base[_MIRROR[k]]] for k in KEYPOINTS}
        rows.setdefault(
            _CONVERSE[r], (inverse, tuple(k for k in KEYPOINTS if _MIRROR[k] in necessary))
        )
    return {r: rows[r] for r in RELATIONS}


_ROWS: Final = _conditions_and_necessary()
_BY_CONDITIONS: Final[dict[tuple[PointRelation, ...], Relation]] = {
    tuple(conditions[k] for k in KEYPOINTS): r for r, (conditions, _) in _ROWS.items()
}


def point_conditions(r: Relation) -> dict[Keypoints, PointRelation]:
    """Return the four point relations that define ``r`` (Table II, grey ones included).

    ``r`` holds for (a1, a2) iff each keypoint difference of (a1, a2) lies in its
    relation (see :func:`point_relation`).

    >>> point_conditions("meets")
    {'ss': 'before', 'se': 'before', 'es': 'equals', 'ee': 'before'}
    >>> point_conditions("met_by")
    {'ss': 'after', 'se': 'equals', 'es': 'after', 'ee': 'after'}
    """
    return dict(_ROWS[_check(r)][0])


def necessary_conditions(r: Relation) -> tuple[Keypoints, ...]:
    """Return the keypoints of the necessary (black, non-grey) conditions of Table II.

    Given s < e of both intervals they imply the grey ones; they are the keypoints whose
    GMMs give the SSTTCs of an STTC ``r`` (paper, section "Inferring Subsymbolic
    Temporal Task Constraints"). In :data:`KEYPOINTS` order.

    >>> necessary_conditions("overlaps")
    ('ss', 'es', 'ee')
    >>> necessary_conditions("after")
    ('se',)
    """
    return _ROWS[_check(r)][1]


def check_epsilon(eps: float) -> None:
    """Raise ValueError unless the equality margin ``eps`` is >= 0 (NaN is not).

    The one rule every use of the margin shares: point relations, degrees, inference.

    >>> check_epsilon(0.0)
    """
    if not eps >= 0.0:  # also rejects NaN
        msg = f"equality margin eps must be >= 0, got {eps}"
        raise ValueError(msg)


def point_relation(d: float, eps: float) -> PointRelation:
    """Return the time point relation of a difference ``d = t1 - t2`` (paper, Table I).

    ``equals`` when ``|d| <= eps`` (the equality margin [-eps, eps], same unit as ``d``),
    else ``before`` when ``d < 0`` and ``after`` when ``d > 0``.

    >>> point_relation(-0.05, 0.1), point_relation(-0.5, 0.1), point_relation(0.0, 0.0)
    ('equals', 'before', 'equals')

    Raises:
        ValueError: ``d`` is NaN, or ``eps`` is negative or NaN.
    """
    check_epsilon(eps)
    if math.isnan(d):
        msg = "time point difference is NaN"
        raise ValueError(msg)
    if abs(d) <= eps:
        return "equals"
    return "before" if d < 0.0 else "after"


def classify(s1: float, e1: float, s2: float, e2: float, eps: float = 0.0) -> Relation:
    """Return the crisp Allen relation of [s1, e1] and [s2, e2] with equality margin eps.

    The relation whose four point conditions (:func:`point_conditions`) all hold; at
    most one can, as the 13 rows of Table II are distinct. With ``eps = 0`` exactly one
    does; with ``eps > 0`` one does whenever both intervals last longer than ``2 * eps``.

    >>> classify(0.0, 1.0, 1.05, 2.0, eps=0.1)
    'meets'
    >>> classify(0.0, 1.0, 1.05, 2.0)
    'before'
    >>> classify(1.0, 3.0, 0.0, 4.0)
    'during'

    Raises:
        ValueError: an interval does not have start < end, ``eps`` is negative, or no
            relation matches: with ``eps > 0``, an interval of at most ``2 * eps`` can
            have its start and end both equal to one point of the other (e.g. [0, 0.15]
            and [0.1, 1] with eps 0.1: ss and es are both equals).
    """
    for name, start, end in (("first", s1, e1), ("second", s2, e2)):
        if not start < end:
            msg = f"{name} interval [{start}, {end}] must have start < end"
            raise ValueError(msg)
    key = tuple(point_relation(d, eps) for d in (s1 - s2, s1 - e2, e1 - s2, e1 - e2))
    if key not in _BY_CONDITIONS:
        found = ", ".join(f"{k} {p}" for k, p in zip(KEYPOINTS, key, strict=True))
        msg = (
            f"no Allen relation between [{s1}, {e1}] and [{s2}, {e2}] with eps={eps} "
            f"({found}): an interval is too short for this equality margin"
        )
        raise ValueError(msg)
    return _BY_CONDITIONS[key]


def mask(relations: Iterable[Relation]) -> int:
    """Return the 13-bit mask of a set of relations (bit i is ``RELATIONS[i]``).

    >>> mask(["before", "meets"]), mask([]), mask(RELATIONS) == ALL
    (3, 0, True)
    """
    m = 0
    for r in relations:
        m |= 1 << _INDEX[_check(r)]
    return m


def relations_of(m: int) -> tuple[Relation, ...]:
    """Return the relations of mask ``m``, in :data:`RELATIONS` order.

    >>> relations_of(0b101)
    ('before', 'overlaps')

    Raises:
        ValueError: ``m`` is not in ``0 .. ALL``.
    """
    if not 0 <= m <= ALL:
        msg = f"relation mask must be in 0..{ALL}, got {m}"
        raise ValueError(msg)
    return tuple(r for i, r in enumerate(RELATIONS) if m >> i & 1)


def converse_mask(m: int) -> int:
    """Return the mask of the converses of the relations in ``m``.

    >>> relations_of(converse_mask(mask(["before", "during", "equals"])))
    ('equals', 'after', 'contains')
    """
    return mask(converse(r) for r in relations_of(m))


def _composition_table() -> tuple[tuple[int, ...], ...]:
    """Allen's composition table from all configurations of three intervals.

    The three relations of intervals a, b, c depend only on how their six endpoints
    compare (<, =, >). Any such weak order of six points has at most six ranks, and
    replacing each endpoint by its rank 0..5 keeps every comparison (so also s < e), so
    integer endpoints in 0..5 realise every qualitative configuration of three
    intervals, and each one they realise is a real one: the table is exact.
    """
    intervals = list(itertools.combinations(range(6), 2))  # the 15 with s < e
    relation = {
        (x, y): _INDEX[classify(x[0], x[1], y[0], y[1])]
        for x, y in itertools.product(intervals, repeat=2)
    }
    table = [[0] * len(RELATIONS) for _ in RELATIONS]
    for a, b, c in itertools.product(intervals, repeat=3):
        table[relation[a, b]][relation[b, c]] |= 1 << relation[a, c]
    return tuple(tuple(row) for row in table)


COMPOSITION: Final[tuple[tuple[int, ...], ...]] = _composition_table()
"""``COMPOSITION[i][j]``: the mask of the relations of (a, c) when a ``RELATIONS[i]`` b
and b ``RELATIONS[j]`` c (Allen 1983, Fig. 4), 13 x 13."""


def compose(r1: Relation, r2: Relation) -> frozenset[Relation]:
    """Return the relations possible between a and c when a ``r1`` b and b ``r2`` c.

    >>> sorted(compose("meets", "during"))
    ['during', 'overlaps', 'starts']
    >>> compose("before", "before")
    frozenset({'before'})
    """
    return frozenset(relations_of(COMPOSITION[_INDEX[_check(r1)]][_INDEX[_check(r2)]]))


def compose_masks(m1: int, m2: int) -> int:
    """Return the union of ``compose(r1, r2)`` over r1 in ``m1`` and r2 in ``m2``.

    Raises:
        ValueError: a mask is not in ``0 .. ALL``.

    >>> relations_of(compose_masks(mask(["before", "meets"]), mask(["meets"])))
    ('before',)
    >>> compose_masks(mask(["before"]), 0)
    0
    """
    if not (0 <= m1 <= ALL and 0 <= m2 <= ALL):
        msg = f"relation masks must be in 0..{ALL}, got {m1} and {m2}"
        raise ValueError(msg)
    rows = [COMPOSITION[i] for i in range(len(RELATIONS)) if m1 >> i & 1]
    columns = [j for j in range(len(RELATIONS)) if m2 >> j & 1]
    result = 0
    for row in rows:
        for j in columns:
            result |= row[j]
        if result == ALL:  # nothing more to add: skip the remaining rows
            break
    return result
