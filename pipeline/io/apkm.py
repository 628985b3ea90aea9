"""``apkm.json`` and its samples file: the fitted APKM.

``apkm.json`` (``schemas/apkm.schema.json``) holds the GMMs, the parameters, each action's
duration statistics and, per pair, the number and range of its keypoint differences:
all that inference by the APKM method reads. The differences themselves, millions in a
large fit, go to a Parquet file beside it (``apkm.samples.parquet``,
``schemas/apkm_samples.schema.json``) that ``apkm.json`` names and records the SHA-256
of. Only the baseline (``infer --method symbolic``) and the report's GMM pictures read
them: :func:`read_apkm` gives each pair a mapping that reads and checks the whole file
on the first access to any pair's samples, so a reader that never asks never opens it.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from functools import cache
from pathlib import Path
from typing import Any, Final

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import NDArray

from pipeline.errors import InputError, OutputError
from pipeline.io.atomic import atomic_outputs, check_destination
from pipeline.io.contracts import load_json_contract
from pipeline.io.digest import sha256_of
from pipeline.io.files import read_whole
from pipeline.io.inputs import InputRef
from pipeline.io.jsonartefact import json_artefact_text, read_json_artefact
from pipeline.io.tables import read_tagged_table
from pipeline.limits import MAX_MODEL_SECONDS, MAX_SAMPLES_FILE_BYTES
from pipeline.model.apkm import (
    APKM,
    DurationStats,
    FitParameters,
    KeypointSets,
    PairModel,
    Support,
)
from pipeline.model.mixture import Mixture
from pipeline.model.relations.allen import KEYPOINTS, Keypoints
from pipeline.model.timebase import NS_DECIMALS

__all__ = [
    "APKM_CONTRACT",
    "SAMPLES_CONTRACT",
    "InputRef",
    "check_seconds",
    "duration_document",
    "read_apkm",
    "read_durations",
    "samples_path",
    "samples_schema",
    "write_apkm",
]

APKM_CONTRACT: Final = "apkm.schema.json"
SAMPLES_CONTRACT: Final = "apkm_samples.schema.json"
_TAG: Final = "apkm/2"
_REFIT: Final = "refit it (ttm-pipe fit KEYPOINTS -o APKM)"
_ARROW_TYPES: Final = {
    "dictionary<int32, string>": pa.dictionary(pa.int32(), pa.string()),
    "float64": pa.float64(),
}
_PAIR_COLUMNS: Final = ("a1", "a2")
_GROUP_ROWS: Final = 1 << 18  # rows of a row group of the samples file (one pair may exceed)

Pair = tuple[str, str]


@cache
def _samples_contract() -> dict[str, Any]:
    return load_json_contract(SAMPLES_CONTRACT)


def _samples_tag() -> str:
    return f"{_samples_contract()['name']}/{_samples_contract()['version']}"


@cache
def samples_schema() -> pa.Schema:
    """The Arrow schema of the samples file (no metadata; no column is nullable)."""
    return pa.schema(
        [
            pa.field(col["name"], _ARROW_TYPES[col["type"]], nullable=False)
            for col in _samples_contract()["columns"]
        ]
    )


def samples_path(path: Path) -> Path:
    """The samples file of the APKM file ``path``: ``apkm.json`` -> ``apkm.samples.parquet``.

    >>> samples_path(Path("build/apkm.json")).as_posix(), samples_path(Path(".json")).name
    ('build/apkm.samples.parquet', 'apkm.samples.parquet')
    """
    stem = path.name.removesuffix(".json").lstrip(".") or "apkm"  # never a hidden file
    return path.with_name(f"{stem}.samples.parquet")


def _gmm(m: Mixture) -> dict[str, Any]:
    return {
        "weights": [float(w) for w in m.weights],
        "means": [float(x) for x in m.means],
        "stds": [float(s) for s in m.stds],
        "n": m.n,
        "bic": [float(b) for b in m.bic],
        "converged": m.converged,
    }


def duration_document(d: DurationStats) -> dict[str, Any]:
    """The JSON form of one action's statistics (``apkm.json`` and ``constraints.json``).

    ``start`` and ``hands`` are left out when unknown (a model fitted before they were
    recorded), so that such a model is written back as it was read.
    """
    doc: dict[str, Any] = {"n": d.n, "mean": d.mean, "std": d.std, "min": d.min, "max": d.max}
    if d.start is not None:
        doc["start"] = d.start
    if d.hands:
        doc["hands"] = dict(sorted(d.hands.items()))
    return doc


def check_seconds(path: Path, where: str, values: Any) -> None:  # noqa: ANN401 - numbers or arrays
    """Raise unless every number of ``values`` (seconds) lies within +-:data:`MAX_MODEL_SECONDS`.

    Raises:
        InputError: One does not; the record is ``where``.
    """
    largest = float(np.max(np.abs(np.asarray(values, dtype=np.float64)), initial=0.0))
    if largest > MAX_MODEL_SECONDS:
        msg = f"{largest:g} s is beyond any time of a keypoint table ({MAX_MODEL_SECONDS:.3g} s)"
        raise InputError(path, msg, where)


def read_durations(doc: dict[str, Any], path: Path) -> dict[str, DurationStats]:
    """The statistics of a (schema-checked) ``durations`` object of the file ``path``.

    Raises:
        InputError: A time is beyond :data:`MAX_MODEL_SECONDS`, or ``min`` exceeds ``max``.
    """
    for action, d in doc.items():
        check_seconds(path, f"durations/{action}", [d[k] for k in ("mean", "std", "min", "max")])
        if d["min"] > d["max"]:  # the planner would report it as an infeasible request
            msg = f"least duration {d['min']} s exceeds the greatest, {d['max']} s"
            raise InputError(path, msg, f"durations/{action}")
    return {a: DurationStats(**d) for a, d in doc.items()}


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
    for side in _PAIR_COLUMNS:
        codes = np.repeat(np.array([index[getattr(p, side)] for p in pairs], np.int32), counts)
        columns[side] = pa.DictionaryArray.from_arrays(_view(codes, pa.int32()), dictionary)
    rounded: dict[Keypoints, NDArray[np.float64]] = {}
    for k in KEYPOINTS:
        sets = [np.asarray(p.samples[k], dtype=np.float64) for p in pairs]
        column = np.concatenate(sets) if sets else np.zeros(0)
        np.round(column, NS_DECIMALS, out=column)  # in place: no second copy
        rounded[k] = column
        columns[k] = _view(column, pa.float64())
    schema = samples_schema().with_metadata({"ttm.schema": _samples_tag()})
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


def _write_samples(pairs: Sequence[PairModel], path: Path) -> list[dict[str, Any]]:
    """Write the samples file of ``pairs`` to ``path``; return the pairs' documents.

    A row group at a time (:func:`_groups`), so that no more than one group's rows are
    copied at once: a fit's samples are millions.
    """
    names = sorted({a for p in pairs for a in (p.a1, p.a2)})
    schema = samples_schema().with_metadata({"ttm.schema": _samples_tag()})
    documents = []
    with pq.ParquetWriter(path, schema, compression="zstd") as writer:
        for group in _groups(pairs):
            table, written = _samples_table(group, names)
            writer.write_table(table, row_group_size=table.num_rows)
            offsets = np.concatenate([[0], np.cumsum([p.n for p in group], dtype=np.int64)])
            documents += [
                _pair_document(p, {k: written[k][offsets[i] : offsets[i + 1]] for k in KEYPOINTS})
                for i, p in enumerate(group)
            ]
    return documents


def _pair_document(
    p: PairModel, rounded: Mapping[Keypoints, NDArray[np.float64]]
) -> dict[str, Any]:
    return {
        "a1": p.a1,
        "a2": p.a2,
        "n": p.n,
        # The range of the differences as written: what a reader of the file computes.
        "support": {k: [float(rounded[k].min()), float(rounded[k].max())] for k in KEYPOINTS},
        "gmms": {k: _gmm(p.mixtures[k]) for k in KEYPOINTS},
    }


def write_apkm(apkm: APKM, path: Path, source: InputRef) -> None:
    """Write ``apkm`` to ``path`` and its samples beside it (:func:`samples_path`).

    Both atomically, the samples first: ``path`` names them by SHA-256, so a reader
    never finds a new ``apkm.json`` with old samples; a failure leaves neither file of
    a first fit (:func:`~pipeline.io.atomic.atomic_outputs`). The same model gives the
    same bytes in both.

    Raises:
        UsageError: A destination is a folder, or under a file.
        OutputError: A file cannot be written.
    """
    check_destination(path)  # a mistaken -o is named as given, before its samples file
    pairs = [p for _, p in sorted(apkm.pairs.items())]
    sidecar = samples_path(path)
    with atomic_outputs(sidecar, path) as (table_tmp, json_tmp):
        try:
            documents = _write_samples(pairs, table_tmp)
        except OSError as err:  # Arrow's errors name no file: name the samples file
            raise OutputError(sidecar, err.strerror or str(err)) from err
        doc = {
            "schema": _TAG,
            "parameters": apkm.parameters.as_dict(),
            "input": source,
            "samples": {"path": sidecar.name, "sha256": sha256_of(table_tmp)},
            "actions": list(apkm.actions),
            "durations": {a: duration_document(d) for a, d in sorted(apkm.durations.items())},
            "pairs": documents,
        }
        json_tmp.write_text(json_artefact_text(doc, APKM_CONTRACT), encoding="utf-8")


def _mixture(doc: dict[str, Any], path: Path, where: str) -> Mixture:
    sizes = {len(doc["weights"]), len(doc["means"]), len(doc["stds"])}
    if len(sizes) != 1:
        raise InputError(path, "weights, means and stds differ in length", where)
    weights = np.asarray(doc["weights"], dtype=np.float64)
    if abs(float(weights.sum()) - 1.0) > 1e-6:  # noqa: PLR2004 - rounding of a sum of 1
        raise InputError(path, f"weights sum to {weights.sum():.6f}, not 1", where)
    return Mixture(
        weights,
        np.asarray(doc["means"], dtype=np.float64),
        np.asarray(doc["stds"], dtype=np.float64),
        int(doc["n"]),
        tuple(float(b) for b in doc["bic"]),
        bool(doc["converged"]),
    )


class _SamplesFile:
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
            msg = f"{err.reason} (the keypoint differences of {self.referrer.name}); {_REFIT}"
            raise self._fail(msg) from err
        found = hashlib.sha256(data).hexdigest()
        if found != self.sha256:
            msg = (
                f"SHA-256 {found} is not the {self.sha256} {self.referrer.name} records: "
                f"changed since the fit; {_REFIT}"
            )
            raise self._fail(msg)
        table = read_tagged_table(
            self.path,
            "apkm_samples",
            _samples_tag(),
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
        for side, at in zip(_PAIR_COLUMNS, range(2), strict=True):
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


class _StoredSamples(KeypointSets):
    """One pair's samples in its samples file, read (all pairs at once) on first access."""

    __slots__ = ("_file", "_pair")

    def __init__(self, file: _SamplesFile, pair: Pair) -> None:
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


def _support(item: dict[str, Any], path: Path, where: str) -> dict[Keypoints, Support]:
    support: dict[Keypoints, Support] = {}
    for k in KEYPOINTS:
        low, high = (float(x) for x in item["support"][k])
        check_seconds(path, f"{where}/support/{k}", [low, high])
        if low > high:
            msg = f"least difference {low} s exceeds the greatest, {high} s"
            raise InputError(path, msg, f"{where}/support/{k}")
        support[k] = (low, high)
    return support


def read_apkm(path: Path) -> tuple[APKM, InputRef]:
    """Read and check an APKM file; return it and the reference to its input.

    The pairs' samples are read from the samples file when first asked for (see the
    module docstring): an error in that file is raised then, by that access.

    Raises:
        InputError: The file is missing, not an APKM of this version (one of an older
            version says to refit), breaks the schema, or is inconsistent (a pair of
            unknown actions or listed twice, a range upside down).
    """
    doc = read_json_artefact(path, APKM_CONTRACT, _TAG, remedy=_REFIT)
    actions = tuple(doc["actions"])
    listed: list[tuple[Pair, int, Mapping[Keypoints, Support]]] = []
    pairs: dict[Pair, PairModel] = {}
    file = _SamplesFile(
        path.parent / doc["samples"]["path"], path, doc["samples"]["sha256"], listed
    )
    for i, item in enumerate(doc["pairs"]):
        where = f"pairs/{i}"
        a1, a2 = item["a1"], item["a2"]
        if not a1 < a2 or a1 not in actions or a2 not in actions:
            raise InputError(
                path, f"pair ({a1!r}, {a2!r}) is not two known actions, a1 < a2", where
            )
        if (a1, a2) in pairs:
            raise InputError(path, f"pair ({a1!r}, {a2!r}) is listed twice", where)
        for k in KEYPOINTS:
            gmm = item["gmms"][k]
            check_seconds(path, f"{where}/gmms/{k}", [*gmm["means"], *gmm["stds"]])
        mixtures = {k: _mixture(item["gmms"][k], path, f"{where}/gmms/{k}") for k in KEYPOINTS}
        support = _support(item, path, where)
        listed.append(((a1, a2), int(item["n"]), support))
        samples = _StoredSamples(file, (a1, a2))
        pairs[(a1, a2)] = PairModel(a1, a2, samples, mixtures, int(item["n"]), support)
    file.pairs = tuple(listed)
    durations = read_durations(doc["durations"], path)
    return APKM(actions, pairs, durations, FitParameters.of(doc["parameters"])), doc["input"]
