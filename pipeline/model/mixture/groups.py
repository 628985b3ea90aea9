"""Sample sets as the batched fitter holds them: distinct values, padded into groups.

Labels sit on a frame grid, so ties are frequent: a set is reduced to its distinct
values and their counts (:class:`_Reduced`, all sets at once), and every sum over
samples is a count-weighted sum over distinct values. Each set is centred on its mean
(a translation changes no likelihood), which keeps the moment formulas well
conditioned; sets with similar numbers of distinct values are fitted together, padded
to a common length with zero counts (:class:`_Group`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]
Params = tuple[FloatArray, FloatArray, FloatArray]
"""Weights, means (s, centred) and variances (s^2) of M models, each (M, k)."""
# Sizes of the batches (in array cells), chosen for the 2 MB caches of common CPUs:
# numpy's passes over arrays that stay in cache are several times faster.
_GROUP_CELLS: Final = 1 << 14  # sets x distinct values of one group


@dataclass(frozen=True, slots=True)
class _Group:
    """Sets of similar size, reduced to distinct values and padded to a common length L.

    Attributes:
        index: (S,) position of each set in the caller's sequence.
        values: (S, L) distinct values minus the set's mean (s), ascending; 0 on padding.
        counts: (S, L) multiplicity of each value; 0 on padding.
        distinct: (S,) number of distinct values L_s <= L, ascending.
        n: (S,) number of samples.
        shift: (S,) the mean subtracted (s).
        prefix: (S, L + 1) each, prefix sums of counts, counts x and counts x**2 from 0.
    """

    index: IntArray
    values: FloatArray
    counts: FloatArray
    distinct: IntArray
    n: FloatArray
    shift: FloatArray
    prefix: tuple[FloatArray, FloatArray, FloatArray]

    @classmethod
    def of(cls, index: IntArray, values: FloatArray, counts: FloatArray) -> _Group:
        """The group of ``values`` with ``counts`` (each (S, L), not centred yet)."""
        n = counts.sum(axis=1)
        shift = np.einsum("sl,sl->s", values, counts) / n
        x = np.where(counts > 0, values - shift[:, None], 0.0)
        prefix = (_prefix(counts), _prefix(counts * x), _prefix(counts * x * x))
        distinct = np.count_nonzero(counts, axis=1).astype(np.intp)
        return cls(index, x, counts, distinct, n, shift, prefix)

    def powers(self, rows: IntArray) -> FloatArray:
        """(R, 3, L) x**2, x and 1 of the sets ``rows``: what numpy's E-step multiplies.

        Made per batch, not kept: the compiled EM never needs them.
        """
        x = self.values[rows]
        return np.stack([x * x, x, np.ones_like(x)], axis=1)

    def rows(self, which: IntArray | BoolArray) -> _Group:
        """The sets ``which`` selects."""
        p0, p1, p2 = self.prefix
        return _Group(
            self.index[which],
            self.values[which],
            self.counts[which],
            self.distinct[which],
            self.n[which],
            self.shift[which],
            (p0[which], p1[which], p2[which]),
        )


def _prefix(a: FloatArray) -> FloatArray:
    """(S, L + 1) the prefix sums of each row of ``a`` (S, L), from 0."""
    out = np.zeros((a.shape[0], a.shape[1] + 1))
    np.cumsum(a, axis=1, out=out[:, 1:])
    return out


def _sorted_sets(arrays: Sequence[FloatArray]) -> tuple[FloatArray, IntArray]:
    """Each set's samples (1-D float64 arrays) sorted, set after set, and each set's size.

    Sets of one size are sorted as the rows of one array: a learning step sorts hundreds
    of sets of the same size (every pair's four differences), and a call per set cost
    more than the sorting. Each row goes through the same sort as the set alone would,
    so the values come out the same.
    """
    n = np.array([x.size for x in arrays], dtype=np.intp)
    out = np.empty(int(n.sum()))
    offsets = np.cumsum(n) - n
    by_size = np.argsort(n, kind="stable")
    edges = np.flatnonzero(np.diff(n[by_size])) + 1
    for members in np.split(by_size, edges) if arrays else []:
        size = int(n[members[0]])
        if len(members) == 1:
            out[offsets[members[0]] : offsets[members[0]] + size] = np.sort(arrays[members[0]])
            continue
        rows = np.sort(np.stack([arrays[i] for i in members.tolist()]), axis=1)
        out[offsets[members][:, None] + np.arange(size)] = rows
    return out, n


@dataclass(frozen=True, slots=True)
class _Reduced:
    """All sets reduced to their distinct values at once (one sort, no loop over sets).

    Attributes:
        values: Every set's distinct values, ascending, set after set.
        counts: The multiplicity of each.
        offsets: (S + 1,) set s holds ``values[offsets[s] : offsets[s + 1]]``.
        distinct: (S,) number of distinct values of each set.
        n: (S,) number of samples of each set.
    """

    values: FloatArray
    counts: FloatArray
    offsets: IntArray
    distinct: IntArray
    n: IntArray

    @classmethod
    def of(cls, sets: Sequence[FloatArray]) -> _Reduced:
        """The distinct values and counts of each set (as ``np.unique`` of each).

        Each set is a 1-D float64 array (``fit_sweep_table`` converts its input once).

        Raises:
            ValueError: A set is empty or holds a non-finite value.
        """
        x, n = _sorted_sets(sets)
        if (n == 0).any() or not np.all(np.isfinite(x)):
            msg = "a mixture needs at least one sample, all finite"
            raise ValueError(msg)
        owner = np.repeat(np.arange(len(n)), n)
        first = np.ones(len(x), dtype=bool)
        first[1:] = (x[1:] != x[:-1]) | (owner[1:] != owner[:-1])
        starts = np.flatnonzero(first)
        counts = np.diff(np.append(starts, len(x))).astype(np.float64)
        distinct = np.bincount(owner[starts], minlength=len(n)).astype(np.intp)
        offsets = np.concatenate([[0], np.cumsum(distinct)]).astype(np.intp)
        return cls(x[starts], counts, offsets, distinct, n)

    def groups(self, index: IntArray) -> list[_Group]:
        """The sets ``index``, grouped by size, each group padded and centred."""
        ordered = index[np.lexsort((index, self.distinct[index]))]
        sizes = self.distinct[ordered].tolist()
        groups: list[_Group] = []
        first = 0
        while first < len(ordered):
            last = first + 1
            while last < len(ordered) and (last + 1 - first) * sizes[last] <= _GROUP_CELLS:
                last += 1
            chunk = ordered[first:last]
            lengths = self.distinct[chunk]
            row = np.repeat(np.arange(len(chunk)), lengths)
            column = np.arange(len(row)) - np.repeat(np.cumsum(lengths) - lengths, lengths)
            where = self.offsets[chunk][row] + column
            values = np.zeros((len(chunk), sizes[last - 1]))
            counts = np.zeros_like(values)
            values[row, column] = self.values[where]
            counts[row, column] = self.counts[where]
            groups.append(_Group.of(chunk, values, counts))
            first = last
        return groups
