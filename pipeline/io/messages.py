"""The annotation message: ``ttm_msgs/msg/ActionSegment`` and its JSON form.

The message definitions are the contracts in ``schemas/`` (ROS 2 ``.msg``, its ROS 1
twin with ``time`` fields, and the JSON Schema); this module turns them into rosbags
typestores and validates the JSON form.
"""

from __future__ import annotations

import json
from functools import cache
from typing import TYPE_CHECKING, Any, Final

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from pipeline.defaults import DEFAULT_TOPIC
from pipeline.io.contracts import schema_error, schemas_dir
from pipeline.model.actions import Observation
from pipeline.model.timebase import NS_PER_S, format_seconds

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = [
    "ACTION_SEGMENT",
    "DEFAULT_TOPIC",
    "NS_PER_S",
    "STRING",
    "format_seconds",
    "ns_from_time",
    "observation_from_json",
    "observation_to_json",
    "ros1_typestore",
    "ros2_typestore",
    "time_from_ns",
]

ACTION_SEGMENT: Final = "ttm_msgs/msg/ActionSegment"
STRING: Final = "std_msgs/msg/String"


def time_from_ns(ns: int) -> tuple[int, int]:
    """Split nanoseconds into (sec, nsec) with 0 <= nsec < 1e9, as ROS times do.

    >>> time_from_ns(1_500_000_000)
    (1, 500000000)
    >>> time_from_ns(-1)
    (-1, 999999999)
    """
    return divmod(ns, NS_PER_S)


def ns_from_time(sec: int, nsec: int) -> int:
    """Join (sec, nsec) into nanoseconds.

    >>> ns_from_time(1, 500000000)
    1500000000
    """
    return sec * NS_PER_S + nsec


def _msg_text(*parts: str) -> str:
    return (schemas_dir().joinpath(*parts)).read_text(encoding="utf-8")


@cache
def ros2_typestore() -> Typestore:
    """Return a ROS 2 typestore that knows ActionSegment and std_msgs/String."""
    store = get_typestore(Stores.LATEST)
    store.register(
        get_types_from_msg(_msg_text("ttm_msgs", "msg", "ActionSegment.msg"), ACTION_SEGMENT)
    )
    return store


@cache
def ros1_typestore() -> Typestore:
    """Return a ROS 1 typestore that knows the ROS 1 twin of ActionSegment."""
    store = get_typestore(Stores.ROS1_NOETIC)
    text = _msg_text("ros1", "ttm_msgs", "msg", "ActionSegment.msg")
    store.register(get_types_from_msg(text, ACTION_SEGMENT))
    return store


def observation_from_json(text: str | bytes) -> Observation:
    """Parse and validate the JSON form of an ActionSegment.

    Raises:
        ValueError: The text is not JSON, or does not match
            ``schemas/action_segment.schema.json``; the message says where.
    """
    try:
        doc: Any = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        msg = f"not JSON: {err}"
        raise ValueError(msg) from err
    error = schema_error(doc, "action_segment.schema.json")
    if error is not None:
        where = "/".join(str(p) for p in error.absolute_path) or "message"
        msg = f"does not match the ActionSegment JSON schema at {where}: {error.message}"
        raise ValueError(msg)
    return Observation(
        demo_id=doc["demo_id"],
        hand=doc["hand"],
        verb=doc["verb"],
        object=doc["object"],
        # JSON Schema counts 1.0 as an integer; int() keeps the times exact integers.
        start_ns=ns_from_time(int(doc["start"]["sec"]), int(doc["start"]["nsec"])),
        end_ns=ns_from_time(int(doc["end"]["sec"]), int(doc["end"]["nsec"])),
    )


def observation_to_json(obs: Observation) -> str:
    """Return the JSON form of an ActionSegment (keys in schema order, compact)."""
    start_sec, start_nsec = time_from_ns(obs.start_ns)
    end_sec, end_nsec = time_from_ns(obs.end_ns)
    return json.dumps(
        {
            "demo_id": obs.demo_id,
            "hand": obs.hand,
            "verb": obs.verb,
            "object": obs.object,
            "start": {"sec": start_sec, "nsec": start_nsec},
            "end": {"sec": end_sec, "nsec": end_nsec},
        },
        separators=(",", ":"),
    )
