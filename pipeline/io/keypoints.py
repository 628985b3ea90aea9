"""The keypoint table, ``keypoints.parquet``: its schema, its rules, reading and writing.

The contract is ``schemas/keypoints.schema.json`` (columns, Arrow types, sort order and
rules); this module builds the pyarrow schema from it and enforces the rules when the
table is built from segments (:func:`check_segments`), when it is written and when it is
read (:func:`table_violations`).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any, Final

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.errors import InputError
from pipeline.io.atomic import atomic_output
from pipeline.io.contracts import load_json_contract
from pipeline.io.messages import format_seconds
from pipeline.io.records import Rejected, Segment
from pipeline.io.tables import read_tagged_table
from pipeline.model.actions import HANDS, action_id

__all__ = [
    "INT64_MAX",
    "KEYPOINTS_CONTRACT",
    "InputDigest",
    "check_segments",
    "keypoint_schema",
    "keypoints_table",
    "read_keypoints",
    "table_violations",
    "write_keypoints",
]

KEYPOINTS_CONTRACT: Final = "keypoints.schema.json"
INT64_MAX: Final = 2**63 - 1
_ARROW_TYPES: Final = {"string": pa.string(), "int32": pa.int32(), "int64": pa.int64()}


@dataclass(frozen=True, slots=True)
class InputDigest:
    """A recording that went into an artefact, and the SHA-256 of its bytes."""

    path: str
    sha256: str


@cache
def _contract() -> dict[str, Any]:
    return load_json_contract(KEYPOINTS_CONTRACT)


def _schema_tag() -> str:
    contract = _contract()
    return f"{contract['name']}/{contract['version']}"


@cache
def keypoint_schema() -> pa.Schema:
    """Return the Arrow schema of the keypoint table (no column is nullable)."""
    return pa.schema(
        [
            pa.field(col["name"], _ARROW_TYPES[col["type"]], nullable=False)
            for col in _contract()["columns"]
        ]
    )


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
        "ttm.schema": _schema_tag(),
        "ttm.inputs": json.dumps([{"path": d.path, "sha256": d.sha256} for d in inputs]),
        "ttm.parameters": json.dumps(dict(parameters or {}), sort_keys=True),
    }
    return pa.table(columns, schema=keypoint_schema().with_metadata(metadata))


def table_violations(frame: pd.DataFrame) -> list[tuple[int, str, str]]:
    """Return (row, rule id, reason) for every rule of the contract a table breaks.

    ``frame`` has the keypoint columns in file order; rows are 0-based. The checks are
    vectorised so that reading a large table stays cheap.
    """
    found: list[tuple[int, str, str]] = []

    def report(mask: pd.Series[bool], rule: str, reason: str) -> None:
        found.extend((int(row), rule, reason) for row in frame.index[mask.to_numpy()])

    report(frame.isna().any(axis=1), "no-nulls", "a column is null")
    report(~frame["hand"].isin(HANDS), "known-hand", "hand is not 'left' or 'right'")
    report(frame["verb"] == "", "verb-given", "empty verb")
    expected = [action_id(v, o) for v, o in zip(frame["verb"], frame["object"], strict=True)]
    report(
        frame["action"] != pd.Series(expected, index=frame.index, dtype=object),
        "action-id",
        "action is not the id of (verb, object)",
    )
    report(frame["end_ns"] <= frame["start_ns"], "positive-duration", "end is not after start")
    groups = frame.groupby(["demo_id", "hand"], sort=False)
    # A fill value keeps int64: NaN would make the column float64, too coarse at epoch ns.
    previous_end = groups["end_ns"].shift(1, fill_value=-INT64_MAX - 1)
    report(frame["start_ns"] < previous_end, "no-overlap", "overlaps the previous observation")
    report(frame["seq_idx"] != groups.cumcount(), "seq-idx", "seq_idx is not the rank by start")
    keys = _contract()["sort_by"]
    ordered = frame.sort_values(keys, kind="stable").index
    if not (ordered == frame.index).all():
        report(
            pd.Series(ordered != frame.index, index=frame.index),
            "sorted",
            "rows are not sorted by " + ", ".join(keys),
        )
    return sorted(found)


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
    violations = table_violations(table.to_pandas())
    if violations:
        row, rule, reason = violations[0]
        msg = f"keypoint table breaks rule {rule} at row {row}: {reason}"
        raise ValueError(msg)
    with atomic_output(path) as tmp:
        pq.write_table(table, tmp, compression="zstd", write_statistics=True)


def read_keypoints(path: Path | str) -> pd.DataFrame:
    """Read and check a keypoint table; return it as a DataFrame in file order.

    Raises:
        InputError: The file is missing, not Parquet, not a keypoint table of this
            version, or breaks a rule of the contract (naming the first bad row).
    """
    path = Path(path)
    table = read_tagged_table(
        path, "keypoint", _schema_tag(), keypoint_schema(), str(KEYPOINTS_CONTRACT)
    )
    frame = table.to_pandas()
    violations = table_violations(frame)
    if violations:
        row, rule, reason = violations[0]
        raise InputError(path, f"breaks rule {rule}: {reason}", f"row {row}")
    metadata = table.schema.metadata or {}
    frame.attrs["ttm.inputs"] = json.loads(metadata.get(b"ttm.inputs", b"[]"))
    frame.attrs["ttm.parameters"] = json.loads(metadata.get(b"ttm.parameters", b"{}"))
    return frame
