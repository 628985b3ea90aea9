"""The limits of every stage, in one place: inputs beyond them are refused up front.

Each limit keeps a run within the memory of an ordinary workstation (a few GB) and
stops a corrupted or hostile input before it costs that memory: a stage checks its
limits before the work they bound and refuses with an :class:`~pipeline.errors.InputError`
or :class:`~pipeline.errors.UsageError` that names the file, the limit and the value.
The README ("Limits") lists them.

The figures are far above the bundled benchmarks and the paper's datasets (tens of
actions, hundreds of demonstrations) and above the 10,000-demonstration run of
``make bench``; raise one here if a real dataset needs it.
"""

from __future__ import annotations

from typing import Final

__all__ = [
    "MAX_ACTIONS",
    "MAX_EVALUATE_SCENARIOS",
    "MAX_FILE_BYTES",
    "MAX_FPS",
    "MAX_MESSAGE_BYTES",
    "MAX_MODEL_SECONDS",
    "MAX_OBSERVATIONS",
    "MAX_PLAN_ACTIONS",
    "MAX_SAMPLES_FILE_BYTES",
    "MAX_SAMPLES_PER_PAIR",
    "MAX_SPEC_SECONDS",
    "MAX_SYNTH_DEMOS",
    "MAX_TOTAL_SAMPLES",
]

MAX_FILE_BYTES: Final = 1 << 30
"""Bytes of a file read whole into memory: CSV and KIT label files, JSON artefacts
(apkm.json, constraints.json, truth.json, plan.json) and task specs. Recordings (bags,
MCAP) are streamed and have no size limit; their annotation messages have one."""

MAX_MESSAGE_BYTES: Final = 1 << 20
"""Bytes of one annotation message in a recording (an ActionSegment is about 100)."""

MAX_OBSERVATIONS: Final = 10_000_000
"""Action observations in one keypoint table (about 1 GB in memory)."""

MAX_ACTIONS: Final = 1_000
"""Distinct actions a fit pairs (half a million pairs)."""

MAX_SAMPLES_PER_PAIR: Final = 5_000_000
"""Observation pairs of one action pair, over all demonstrations: each gives four
keypoint differences, 32 bytes."""

MAX_TOTAL_SAMPLES: Final = 50_000_000
"""Observation pairs of all action pairs together (1.6 GB of keypoint differences)."""

MAX_SAMPLES_FILE_BYTES: Final = 1 << 31
"""Bytes of an APKM's samples file (``apkm.samples.parquet``), read whole to check its
SHA-256: :data:`MAX_TOTAL_SAMPLES` rows of four float64 differences and two pair ids."""

MAX_PLAN_ACTIONS: Final = 300
"""Actions in one plan: the plan checks every pair of them for a forced overlap."""

MAX_SYNTH_DEMOS: Final = 1_000_000
"""Demonstrations ``ttm-pipe synth`` writes in one run."""

MAX_EVALUATE_SCENARIOS: Final = 100_000
"""Learning scenarios of one evaluation."""

MAX_MODEL_SECONDS: Final = 2**64 / 1e9
"""Largest time (s) in ``apkm.json`` or ``constraints.json`` (a keypoint difference,
duration, mean or std): keypoints are int64 nanoseconds, so their differences span at
most 2^64 ns (1.8e10 s). A larger number is corruption, and would overflow the
planner's sums."""

MAX_SPEC_SECONDS: Final = 1e6
"""Largest time (s) a task spec may give (a mean, std, gap or noise): eleven days.
The planner's LPs set such times against the label noise and the frame grid; at 1e18 s
HiGHS cannot tell them apart and fails."""

MAX_FPS: Final = 1e9
"""Largest frame rate (KIT labels, task specs): one frame per nanosecond, the
resolution of every time in the pipeline."""
