"""``apkm.samples.parquet``: the keypoint differences of an APKM, beside its ``apkm.json``.

One row per observation pair of each action pair, pair by pair in the order
``apkm.json`` lists them (``schemas/apkm_samples.schema.json``): the pair's two action
ids and the four differences, rounded to whole nanoseconds. :func:`write_samples` writes
it a row group at a time; :mod:`pipeline.io.stored_samples` reads it back.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import NDArray

from pipeline.io.table_contracts import table_schema, table_tag
from pipeline.model.apkm import PairModel
from pipeline.model.relations.allen import KEYPOINTS, Keypoints
from pipeline.model.timebase import NS_DECIMALS

__all__ = [
    "PAIR_COLUMNS",
    "REFIT",
    "SAMPLES_CONTRACT",
    "samples_path",
    "samples_schema",
    "write_samples",
]

SAMPLES_CONTRACT: Final = "apkm_samples.schema.json"
REFIT: Final = "refit it (ttm-pipe fit KEYPOINTS -o APKM)"
"""What to do about an APKM file or samples file that cannot be read."""
PAIR_COLUMNS: Final = ("a1", "a2")
_GROUP_ROWS: Final = 1 << 18  # rows of a row group of the samples file (one pair may exceed)


def samples_schema() -> pa.Schema:
    """The Arrow schema of the samples file (no metadata; no column is nullable)."""
    return table_schema(SAMPLES_CONTRACT)


def samples_path(path: Path) -> Path:
    """The samples file of the APKM file ``path``: ``apkm.json`` -> ``apkm.samples.parquet``.

    >>> samples_path(Path("build/apkm.json")).as_posix(), samples_path(Path(".json")).name
    ('build/apkm.samples.parquet', 'apkm.samples.parquet')
    """
    stem = path.name.removesuffix(".json").lstrip(".") or "apkm"  # never a hidden file
    return path.with_name(f"{stem}.samples.parquet")


def _groups(pairs: Sequence[PairModel]) -> list[list[PairModel]]:
    """The pairs in runs of at most :data:`_GROUP_ROWS` rows (a larger pair alone)."""
    groups: list[list[PairModel]] = []
    rows = 0
    for p in pairs:
        if not groups or rows + p.n > _GROUP_ROWS:
            groups.append([])
            rows = 0
        groups[-1].append(p)
        rows += p.n
    return groups


def _samples_table(
    pairs: Sequence[PairModel], names: Sequence[str]
) -> tuple[pa.Table, dict[Keypoints, NDArray[np.float64]]]:
    """One row per observation pair of ``pairs``, pair by pair, ids of ``names``.

    Returns:
        The table, and its four sample columns as numpy arrays (the same memory).
    """
    index = {a: i for i, a in enumerate(names)}
    counts = np.array([p.n for p in pairs], dtype=np.int64)
    dictionary = _strings(names)
    columns: dict[str, pa.Array[Any]] = {}
    for side in PAIR_COLUMNS:
        codes = np.repeat(np.array([index[getattr(p, side)] for p in pairs], np.int32), counts)
        columns[side] = pa.DictionaryArray.from_arrays(_view(codes, pa.int32()), dictionary)
    rounded: dict[Keypoints, NDArray[np.float64]] = {}
    for k in KEYPOINTS:
        sets = [np.asarray(p.samples[k], dtype=np.float64) for p in pairs]
        column = np.concatenate(sets) if sets else np.zeros(0)
        np.round(column, NS_DECIMALS, out=column)  # in place: no second copy
        rounded[k] = column
        columns[k] = _view(column, pa.float64())
    schema = samples_schema().with_metadata({"ttm.schema": table_tag(SAMPLES_CONTRACT)})
    return pa.table(columns, schema=schema), rounded


# pa.array(values) asks pandas whether values is one of its arrays, importing it (a third
# of a second) into a fit that has no other use for it: the arrays are built from buffers.
def _view(values: NDArray[Any], arrow_type: pa.DataType) -> pa.Array[Any]:
    """The Arrow array of ``values`` (no nulls, of ``arrow_type``'s layout), as a view."""
    data = pa.py_buffer(np.ascontiguousarray(values).data)
    return pa.Array.from_buffers(arrow_type, len(values), [None, data])


def _strings(strings: Sequence[str]) -> pa.Array[Any]:
    """The Arrow string array of ``strings``."""
    encoded = [s.encode("utf-8") for s in strings]
    offsets = np.zeros(len(encoded) + 1, dtype=np.int32)
    np.cumsum([len(e) for e in encoded], out=offsets[1:])
    buffers = [None, pa.py_buffer(offsets.data), pa.py_buffer(b"".join(encoded))]
    return pa.Array.from_buffers(pa.string(), len(encoded), buffers)


def write_samples(pairs: Sequence[PairModel], path: Path) -> list[dict[Keypoints, list[float]]]:
    """Write the samples file of ``pairs`` to ``path``; return each pair's ranges.

    A row group at a time (:func:`_groups`), so that no more than one group's rows are
    copied at once: a fit's samples are millions. The ranges, ``[least, greatest]`` of
    each difference, are those of the differences as written: what a reader of the
    file computes.
    """
    names = sorted({a for p in pairs for a in (p.a1, p.a2)})
    schema = samples_schema().with_metadata({"ttm.schema": table_tag(SAMPLES_CONTRACT)})
    ranges = []
    with pq.ParquetWriter(path, schema, compression="zstd") as writer:
        for group in _groups(pairs):
            table, written = _samples_table(group, names)
            writer.write_table(table, row_group_size=table.num_rows)
            offsets = np.concatenate([[0], np.cumsum([p.n for p in group], dtype=np.int64)])
            for i in range(len(group)):
                rounded = {k: written[k][offsets[i] : offsets[i + 1]] for k in KEYPOINTS}
                ranges.append(
                    {k: [float(rounded[k].min()), float(rounded[k].max())] for k in KEYPOINTS}
                )
    return ranges
