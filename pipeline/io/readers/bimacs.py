"""KIT Bimanual Actions (Bimacs) ground-truth label files.

A file is ``{"right_hand": [f0, a0, f1, a1, ..., fN], "left_hand": [...]}``: frame
boundaries at even positions, action ids at odd ones; segment i spans frames
f_i .. f_(i+1) - 1, i.e. the time interval [f_i / fps, f_(i+1) / fps). Ids 0..13 name the
dataset's verbs (:data:`BIMACS_VERBS`), ``null`` is an unknown action. The files carry no
objects and no demo id: the demo id is the file's path relative to the directory the
user named, without ``.json``.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from fractions import Fraction
from typing import Any, Final

from pipeline.errors import InputError
from pipeline.io.messages import NS_PER_S
from pipeline.io.readers.base import ReadOptions, Recording
from pipeline.io.records import Record, Rejected, Segment
from pipeline.model.actions import Observation

__all__ = ["BIMACS_HANDS", "BIMACS_VERBS", "UNKNOWN_VERB", "BimacsReader", "frame_to_ns"]

BIMACS_VERBS: Final = (
    "idle", "approach", "retreat", "lift", "place", "hold", "pour",
    "cut", "hammer", "saw", "stir", "screw", "drink", "wipe",
)  # fmt: skip
UNKNOWN_VERB: Final = "unknown"
BIMACS_HANDS: Final = {"left_hand": "left", "right_hand": "right"}


def frame_to_ns(frame: int, fps: float) -> int:
    """Return the time of a frame boundary in nanoseconds (half-even rounding).

    >>> frame_to_ns(45, 30)
    1500000000
    >>> frame_to_ns(1, 30)
    33333333
    """
    # The decimal text of fps is taken literally: 29.97 means 2997/100, not its float.
    return round(Fraction(frame * NS_PER_S) / Fraction(str(fps)))


class BimacsReader:
    """Reads one KIT Bimanual Actions ground-truth JSON file."""

    name = "bimacs"

    def read(self, recording: Recording, options: ReadOptions) -> Iterator[Record]:
        """Yield one segment per labelled interval of each hand."""
        path = recording.path
        try:
            doc: Any = json.loads(path.read_bytes())
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise InputError(path, f"not JSON: {err}") from err
        if not isinstance(doc, dict) or not set(BIMACS_HANDS) <= doc.keys():
            msg = "not a KIT Bimanual Actions label file: expected keys left_hand, right_hand"
            raise InputError(path, msg)
        for key in BIMACS_HANDS:
            yield from _hand(doc[key], key, recording, options.fps)


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _hand(
    labels: Any,  # noqa: ANN401 - parsed JSON, checked here
    key: str,
    recording: Recording,
    fps: float,
) -> Iterator[Record]:
    path, hand = recording.path, BIMACS_HANDS[key]
    demo_id = path.relative_to(recording.root).with_suffix("").as_posix()
    if not isinstance(labels, list) or len(labels) % 2 != 1:
        msg = "expected a list [f0, a0, f1, ..., fN] of odd length"
        raise InputError(path, msg, key)
    for pos in range(1, len(labels), 2):
        record = f"{key}[{pos}]"
        first, action, last = labels[pos - 1], labels[pos], labels[pos + 1]
        bad = [f for f in (first, last) if not _is_int(f) or f < 0]
        if bad:
            yield Rejected(path, record, f"frame boundary {bad[0]!r} is not a frame number")
            continue
        if action is None:
            verb = UNKNOWN_VERB
        elif _is_int(action) and 0 <= action < len(BIMACS_VERBS):
            verb = BIMACS_VERBS[action]
        else:
            reason = f"action id {action!r} is not null or 0..{len(BIMACS_VERBS) - 1}"
            yield Rejected(path, record, reason)
            continue
        obs = Observation(demo_id, hand, verb, "", frame_to_ns(first, fps), frame_to_ns(last, fps))
        yield Segment.read(obs, path, record, recording.name)
