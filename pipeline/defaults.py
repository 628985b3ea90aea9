"""The default of every option and the choices of every enumerated one, in one place.

Only the standard library is imported here, on purpose: ``ttm-pipe --help`` shows these
values, and a command imports its stage (numpy, pandas, scikit-learn) only when it
runs, so that ``--help``, ``--version`` and an error in the command line cost a
fraction of a second (``tests/test_startup.py`` holds this). The modules that use a
default import it from here and export it under the same name, where it belongs to a
paper concept (:data:`DEFAULT_TAU` is also ``pipeline.model.constraints.inference.DEFAULT_TAU``).
"""

from __future__ import annotations

import math
from typing import Final, Literal, get_args

__all__ = [
    "DEFAULT_DEMOS",
    "DEFAULT_EPSILON",
    "DEFAULT_FOLDS",
    "DEFAULT_GROUP_BY",
    "DEFAULT_IGNORE",
    "DEFAULT_MARGIN",
    "DEFAULT_MIN_STD",
    "DEFAULT_TARGET_MIN_STD",
    "DEFAULT_TAU",
    "DEFAULT_TOPIC",
    "METHODS",
    "Fitter",
    "Method",
    "OrderKey",
    "RecordingFormat",
]

Method = Literal["apkm", "symbolic"]
"""How the relation of an action pair is learned: fuzzy (APKM) or crisp counts."""
METHODS: Final[tuple[Method, ...]] = get_args(Method)

Fitter = Literal["sklearn", "batched"]
"""Which GMM fitter ``fit`` uses: scikit-learn in a loop (the reference) or ours."""

OrderKey = Literal["best", "observed", "id"]
"""How the planner orders a hand's actions where no constraint does. ``observed``:
subtask by subtask, the subtasks by the mean start of their actions, and within a
subtask by mean start. ``best``: every order of the subtasks that the model's subtask
precedences allow (up to ``pipeline.model.planning.orders.MAX_SUBTASK_ORDERS``), keeping the plan
that meets its targets best. ``id``: by action id."""

RecordingFormat = Literal["mcap", "mcap-json", "ros2", "ros2-mcap", "ros1", "csv", "bimacs"]
"""The recording formats ``synth`` writes."""

DEFAULT_TOPIC: Final = "/annotations/action_segments"
"""The annotation topic of ROS and MCAP recordings."""

DEFAULT_IGNORE: Final = ("idle", "unknown")
"""Labels left out of a fit: the KIT datasets' fillers between actions."""

DEFAULT_EPSILON: Final = 0.1
"""Equality margin of two time points, seconds."""

DEFAULT_TAU: Final = 0.9
"""Least degree a pair's best relation needs to become a candidate STTC, and a pair's
degree of not being ordered apart to tie a subtask. Chosen by the sweep in the README
(``make sweep``) over the clean and the noisy benchmarks together: with all
demonstrations, 0.9 gets every STTC, subtask and precedence of all 15 right with both
methods, while 0.95 sits on the edge of what label noise leaves visible (a relation seen
in 96 % of the demonstrations is missed in about a third of draws of 60)."""

DEFAULT_MIN_STD: Final = round((1 / 30) / math.sqrt(6), 4)
"""Variance floor of the GMMs as a std, seconds.

The std of the difference of two independent 30 fps frame-rounding errors, each uniform
on one frame: sqrt(2 / 12) frames. A set of identical frame-rounded values is then one
component as wide as its rounding, not a spike of zero width.
"""

DEFAULT_MARGIN: Final = 0.01
"""Seconds by which a planned strict point relation keeps clear of epsilon."""

DEFAULT_TARGET_MIN_STD: Final = 0.01
"""Least std of a planning target, seconds (one demonstration gives a std of 0)."""

DEFAULT_FOLDS: Final = 5
"""Folds of ``validate``'s cross-validation."""

DEFAULT_DEMOS: Final = 100
"""Demonstrations a learning scenario of ``evaluate`` adds, one by one."""

DEFAULT_GROUP_BY: Final = r"(?:^|/)(?P<task>task_[^/]+)/"
"""How ``batch`` finds a demonstration's task, the KIT Bimanual Actions layout:
``subject_1/task_4_k_cooking/take_0`` is task ``task_4_k_cooking``, whatever folder
above the subjects the user named."""
