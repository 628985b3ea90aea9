"""JSON artefacts (apkm.json, constraints.json, truth.json): validated both ways.

Every JSON artefact has a JSON Schema in ``schemas/`` and a ``"schema": "<name>/<version>"``
tag. Reading checks the tag first (a clear "wrong version" beats a list of schema
errors), then the schema on every value, and names the key at fault; writing validates
too (a failure there is a bug) and goes through a temporary file. Keys are written in a
fixed order and floats by ``repr``, so the same artefact always gives the same bytes.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Iterable
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

from pipeline.errors import InputError
from pipeline.io.atomic import atomic_output
from pipeline.io.contracts import (
    json_artefact_kinds,
    kind_with_article,
    schema_error,
)
from pipeline.io.files import read_whole

if TYPE_CHECKING:
    from jsonschema.exceptions import ValidationError

__all__ = [
    "artefact_tag",
    "artefact_tag_of",
    "check_document",
    "json_artefact_text",
    "non_finite_key",
    "plain",
    "read_json_artefact",
    "write_json_artefact",
]


_FLOAT_MAX: Final = sys.float_info.max


def _schema_error(doc: Any, contract: str) -> ValidationError | None:  # noqa: ANN401 - any JSON value
    return schema_error(doc, contract)


def non_finite_key(value: Any, where: str = "") -> str | None:  # noqa: ANN401 - any JSON value
    """The key of the first number in ``value`` that no float holds finitely, else None.

    Python's json reads NaN, Infinity and 1e999 (as inf), which RFC 8259 has not, TOML
    has nan and inf, and JSON Schema's ``minimum`` lets NaN through; an int beyond
    1.8e308 overflows a float.

    >>> non_finite_key({"a": [1.0, {"b": float("nan")}]})
    'a/1/b'
    >>> non_finite_key({"a": 10**400}), non_finite_key({"a": [0.5]}) is None
    ('a', True)
    """
    if isinstance(value, dict):
        items: Iterable[tuple[Any, Any]] = value.items()
    elif isinstance(value, list):
        items = enumerate(value)
    elif isinstance(value, float):
        return None if math.isfinite(value) else where
    elif isinstance(value, int) and not isinstance(value, bool):
        return None if abs(value) <= _FLOAT_MAX else where
    else:
        return None
    for key, item in items:
        if (found := non_finite_key(item, f"{where}/{key}" if where else str(key))) is not None:
            return found
    return None


def artefact_tag_of(doc: object) -> str | None:
    """The schema tag of a parsed JSON document that is one of ttm-pipe's artefacts.

    That is a top-level object whose ``"schema"`` names a kind ttm-pipe writes
    (``"truth/1"``; any version, a newer ttm-pipe's too); else ``None``.

    >>> artefact_tag_of({"schema": "truth/1"}), artefact_tag_of({"schema": "other/1"})
    ('truth/1', None)
    """
    tag = doc.get("schema") if isinstance(doc, dict) else None
    if isinstance(tag, str) and tag.partition("/")[0] in json_artefact_kinds():
        return tag
    return None


def artefact_tag(path: Path) -> str | None:
    """The schema tag of ``path`` if it is a JSON artefact of ttm-pipe, else ``None``.

    A file that cannot be read or parsed is not recognised as one (``None``): whoever
    reads it next reports why.
    """
    try:
        return artefact_tag_of(json.loads(read_whole(path)))
    # ValueError: not JSON (or an integer beyond Python's digit limit); RecursionError:
    # nested deeper than the parser goes.
    except (InputError, ValueError, RecursionError):
        return None


def _older(found: object, tag: str) -> bool:
    """Whether ``found`` is the tag of an earlier version of ``tag``'s kind.

    >>> _older("apkm/1", "apkm/2"), _older("apkm/3", "apkm/2"), _older("truth/1", "apkm/2")
    (True, False, False)
    """
    if not isinstance(found, str):
        return False
    kind, _, version = found.partition("/")
    ours, _, current = tag.partition("/")
    return kind == ours and version.isdigit() and current.isdigit() and int(version) < int(current)


def read_json_artefact(
    path: Path, contract: str, tag: str, *, remedy: str = "write it again with this one"
) -> dict[str, Any]:
    """Read ``path`` and check it against ``schemas/<contract>`` and its ``tag``.

    A file of an earlier version of the same kind is named as such, with ``remedy``
    (what to run to make it anew).

    Raises:
        InputError: Missing, not JSON, of another kind or version, or not matching the
            schema (the record names the key at fault).
    """
    data = read_whole(path)
    try:
        doc: Any = json.loads(data)
    # ValueError: also an integer of more than 4300 digits (Python's limit), which is no
    # JSONDecodeError.
    except ValueError as err:
        kind = tag.split("/", 1)[0]
        raise InputError(path, f"not a JSON file ({kind}.json expected): {err}") from err
    found = doc.get("schema") if isinstance(doc, dict) else None
    if found != tag:
        kind = tag.split("/", maxsplit=1)[0]
        if _older(found, tag):
            msg = f"written by an older ttm-pipe ({found}; this one reads {tag}); {remedy}"
        else:
            what = kind_with_article(kind, "file")
            msg = f"not {what} of version {tag} (its schema tag is {found!r})"
        raise InputError(path, msg, "schema")
    check_document(doc, path, contract)
    result: dict[str, Any] = doc
    return result


def check_document(doc: Any, path: Path, contract: str, schema: str | None = None) -> None:  # noqa: ANN401 - any parsed document
    """Raise unless ``doc`` (read from ``path``) holds to ``schemas/<contract>``, all finite.

    Raises:
        InputError: A number is NaN, infinite or beyond the float range
            (:func:`non_finite_key`), or ``doc`` breaks the schema: the record names
            the key at fault, the message the schema, as ``schema`` (default: its file).
    """
    if (bad := non_finite_key(doc)) is not None:
        msg = "holds a number that is NaN, infinite or beyond the float range"
        raise InputError(path, msg, bad or "top level")
    error = _schema_error(doc, contract)
    if error is not None:
        where = "/".join(str(p) for p in error.absolute_path) or "top level"
        raise InputError(path, f"does not match {schema or contract}: {error.message}", where)


def json_artefact_text(doc: dict[str, Any], contract: str) -> str:
    """``doc`` as the text of its file, once validated against ``schemas/<contract>``.

    Raises:
        ValueError: ``doc`` breaks the schema (a bug of the caller).
    """
    error = _schema_error(doc, contract)
    if error is not None:
        where = "/".join(str(p) for p in error.absolute_path) or "top level"
        msg = f"artefact breaks {contract} at {where}: {error.message}"
        raise ValueError(msg)
    return json.dumps(doc, indent=1, allow_nan=False) + "\n"


def write_json_artefact(doc: dict[str, Any], path: Path, contract: str) -> None:
    """Validate ``doc`` against ``schemas/<contract>`` and write it atomically.

    Raises:
        ValueError: ``doc`` breaks the schema (a bug of the caller).
        OutputError: The file cannot be written.
    """
    text = json_artefact_text(doc, contract)
    with atomic_output(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def plain(value: Any) -> Any:  # noqa: ANN401 - parameters are free-form JSON
    """Return ``value`` with dataclasses (at any depth of dicts) turned into dicts."""
    if is_dataclass(value) and not isinstance(value, type):
        return asdict(value)
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    return value
