"""Time units: nanoseconds as in ROS and MCAP, seconds in the model, frames in labels."""

from __future__ import annotations

from fractions import Fraction
from typing import Final

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "FRAME_RATES",
    "NS_DECIMALS",
    "NS_PER_S",
    "format_seconds",
    "frame_to_ns",
    "label_resolution",
]

NS_PER_S: Final = 1_000_000_000
NS_DECIMALS: Final = 9  # decimals of a second in a nanosecond


def format_seconds(ns: int) -> str:
    """Return nanoseconds as an exact decimal number of seconds.

    >>> format_seconds(1_500_000_000)
    '1.500000000'
    >>> format_seconds(-1)
    '-0.000000001'
    """
    sign = "-" if ns < 0 else ""
    sec, nsec = divmod(abs(ns), NS_PER_S)
    return f"{sign}{sec}.{nsec:09d}"


FRAME_RATES: Final = (
    10,
    12,
    15,
    24000 / 1001,
    24,
    25,
    30000 / 1001,
    30,
    50,
    60000 / 1001,
    60,
    100,
    120,
)
"""Video frame rates that labels made on video lie on, slowest first."""
_ON_FRAME: Final = 1e-6  # frames: nanosecond rounding moves a boundary by 3e-8 at 60 fps


def label_resolution(times_ns: NDArray[np.int64]) -> float:
    """Return the frame period (s) of the slowest video rate all ``times_ns`` lie on, or 0.

    ``times_ns`` are label times from a common origin on the frame grid (such as each
    demonstration's first frame). Labels made on video lie on its frames; recorded
    timestamps lie on no grid, and give 0.

    >>> label_resolution(np.array([frame_to_ns(k, 30) for k in (0, 7, 31, 200)]))
    0.03333333333333333
    >>> label_resolution(np.array([0, 12_345_678, 1_000_000_001]))
    0.0
    """
    times = np.asarray(times_ns, dtype=np.float64) / NS_PER_S
    if not len(times):
        return 0.0
    for fps in FRAME_RATES:
        frames = times * fps
        if np.all(np.abs(frames - np.round(frames)) <= _ON_FRAME):
            return 1.0 / fps
    return 0.0


def frame_to_ns(frame: int, fps: float) -> int:
    """Return the time of a frame boundary in nanoseconds (half-even rounding).

    >>> frame_to_ns(45, 30)
    1500000000
    >>> frame_to_ns(1, 30)
    33333333
    """
    # The decimal text of fps is taken literally: 29.97 means 2997/100, not its float.
    return round(Fraction(frame * NS_PER_S) / Fraction(str(fps)))
