"""Time units: nanoseconds as in ROS and MCAP, seconds in the model, frames in labels."""

from __future__ import annotations

from fractions import Fraction
from typing import Final

__all__ = ["NS_PER_S", "frame_to_ns"]

NS_PER_S: Final = 1_000_000_000


def frame_to_ns(frame: int, fps: float) -> int:
    """Return the time of a frame boundary in nanoseconds (half-even rounding).

    >>> frame_to_ns(45, 30)
    1500000000
    >>> frame_to_ns(1, 30)
    33333333
    """
    # The decimal text of fps is taken literally: 29.97 means 2997/100, not its float.
    return round(Fraction(frame * NS_PER_S) / Fraction(str(fps)))
