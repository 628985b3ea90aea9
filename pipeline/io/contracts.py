"""Where the contracts of ``schemas/`` are found, and loading them.

The contracts live at the top of the repository so that other tools can read them. An
installed wheel carries a copy in ``pipeline/_schemas``; an editable install or a source
checkout reads the repository's own folder.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import fastjsonschema

if TYPE_CHECKING:
    from jsonschema import Draft202012Validator
    from jsonschema.exceptions import ValidationError

__all__ = [
    "json_artefact_kinds",
    "kind_with_article",
    "load_json_contract",
    "schema_error",
    "schemas_dir",
]

# Kinds of artefact that are written otherwise in text.
_NAMES: Final = {"apkm": "APKM", "apkm_samples": "APKM samples"}


@cache
def schemas_dir() -> Path:
    """Return the folder that holds the contracts (``schemas/``)."""
    here = Path(__file__).resolve().parent.parent
    packaged = here / "_schemas"
    return packaged if packaged.is_dir() else here.parent / "schemas"


@cache
def load_json_contract(name: str) -> dict[str, Any]:
    """Return the parsed JSON contract ``schemas/<name>``."""
    with (schemas_dir() / name).open(encoding="utf-8") as stream:
        data: dict[str, Any] = json.load(stream)
    return data


@cache
def json_artefact_kinds() -> frozenset[str]:
    """The kinds of JSON artefact ttm-pipe writes: the names of its contracts' schema tags.

    Each such contract fixes the artefact's ``"schema"`` to ``"<kind>/<version>"``.

    >>> {"apkm", "constraints", "evaluation", "plan", "truth"} <= json_artefact_kinds()
    True
    """
    kinds = set()
    for path in schemas_dir().glob("*.schema.json"):
        tag = load_json_contract(path.name).get("properties", {}).get("schema", {}).get("const")
        if isinstance(tag, str):
            kinds.add(tag.split("/", 1)[0])
    return frozenset(kinds)


def kind_with_article(kind: str, noun: str) -> str:
    """What an artefact of ``kind`` (its schema tag's name) is called in a message.

    >>> kind_with_article("apkm", "file"), kind_with_article("constraints", "file")
    ('an APKM file', 'a constraints file')
    >>> kind_with_article("evaluation", "file"), kind_with_article("keypoint", "table")
    ('an evaluation file', 'a keypoint table')
    """
    name = _NAMES.get(kind, kind)
    return f"{'an' if name[:1].lower() in set('aeiou') else 'a'} {name} {noun}"


@cache
def _check(name: str) -> Callable[[Any], Any]:
    return fastjsonschema.compile(load_json_contract(name))


@cache
def _validator(name: str) -> Draft202012Validator:
    # Only a document that breaks its contract needs jsonschema: its import (0.1 s)
    # would otherwise land on every command that reads or writes a JSON artefact.
    from jsonschema import Draft202012Validator  # noqa: PLC0415

    return Draft202012Validator(load_json_contract(name))


def schema_error(doc: Any, name: str) -> ValidationError | None:  # noqa: ANN401 - any JSON value
    """The error that best explains why ``doc`` breaks contract ``name``; None if it holds.

    Two libraries, each for what it does best: fastjsonschema compiles the schema to
    Python and says *whether* a document holds, 5 to 20 times as fast as jsonschema's
    walk (a 43-action apkm.json: 1.1 s against 0.05 s), so a valid document, the usual
    case, pays only that; jsonschema's ``best_match`` then says *why* one does not,
    naming the key at fault. ``tests/fuzz/test_fuzz_artefacts.py`` holds the two to the same
    verdicts on every contract.
    """
    try:
        _check(name)(doc)
    except fastjsonschema.JsonSchemaException:
        from jsonschema.exceptions import best_match  # noqa: PLC0415 - see _validator

        error: ValidationError | None = best_match(_validator(name).iter_errors(doc))
        return error
    return None
