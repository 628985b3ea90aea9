"""The contracts of the Parquet tables ttm-pipe writes: each one's Arrow schema and tag.

A table's contract (``schemas/keypoints.schema.json``, ``apkm_samples.schema.json``,
``evaluation_table.schema.json``) lists its columns with their Arrow types, none of them
nullable, and names its kind and version: ``<name>/<version>`` is the tag every such
table records under the ``ttm.schema`` metadata key, which
:func:`~pipeline.io.tables.read_tagged_table` checks.
"""

from __future__ import annotations

from functools import cache
from typing import Final

import pyarrow as pa

from pipeline.io.contracts import load_json_contract

__all__ = ["table_schema", "table_tag"]

_ARROW_TYPES: Final = {
    "string": pa.string(),
    "int32": pa.int32(),
    "int64": pa.int64(),
    "float64": pa.float64(),
    "bool": pa.bool_(),
    "dictionary<int32, string>": pa.dictionary(pa.int32(), pa.string()),
}


def table_tag(contract: str) -> str:
    """The tag of the tables of ``contract``, ``<name>/<version>``.

    >>> table_tag("keypoints.schema.json")
    'keypoints/1'
    """
    loaded = load_json_contract(contract)
    return f"{loaded['name']}/{loaded['version']}"


@cache
def table_schema(contract: str) -> pa.Schema:
    """The Arrow schema of the tables of ``contract`` (no metadata; no column is nullable).

    >>> table_schema("apkm_samples.schema.json").names
    ['a1', 'a2', 'ss', 'se', 'es', 'ee']
    """
    return pa.schema(
        [
            pa.field(col["name"], _ARROW_TYPES[col["type"]], nullable=False)
            for col in load_json_contract(contract)["columns"]
        ]
    )
