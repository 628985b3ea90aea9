"""The JSON form of ActionSegment and the ROS time split."""

from __future__ import annotations

import json
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from pipeline.io.messages import (
    ns_from_time,
    observation_from_json,
    observation_to_json,
    time_from_ns,
)
from pipeline.model.actions import Observation

S = 1_000_000_000
INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1
# Times a builtin_interfaces/Time (int32 sec, 0 <= nanosec < 1e9) can hold.
ros_ns = st.integers(INT32_MIN * S, INT32_MAX * S + S - 1)
int64 = st.integers(-(2**63), 2**63 - 1)


def valid() -> dict[str, Any]:
    return {
        "demo_id": "demo_01",
        "hand": "left",
        "verb": "hold",
        "object": "cup",
        "start": {"sec": 1_700_000_000, "nsec": 7},
        "end": {"sec": 1_700_000_004, "nsec": 500_000_007},
    }


def test_json_form_holds_sec_and_nsec_of_each_time() -> None:
    obs = Observation("d", "right", "pour", "", -1, 1_500_000_000)

    assert json.loads(observation_to_json(obs)) == {
        "demo_id": "d",
        "hand": "right",
        "verb": "pour",
        "object": "",
        "start": {"sec": -1, "nsec": 999_999_999},
        "end": {"sec": 1, "nsec": 500_000_000},
    }


def test_json_form_is_parsed_into_nanoseconds() -> None:
    obs = observation_from_json(json.dumps(valid()).encode())

    assert obs == Observation(
        "demo_01", "left", "hold", "cup", 1_700_000_000_000_000_007, 1_700_000_004_500_000_007
    )


observations = st.builds(
    Observation,
    demo_id=st.text(),
    hand=st.sampled_from(["left", "right"]),
    verb=st.text(min_size=1),
    object=st.text(),
    start_ns=ros_ns,
    end_ns=ros_ns,
)


@given(observations)
def test_observation_survives_its_json_form(obs: Observation) -> None:
    back = observation_from_json(observation_to_json(obs))

    assert back == obs
    assert type(back.start_ns) is int
    assert type(back.end_ns) is int


def test_integral_json_numbers_give_exact_integer_nanoseconds() -> None:
    # JSON Schema counts 1700000000.0 as an integer; as a float it would lose the 7 ns.
    text = json.dumps(valid()).replace("1700000000,", "1700000000.0,")
    assert "1700000000.0" in text

    obs = observation_from_json(text)

    assert obs.start_ns == 1_700_000_000_000_000_007
    assert type(obs.start_ns) is int


def _without(key: str) -> dict[str, Any]:
    doc = valid()
    del doc[key]
    return doc


def _with(path: str, value: object) -> dict[str, Any]:
    doc = valid()
    *parents, last = path.split("/")
    node = doc
    for part in parents:
        node = node[part]
    node[last] = value
    return doc


# case -> (document, text the error must contain: the field and where it is)
INVALID: dict[str, tuple[object, str]] = {
    "missing-verb": (_without("verb"), "'verb' is a required property"),
    "missing-start": (_without("start"), "'start' is a required property"),
    "missing-nsec": (_with("end", {"sec": 1}), "at end: 'nsec' is a required property"),
    "demo-id-not-string": (_with("demo_id", 5), "at demo_id:"),
    "object-null": (_with("object", None), "at object:"),
    "sec-not-integer": (_with("start/sec", 1.5), "at start/sec:"),
    "sec-as-string": (_with("start/sec", "1"), "at start/sec:"),
    "nsec-boolean": (_with("start/nsec", value=True), "at start/nsec:"),
    "unknown-hand": (_with("hand", "both"), "at hand:"),
    "empty-verb": (_with("verb", ""), "at verb:"),
    "nsec-too-large": (_with("end/nsec", 1_000_000_000), "at end/nsec:"),
    "nsec-negative": (_with("start/nsec", -1), "at start/nsec:"),
    "sec-beyond-int32": (_with("end/sec", 2**31), "at end/sec:"),
    "extra-key": ({**valid(), "confidence": 0.9}, "'confidence' was unexpected"),
    "extra-key-in-time": (_with("start/usec", 3), "'usec' was unexpected"),
    "not-an-object": ([valid()], "at message:"),
}


@pytest.mark.parametrize("case", sorted(INVALID))
def test_json_not_matching_the_schema_raises_value_error_naming_the_field(case: str) -> None:
    doc, expected = INVALID[case]

    with pytest.raises(ValueError, match="does not match the ActionSegment JSON schema") as info:
        observation_from_json(json.dumps(doc))

    assert expected in str(info.value)


@pytest.mark.parametrize(
    "text", [b"", b"{", b"demo_id,hand", b"\xff\xfe{}", '{"demo_id": "d",}'], ids=repr
)
def test_text_that_is_not_json_raises_value_error(text: str | bytes) -> None:
    with pytest.raises(ValueError, match="not JSON"):
        observation_from_json(text)


def test_time_split_examples() -> None:
    assert time_from_ns(0) == (0, 0)
    assert time_from_ns(1_500_000_000) == (1, 500_000_000)
    assert time_from_ns(-1) == (-1, 999_999_999)
    assert time_from_ns(-1_000_000_000) == (-1, 0)
    assert time_from_ns(-1_500_000_000) == (-2, 500_000_000)
    assert ns_from_time(-2, 500_000_000) == -1_500_000_000


@given(int64)
def test_time_split_is_inverted_by_join(ns: int) -> None:
    sec, nsec = time_from_ns(ns)

    assert 0 <= nsec < S
    assert ns_from_time(sec, nsec) == ns


@given(st.integers(INT32_MIN, INT32_MAX), st.integers(0, S - 1))
def test_time_join_is_inverted_by_split(sec: int, nsec: int) -> None:
    assert time_from_ns(ns_from_time(sec, nsec)) == (sec, nsec)
