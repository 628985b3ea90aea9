"""The keypoint table, ``keypoints.parquet``: its schema, its rules, reading and writing.

The contract is ``schemas/keypoints.schema.json`` (columns, Arrow types, sort order and
rules); this module builds the pyarrow schema from it and enforces the rules when the
table is built from segments (:func:`check_segments`), when it is written and when it is
read (:func:`keypoint_violations`). :func:`read_keypoints` gives a DataFrame;
:func:`read_observations` gives the columns a model learns from without importing
pandas, for ``ttm-pipe fit``.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
from numpy.typing import NDArray

from pipeline.errors import InputError
from pipeline.io.atomic import atomic_output
from pipeline.io.contracts import load_json_contract
from pipeline.io.observations import Coded, Observations, numpy_of
from pipeline.io.records import Rejected, Segment
from pipeline.io.table_contracts import table_schema, table_tag
from pipeline.io.tables import read_tagged_table
from pipeline.model.actions import HANDS, action_id
from pipeline.model.timebase import format_seconds

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "INT64_MAX",
    "KEYPOINTS_CONTRACT",
    "InputDigest",
    "check_segments",
    "keypoint_frame",
    "keypoint_schema",
    "keypoint_violations",
    "keypoints_table",
    "read_keypoint_table",
    "read_keypoints",
    "read_observations",
    "table_violations",
    "write_keypoints",
]

KEYPOINTS_CONTRACT: Final = "keypoints.schema.json"
INT64_MAX: Final = 2**63 - 1


@dataclass(frozen=True, slots=True)
class InputDigest:
    """A recording that went into an artefact, and the SHA-256 of its bytes."""

    path: str
    sha256: str


def keypoint_schema() -> pa.Schema:
    """Return the Arrow schema of the keypoint table (no column is nullable)."""
    return table_schema(KEYPOINTS_CONTRACT)


def _sort_key(seg: Segment) -> tuple[str, str, int, int, str, str]:
    return (seg.demo_id, seg.hand, seg.start_ns, seg.end_ns, seg.action, seg.source)


def _encodable(text: str) -> bool:
    """Whether ``text`` can be written as UTF-8."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def _record_violation(seg: Segment) -> str | None:
    """Return why one segment breaks a per-record rule, or ``None``."""
    if seg.hand not in HANDS:
        return f"unknown hand {seg.hand!r}; expected 'left' or 'right'"
    if not seg.verb:
        return "empty verb"
    for name, text in (("demo id", seg.demo_id), ("verb", seg.verb), ("object", seg.object)):
        # JSON escapes such as "\udcff" decode to lone surrogates, which no UTF-8 file
        # (nor Parquet) can hold: writing the table would fail far from the record.
        if not _encodable(text):
            return f"{name} {text!r} is not valid Unicode (a lone surrogate)"
    for name, value in (("start", seg.start_ns), ("end", seg.end_ns)):
        if not -INT64_MAX - 1 <= value <= INT64_MAX:
            return f"{name} time {value} ns is out of the int64 range"
    if seg.end_ns <= seg.start_ns:
        return (
            f"end ({format_seconds(seg.end_ns)} s) is not after start "
            f"({format_seconds(seg.start_ns)} s)"
        )
    return None


def check_segments(segments: Iterable[Segment]) -> tuple[list[Segment], list[Rejected]]:
    """Split segments into those that form valid demonstrations and the rejected ones.

    Per-record rules come first (a known hand, a verb, times in range, end after start).
    Then, within each hand of each demonstration in start order, a segment that starts
    before the end of the last kept one overlaps it and is rejected, naming the one it
    overlaps; the earlier segment is kept.

    Returns:
        The kept segments in table order, and the rejected ones in the same order.
    """
    kept: list[Segment] = []
    rejected: list[tuple[tuple[str, str, int, int, str, str], Rejected]] = []
    for seg in sorted(segments, key=_sort_key):
        reason = _record_violation(seg)
        if (
            reason is None
            and kept
            and (kept[-1].demo_id, kept[-1].hand)
            == (
                seg.demo_id,
                seg.hand,
            )
        ):
            last = kept[-1]
            if seg.start_ns < last.end_ns:
                reason = (
                    f"overlaps {last.source} in the {seg.hand} hand of demo {seg.demo_id!r}: "
                    f"{seg.action!r} starts at {format_seconds(seg.start_ns)} s, before "
                    f"{last.action!r} ends at {format_seconds(last.end_ns)} s"
                )
        if reason is None:
            kept.append(seg)
        else:
            rejected.append((_sort_key(seg), Rejected(seg.path, seg.record, reason)))
    return kept, [r for _, r in rejected]


def keypoints_table(
    segments: Sequence[Segment],
    inputs: Sequence[InputDigest] = (),
    parameters: Mapping[str, Any] | None = None,
) -> pa.Table:
    """Build the keypoint table from segments that passed :func:`check_segments`.

    Rows are sorted by the contract's ``sort_by``; ``seq_idx`` numbers each hand's
    observations in start order. The inputs' digests and the parameters go into the
    table's metadata (``ttm.inputs``, ``ttm.parameters``).
    """
    ordered = sorted(segments, key=_sort_key)
    seq_idx: list[int] = []
    previous: tuple[str, str] | None = None
    for seg in ordered:
        group = (seg.demo_id, seg.hand)
        seq_idx.append(seq_idx[-1] + 1 if group == previous else 0)
        previous = group
    columns: dict[str, list[Any]] = {
        "demo_id": [s.demo_id for s in ordered],
        "hand": [s.hand for s in ordered],
        "seq_idx": seq_idx,
        "verb": [s.verb for s in ordered],
        "object": [s.object for s in ordered],
        "action": [s.action for s in ordered],
        "start_ns": [s.start_ns for s in ordered],
        "end_ns": [s.end_ns for s in ordered],
        "source": [s.source for s in ordered],
    }
    metadata = {
        "ttm.schema": table_tag(KEYPOINTS_CONTRACT),
        "ttm.inputs": json.dumps([{"path": d.path, "sha256": d.sha256} for d in inputs]),
        "ttm.parameters": json.dumps(dict(parameters or {}), sort_keys=True),
    }
    return pa.table(columns, schema=keypoint_schema().with_metadata(metadata))


def keypoint_violations(table: pa.Table) -> list[tuple[int, str, str]]:
    """Return (row, rule id, reason) for every rule of the contract a table breaks.

    ``table`` has the keypoint columns (by name; any string and integer types); rows
    are 0-based, sorted, with rules by id within a row. The checks work on codes of the
    string columns (:class:`~pipeline.io.observations.Coded`) and numpy arrays, so that
    checking a large table stays cheap, and need no pandas. A table with a null breaks
    no-nulls, on each row with one; the other rules are not checked then, as they are
    not defined on nulls (a table with the keypoint schema holds none: Arrow and Parquet
    refuse one in a column that is not nullable).
    """
    found: list[tuple[int, str, str]] = []

    def report(mask: NDArray[np.bool_], rule: str, reason: str) -> None:
        found.extend((row, rule, reason) for row in np.flatnonzero(mask).tolist())

    rows = table.num_rows
    nulls = np.zeros(rows, dtype=bool)
    for column in table.columns:
        if column.null_count:
            nulls |= np.asarray(column.is_null().to_pylist(), dtype=bool)
    if nulls.any():
        report(nulls, "no-nulls", "a column is null")
        return sorted(found)
    if not rows:
        return []
    demo, hand, verb, obj, action = (
        Coded.of_arrow(table[c]) for c in ("demo_id", "hand", "verb", "object", "action")
    )
    seq_idx, start, end = (numpy_of(table[c]) for c in ("seq_idx", "start_ns", "end_ns"))
    unknown = [code for code, name in enumerate(hand.names) if name not in HANDS]
    report(np.isin(hand.codes, unknown), "known-hand", "hand is not 'left' or 'right'")
    report(verb.codes == _code_of(verb, ""), "verb-given", "empty verb")
    report(
        _wrong_action_ids(verb, obj, action), "action-id", "action is not the id of (verb, object)"
    )
    report(end <= start, "positive-duration", "end is not after start")
    # Each row's predecessor in its (demo, hand) in table order, as the rules read it.
    group = demo.codes.astype(np.int64) * len(hand.names) + hand.codes
    by_group = np.argsort(group, kind="stable")
    first = np.ones(rows, dtype=bool)
    first[1:] = group[by_group][1:] != group[by_group][:-1]
    previous_end = np.empty(rows, dtype=np.int64)
    previous_end[by_group[1:]] = end[by_group][:-1]
    previous_end[by_group[first]] = -INT64_MAX - 1
    report(start < previous_end, "no-overlap", "overlaps the previous observation")
    position = np.arange(rows)
    rank = np.empty(rows, dtype=np.int64)
    rank[by_group] = position - np.maximum.accumulate(np.where(first, position, 0))
    report(seq_idx != rank, "seq-idx", "seq_idx is not the rank by start")
    keys = load_json_contract(KEYPOINTS_CONTRACT)["sort_by"]
    # Arrow's sort is stable, and orders strings by their UTF-8 bytes: by code point.
    ordered = numpy_of(pc.sort_indices(table, sort_keys=[(k, "ascending") for k in keys]))
    report(ordered != position, "sorted", "rows are not sorted by " + ", ".join(keys))
    return sorted(found)


def _code_of(column: Coded, value: str) -> int:
    """The code of ``value`` in ``column``, -1 (no row's) when no row holds it."""
    return column.names.index(value) if value in column.names else -1


def _wrong_action_ids(verb: Coded, obj: Coded, action: Coded) -> NDArray[np.bool_]:
    """Rows whose action is not the id of their (verb, object), each triple checked once."""
    codes = np.stack([verb.codes, obj.codes, action.codes], axis=1)
    triples, triple_of = np.unique(codes, axis=0, return_inverse=True)
    wrong = [
        action.names[a] != action_id(verb.names[v], obj.names[o]) for v, o, a in triples.tolist()
    ]
    return np.asarray(wrong, dtype=bool)[triple_of.reshape(-1)]


def table_violations(frame: pd.DataFrame) -> list[tuple[int, str, str]]:
    """Return (row, rule id, reason) for every rule of the contract a DataFrame breaks.

    ``frame`` has the keypoint columns; rows are 0-based positions. The rules are those
    of :func:`keypoint_violations`, on the frame's columns as Arrow.
    """
    names = keypoint_schema().names
    return keypoint_violations(pa.Table.from_pandas(frame[names], preserve_index=False))


def write_keypoints(table: pa.Table, path: Path) -> None:
    """Check ``table`` against the contract and write it atomically to ``path``.

    The same table always gives the same bytes (fixed writer options, no timestamps).

    Raises:
        ValueError: The table breaks the contract (a bug of the caller).
        OutputError: The file cannot be written.
    """
    if not table.schema.equals(keypoint_schema()):
        msg = f"keypoint table has schema {table.schema}, expected {keypoint_schema()}"
        raise ValueError(msg)
    violations = keypoint_violations(table)
    if violations:
        row, rule, reason = violations[0]
        msg = f"keypoint table breaks rule {rule} at row {row}: {reason}"
        raise ValueError(msg)
    with atomic_output(path) as tmp:
        pq.write_table(table, tmp, compression="zstd", write_statistics=True)


def read_keypoint_table(path: Path | str) -> pa.Table:
    """Read and check a keypoint table; return it as read, an Arrow table in file order.

    Raises:
        InputError: The file is missing, not Parquet, not a keypoint table of this
            version, or breaks a rule of the contract (naming the first bad row).
    """
    path = Path(path)
    table = read_tagged_table(
        path, "keypoint", table_tag(KEYPOINTS_CONTRACT), keypoint_schema(), str(KEYPOINTS_CONTRACT)
    )
    violations = keypoint_violations(table)
    if violations:
        row, rule, reason = violations[0]
        raise InputError(path, f"breaks rule {rule}: {reason}", f"row {row}")
    return table


def read_keypoints(path: Path | str) -> pd.DataFrame:
    """Read and check a keypoint table; return it as a DataFrame in file order.

    The table's inputs and parameters (its metadata) are in the frame's ``attrs``, under
    ``ttm.inputs`` and ``ttm.parameters``.

    Raises:
        InputError: As :func:`read_keypoint_table`.
    """
    return keypoint_frame(read_keypoint_table(path))


def keypoint_frame(table: pa.Table) -> pd.DataFrame:
    """A checked keypoint table as a DataFrame, its metadata in the frame's ``attrs``."""
    frame = table.to_pandas()
    metadata = table.schema.metadata or {}
    frame.attrs["ttm.inputs"] = json.loads(metadata.get(b"ttm.inputs", b"[]"))
    frame.attrs["ttm.parameters"] = json.loads(metadata.get(b"ttm.parameters", b"{}"))
    return frame


def read_observations(path: Path | str) -> Observations:
    """Read and check a keypoint table; return the columns a model learns from.

    What :func:`read_keypoints` reads, without pandas: for ``ttm-pipe fit``.

    Raises:
        InputError: As :func:`read_keypoint_table`.
    """
    observations = Observations.of_table(read_keypoint_table(path))
    # The table is gone, but Arrow's pool (mimalloc) keeps its pages for Arrow's next
    # allocations: 90 MiB of a table of 10,000 demonstrations, held through the fit's
    # peak unless given back.
    pa.default_memory_pool().release_unused()
    return observations
