"""Reading the Parquet tables ttm-pipe writes: a schema tag and the columns of a contract."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.errors import InputError
from pipeline.io.contracts import kind_with_article

__all__ = ["read_tagged_table"]


def read_tagged_table(  # noqa: PLR0913 - the contract's four facts, and the bytes
    path: Path,
    kind: str,
    tag: str,
    schema: pa.Schema,
    contract: str,
    *,
    data: bytes | None = None,
) -> pa.Table:
    """Read ``path`` and check it is a ``kind`` table of version ``tag`` with ``schema``.

    Every table we write records its contract's ``name/version`` under the
    ``ttm.schema`` metadata key; ``contract`` names the schema file in messages.
    ``data``, if given, is the file's content already read (and checked), parsed
    instead of reading ``path`` again.

    Raises:
        InputError: The file is missing, not Parquet, of another tag or other columns.
    """
    if data is None and not path.is_file():
        raise InputError(path, "no such file")
    table = _read_parquet(path, data)
    metadata = table.schema.metadata or {}
    found = metadata.get(b"ttm.schema", b"").decode(errors="replace")
    if found != tag:
        what = kind_with_article(kind, "table")
        msg = f"not {what} of version {tag} (found {found or 'no tag'!r})"
        raise InputError(path, msg)
    if not table.schema.remove_metadata().equals(schema):
        msg = f"columns do not match {contract}: {table.schema.remove_metadata()}"
        raise InputError(path, msg)
    return table


def _read_parquet(path: Path, data: bytes | None) -> pa.Table:
    """The table in ``path`` (or in ``data``, its bytes), read as one file.

    ``pq.ParquetFile`` rather than ``pq.read_table``: the latter goes through
    ``pyarrow.dataset``, which imports pandas (a third of a second, 45 MiB) for a
    command such as ``fit`` that has no other use for it. A file it cannot read is
    tried with ``pq.read_table`` too, so that the message stays that reader's (it names
    the file), and a file only ``pq.read_table`` can read is still read.

    Raises:
        InputError: Neither can read it.
    """
    try:
        with pq.ParquetFile(path if data is None else pa.BufferReader(data)) as file:
            return file.read()
    except (pa.ArrowException, OSError):
        pass
    try:
        return pq.read_table(path if data is None else pa.BufferReader(data))
    except (pa.ArrowException, OSError) as err:
        raise InputError(path, f"not a readable Parquet file: {err}") from err
