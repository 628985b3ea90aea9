"""The samples of an APKM read from ``apkm.json``: its samples file, read on first use.

:func:`~pipeline.io.apkm.read_apkm` gives each pair a :class:`StoredSamples` of one
:class:`SamplesFile`: the first access to any pair's samples reads and checks the whole
file (its SHA-256 as ``apkm.json`` records it, its columns, its pairs in their order,
their numbers of rows and ranges), so a reader that never asks never opens it.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from pipeline.errors import InputError
from pipeline.io.apkm_samples import PAIR_COLUMNS, REFIT, SAMPLES_CONTRACT, samples_schema
from pipeline.io.files import read_whole
from pipeline.io.model_times import check_seconds
from pipeline.io.table_contracts import table_tag
from pipeline.io.tables import read_tagged_table
from pipeline.limits import MAX_SAMPLES_FILE_BYTES
from pipeline.model.apkm import KeypointSets, Support
from pipeline.model.relations.allen import KEYPOINTS, Keypoints

__all__ = ["Pair", "SamplesFile", "StoredSamples"]

Pair = tuple[str, str]


class SamplesFile:
    """The samples file of one ``apkm.json``: read and checked whole on first use.

    Attributes:
        path: The file.
        referrer: The ``apkm.json`` that names it.
        sha256: The digest ``referrer`` records.
        pairs: The pairs ``referrer`` lists, in order, with the number and range of
            their samples.
    """

    def __init__(
        self,
        path: Path,
        referrer: Path,
        sha256: str,
        pairs: Sequence[tuple[Pair, int, Mapping[Keypoints, Support]]],
    ) -> None:
        """Refer to ``path``; nothing is read until :meth:`samples`."""
        self.path = path
        self.referrer = referrer
        self.sha256 = sha256
        self.pairs = tuple(pairs)
        self._loaded: dict[Pair, dict[Keypoints, NDArray[np.float64]]] | None = None

    def samples(self, pair: Pair) -> Mapping[Keypoints, NDArray[np.float64]]:
        """The samples of ``pair`` (a1 < a2, one of :attr:`pairs`).

        Raises:
            InputError: The file is missing, altered since the fit (its SHA-256), not
                a samples table of this version, or does not hold the pairs and
                numbers of samples ``apkm.json`` records.
        """
        if self._loaded is None:
            self._loaded = self._load()
        return self._loaded[pair]

    def _fail(self, reason: str, record: str | None = None) -> InputError:
        return InputError(self.path, reason, record)

    def _load(self) -> dict[Pair, dict[Keypoints, NDArray[np.float64]]]:
        table = self._table()
        counts = np.array([n for _, n, _ in self.pairs], dtype=np.int64)
        if table.num_rows != int(counts.sum()):
            msg = f"{table.num_rows} rows; {self.referrer.name} records {int(counts.sum())}"
            raise self._fail(msg)
        self._check_pairs(table, counts)
        values = {k: self._differences(table, k) for k in KEYPOINTS}
        offsets = np.concatenate([[0], np.cumsum(counts)])
        loaded = {}
        for i, (pair, _, support) in enumerate(self.pairs):
            sets = {k: values[k][offsets[i] : offsets[i + 1]] for k in KEYPOINTS}
            for k in KEYPOINTS:
                if (float(sets[k].min()), float(sets[k].max())) != tuple(support[k]):
                    msg = f"the range of {k} is not the one {self.referrer.name} records"
                    raise self._fail(msg, f"pair {pair}")
            loaded[pair] = sets
        return loaded

    def _table(self) -> pa.Table:
        """The file's table, once its digest and columns are checked."""
        try:
            data = read_whole(self.path, MAX_SAMPLES_FILE_BYTES)
        except InputError as err:
            msg = f"{err.reason} (the keypoint differences of {self.referrer.name}); {REFIT}"
            raise self._fail(msg) from err
        found = hashlib.sha256(data).hexdigest()
        if found != self.sha256:
            msg = (
                f"SHA-256 {found} is not the {self.sha256} {self.referrer.name} records: "
                f"changed since the fit; {REFIT}"
            )
            raise self._fail(msg)
        table = read_tagged_table(
            self.path,
            "apkm_samples",
            table_tag(SAMPLES_CONTRACT),
            samples_schema(),
            SAMPLES_CONTRACT,
            data=data,
        )
        for name in table.column_names:
            if table.column(name).null_count:
                msg = f"column {name} holds a null"
                raise self._fail(msg)
        return table

    def _differences(self, table: pa.Table, k: Keypoints) -> NDArray[np.float64]:
        column: NDArray[np.float64] = table.column(k).to_numpy()
        if not np.all(np.isfinite(column)):
            msg = "holds a difference that is NaN or infinite"
            raise self._fail(msg, f"column {k}")
        check_seconds(self.path, f"column {k}", column)
        column.setflags(write=False)  # shared by every reader of the model
        return column

    def _check_pairs(self, table: pa.Table, counts: NDArray[np.int64]) -> None:
        """Raise unless the rows come pair by pair as ``apkm.json`` lists them."""
        for side, at in zip(PAIR_COLUMNS, range(2), strict=True):
            names = sorted({p[0][at] for p in self.pairs})
            index = {a: i for i, a in enumerate(names)}
            expected = np.repeat(np.array([index[p[0][at]] for p in self.pairs], np.int64), counts)
            got = _codes(table.column(side), index)
            if got is None:
                msg = "holds a pair id beyond its dictionary"
                raise self._fail(msg, f"column {side}")
            wrong = np.flatnonzero(got != expected)
            if len(wrong):
                row = int(wrong[0])
                msg = f"not the pairs {self.referrer.name} lists, in its order"
                raise self._fail(msg, f"row {row}, column {side}")


def _codes(column: pa.ChunkedArray[Any], index: Mapping[str, int]) -> NDArray[np.int64] | None:
    """Each row's name as its number in ``index`` (-1: not in it); ``None``: a bad code.

    The column's type was checked (a dictionary of strings); each chunk may have its own
    dictionary.
    """
    parts = []
    for chunk in column.chunks:
        if not isinstance(chunk, pa.DictionaryArray):
            return None
        names = chunk.dictionary.to_pylist()
        lookup = np.array(
            [index.get(name, -1) if isinstance(name, str) else -1 for name in names],
            dtype=np.int64,
        )
        codes = chunk.indices.to_numpy(zero_copy_only=False).astype(np.int64)
        if len(codes) and (codes.min() < 0 or codes.max() >= len(names)):
            return None
        parts.append(lookup[codes])
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)


class StoredSamples(KeypointSets):
    """One pair's samples in its samples file, read (all pairs at once) on first access."""

    __slots__ = ("_file", "_pair")

    def __init__(self, file: SamplesFile, pair: Pair) -> None:
        """The samples of ``pair`` in ``file``."""
        self._file = file
        self._pair = pair

    def __getitem__(self, key: Keypoints) -> NDArray[np.float64]:
        """The differences of ``key``; reads the file if no pair's were read yet.

        Raises:
            InputError: The samples file cannot be read or does not match.
        """
        if key not in KEYPOINTS:
            raise KeyError(key)
        return self._file.samples(self._pair)[key]

    def __repr__(self) -> str:
        """Which pair of which file, without reading it."""
        return f"<samples of {self._pair} in {self._file.path}>"
