"""Actions and hands: the vocabulary of a demonstration (docs/design.md, "Data model").

An action is a (verb, object) pair; a demonstration holds one sequence of action
observations per hand.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, Literal

__all__ = ["HANDS", "Hand", "Observation", "action_id"]

Hand = Literal["left", "right"]
HANDS: Final[tuple[Hand, ...]] = ("left", "right")


def action_id(verb: str, obj: str) -> str:
    """Return the id of the action (verb, object): ``verb`` or ``verb object``.

    >>> action_id("hold", "cup")
    'hold cup'
    >>> action_id("retreat", "")
    'retreat'
    """
    return f"{verb} {obj}" if obj else verb


@dataclass(frozen=True, slots=True)
class Observation:
    """One labelled action of one hand in one demonstration, times in nanoseconds.

    The fields are kept as recorded; whether they form a valid demonstration (a known
    hand, ``end_ns > start_ns``, no overlap within a hand) is checked where the keypoint
    table is built, so that every input format reports a violation the same way.
    """

    demo_id: str
    hand: str
    verb: str
    object: str
    start_ns: int
    end_ns: int

    @property
    def action(self) -> str:
        """The action id, see :func:`action_id`."""
        return action_id(self.verb, self.object)
