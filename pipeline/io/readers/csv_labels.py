"""CSV label files: one row per segment, header ``demo_id,hand,verb,object,start,end``.

Times are seconds. They are parsed as decimals, not floats, so that a label written with
nanosecond digits comes back to the nanosecond (a float holds only about 16 digits, i.e.
~0.2 us at epoch times). The standard library's ``csv`` module is used rather than
pandas because it reports the physical line of every record, which errors must name.
"""

from __future__ import annotations

import csv
from collections.abc import Iterator
from decimal import ROUND_HALF_EVEN, Decimal, InvalidOperation
from typing import Final

from pipeline.errors import InputError
from pipeline.io.messages import NS_PER_S
from pipeline.io.readers.base import ReadOptions, Recording
from pipeline.io.records import Record, Rejected, Segment
from pipeline.model.actions import Observation

__all__ = ["CSV_COLUMNS", "CsvReader", "seconds_to_ns"]

CSV_COLUMNS: Final = ("demo_id", "hand", "verb", "object", "start", "end")


def seconds_to_ns(text: str) -> int:
    """Parse a decimal number of seconds into integer nanoseconds (half-even rounding).

    >>> seconds_to_ns("1.5")
    1500000000
    >>> seconds_to_ns("1700000000.123456789")
    1700000000123456789

    Raises:
        ValueError: ``text`` is not a finite number.
    """
    try:
        value = Decimal(text.strip())
    except InvalidOperation:
        msg = f"not a number: {text!r}"
        raise ValueError(msg) from None
    if not value.is_finite():
        msg = f"not a finite number: {text!r}"
        raise ValueError(msg)
    return int((value * NS_PER_S).to_integral_value(ROUND_HALF_EVEN))


class CsvReader:
    """Reads a CSV label file; extra columns are allowed and ignored."""

    name = "csv"

    def read(self, recording: Recording, options: ReadOptions) -> Iterator[Record]:  # noqa: ARG002 - the protocol's signature
        """Yield one segment per data row."""
        path = recording.path
        try:
            # utf-8-sig: spreadsheet programs often start a CSV with a byte-order mark.
            with path.open(encoding="utf-8-sig", newline="") as stream:
                rows = csv.reader(stream)
                header = next(rows, None)
                if header is None:
                    raise InputError(path, "empty file; expected a header", "line 1")
                header = [name.strip() for name in header]
                missing = [name for name in CSV_COLUMNS if name not in header]
                if missing:
                    msg = (
                        f"missing column(s) {', '.join(missing)}; "
                        f"expected the header {','.join(CSV_COLUMNS)}"
                    )
                    raise InputError(path, msg, "line 1")
                index = {name: header.index(name) for name in CSV_COLUMNS}
                # line_num is the last line read; a quoted field can span lines.
                first_line = rows.line_num + 1
                for row in rows:
                    line, first_line = first_line, rows.line_num + 1
                    if not row:
                        continue
                    record = f"line {line}"
                    yield _row(row, index, len(header), recording, record)
        except UnicodeDecodeError as err:
            raise InputError(path, f"not UTF-8 text: {err}") from err
        except csv.Error as err:
            raise InputError(path, f"malformed CSV: {err}") from err


def _row(
    row: list[str], index: dict[str, int], width: int, recording: Recording, record: str
) -> Record:
    path = recording.path
    if len(row) != width:
        return Rejected(path, record, f"expected {width} fields, got {len(row)}")
    times: dict[str, int] = {}
    for column in ("start", "end"):
        try:
            times[column] = seconds_to_ns(row[index[column]])
        except ValueError as err:
            return Rejected(path, record, f"column {column}: {err}")
    obs = Observation(
        demo_id=row[index["demo_id"]],
        hand=row[index["hand"]],
        verb=row[index["verb"]],
        object=row[index["object"]],
        start_ns=times["start"],
        end_ns=times["end"],
    )
    return Segment.read(obs, path, record, recording.name)
