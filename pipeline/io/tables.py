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
    try:
        table = pq.read_table(path if data is None else pa.BufferReader(data))
    except (pa.ArrowException, OSError) as err:
        raise InputError(path, f"not a readable Parquet file: {err}") from err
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
