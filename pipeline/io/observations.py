"""The columns of a keypoint table that a model learns from, without pandas.

``ttm-pipe fit`` reads its table straight from Arrow into :class:`Observations`
(:func:`pipeline.io.keypoints.read_observations`): importing pandas alone takes a third
of a second and 45 MiB, and a DataFrame of 10,000 demonstrations holds about 200 MiB
more. Each string column is a :class:`Coded`: a code per row into its distinct values,
sorted, so that counting and grouping are integer operations and every string is held
once.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Self, cast

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from numpy.typing import NDArray

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["Coded", "Observations", "numpy_of"]


def numpy_of(column: pa.Array[Any] | pa.ChunkedArray[Any]) -> NDArray[Any]:
    """An integer Arrow column without nulls as numpy: a read-only view when one chunk.

    Arrow's own ``to_numpy`` goes through its pandas conversion, which imports pandas
    (a third of a second) even for an integer array; the data buffer needs no pandas.
    """
    if isinstance(column, pa.ChunkedArray):
        column = column.combine_chunks()
    if column.null_count:
        msg = f"a column of {column.null_count} nulls has no numpy array of {column.type}"
        raise ValueError(msg)
    if not pa.types.is_integer(column.type):
        msg = f"not an integer column: {column.type}"
        raise TypeError(msg)
    dtype = np.dtype(str(column.type))
    data = column.buffers()[1]
    if data is None or not len(column):
        return np.empty(0, dtype)
    return np.frombuffer(memoryview(data), dtype, len(column), column.offset * dtype.itemsize)


@dataclass(frozen=True, slots=True, eq=False)  # no == of numpy arrays
class Coded:
    """A column of strings as ``names[codes[i]]``, for row ``i``.

    ``names`` are the distinct strings of the column, sorted (by code point, as Python
    and Arrow compare them), each used by some row: code order is string order.
    """

    codes: NDArray[np.intp]
    names: tuple[str, ...]

    @classmethod
    def of_arrow(cls, column: pa.Array[Any] | pa.ChunkedArray[Any]) -> Self:
        """Code an Arrow string column (one without nulls)."""
        if isinstance(column, pa.ChunkedArray):
            column = column.combine_chunks()
        encoded = cast("pa.DictionaryArray[Any, Any]", pc.dictionary_encode(column))
        distinct = cast("list[str]", encoded.dictionary.to_pylist())  # no nulls
        return cls._ranked(numpy_of(encoded.indices), distinct)

    @classmethod
    def of_series(cls, column: pd.Series[str]) -> Self:
        """Code a column of a DataFrame (one without nulls)."""
        codes, uniques = column.factorize(sort=True)
        return cls(np.asarray(codes, dtype=np.intp), tuple(str(v) for v in uniques))

    @classmethod
    def of_strings(cls, strings: Sequence[str]) -> Self:
        """Code a sequence of strings."""
        values = sorted(set(strings))
        index = {v: i for i, v in enumerate(values)}
        codes = np.fromiter((index[s] for s in strings), dtype=np.intp, count=len(strings))
        return cls(codes, tuple(values))

    @classmethod
    def _ranked(cls, indices: NDArray[np.integer], distinct: list[str]) -> Self:
        """The column ``distinct[indices[i]]``, recoded so that code order is string order."""
        order = sorted(range(len(distinct)), key=distinct.__getitem__)
        rank = np.empty(len(distinct), dtype=np.intp)
        rank[order] = np.arange(len(distinct))
        return cls(rank[indices], tuple(distinct[i] for i in order))

    def __len__(self) -> int:
        """The number of rows."""
        return len(self.codes)

    def strings(self) -> list[str]:
        """The column as a list of strings (each distinct string one object)."""
        return np.asarray(self.names, dtype=object)[self.codes].tolist()  # type: ignore[no-any-return]

    def take(self, rows: NDArray[np.bool_]) -> Coded:
        """The rows where ``rows`` is true, ``names`` cut to those they use."""
        used, codes = np.unique(self.codes[rows], return_inverse=True)
        return Coded(codes.astype(np.intp), tuple(self.names[i] for i in used.tolist()))


@dataclass(frozen=True, slots=True, eq=False)
class Observations:
    """The rows of a keypoint table in table order, the columns a model learns from.

    ``action`` may differ from ``verb`` + ``object`` (numbered occurrences,
    :mod:`pipeline.model.occurrences`): these are observations to learn from, not a
    keypoint table to write.
    """

    demo: Coded
    hand: Coded
    verb: Coded
    action: Coded
    start_ns: NDArray[np.int64]
    end_ns: NDArray[np.int64]

    @classmethod
    def of_table(cls, table: pa.Table) -> Self:
        """The observations of a checked keypoint table read with Arrow."""
        demo, hand, verb, action = (
            Coded.of_arrow(table[c]) for c in ("demo_id", "hand", "verb", "action")
        )
        start, end = (
            numpy_of(table[c]).astype(np.int64, copy=False) for c in ("start_ns", "end_ns")
        )
        return cls(demo, hand, verb, action, start, end)

    @classmethod
    def of_frame(cls, frame: pd.DataFrame) -> Self:
        """The observations of a checked keypoint table as a DataFrame."""
        demo, hand, verb, action = (
            Coded.of_series(frame[c]) for c in ("demo_id", "hand", "verb", "action")
        )
        start, end = (frame[c].to_numpy(np.int64) for c in ("start_ns", "end_ns"))
        return cls(demo, hand, verb, action, start, end)

    def __len__(self) -> int:
        """The number of observations."""
        return len(self.start_ns)

    def take(self, rows: NDArray[np.bool_]) -> Observations:
        """The observations where ``rows`` is true, in their order."""
        return Observations(
            self.demo.take(rows),
            self.hand.take(rows),
            self.verb.take(rows),
            self.action.take(rows),
            self.start_ns[rows],
            self.end_ns[rows],
        )

    def with_actions(self, action: Coded) -> Observations:
        """The same observations with other action ids (aligned with the rows)."""
        if len(action) != len(self):
            msg = f"{len(action)} action ids for {len(self)} observations"
            raise ValueError(msg)
        return Observations(self.demo, self.hand, self.verb, action, self.start_ns, self.end_ns)
