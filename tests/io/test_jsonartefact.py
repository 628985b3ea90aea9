"""JSON artefacts are validated by a skeleton of their long number lists: same verdicts.

A large ``apkm.json`` holds millions of samples; the schema sees each long list of
numbers as its extremes per type (see ``_skeleton``). The property: for any list and
any of the constraints our contracts put on number lists, the skeleton is valid exactly
when the whole list is.
"""

from __future__ import annotations

from typing import Any

from hypothesis import given
from hypothesis import strategies as st
from jsonschema import Draft202012Validator

from pipeline.io.jsonartefact import _skeleton

numbers = st.one_of(
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
)


@st.composite
def schemas(draw: st.DrawFn) -> dict[str, Any]:
    items: dict[str, Any] = {"type": draw(st.sampled_from(["number", "integer"]))}
    for key in ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum"):
        if draw(st.booleans()):
            items[key] = draw(st.integers(-5, 5))
    schema: dict[str, Any] = {"type": "array", "items": items}
    for key in ("minItems", "maxItems"):
        if draw(st.booleans()):
            schema[key] = draw(st.integers(0, 30))
    return schema


@given(st.lists(numbers, max_size=60), schemas())
def test_the_skeleton_of_a_number_list_is_valid_exactly_when_the_list_is(
    values: list[Any], schema: dict[str, Any]
) -> None:
    validator = Draft202012Validator(schema)
    assert validator.is_valid(_skeleton(values)) == validator.is_valid(values)


@given(st.dictionaries(st.text(max_size=3), st.lists(numbers, max_size=40), max_size=4))
def test_the_skeleton_keeps_every_key_and_every_short_list(doc: dict[str, list[Any]]) -> None:
    skeleton = _skeleton(doc)
    assert skeleton.keys() == doc.keys()
    for key, values in doc.items():
        if len(values) <= 16:  # the bulk threshold
            assert skeleton[key] == values  # the same float objects: NaN compares equal
