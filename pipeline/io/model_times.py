"""Times in the model files (``apkm.json``, its samples, ``constraints.json``).

Every time such a file holds is held to :data:`~pipeline.limits.MAX_MODEL_SECONDS` when
it is read (:func:`check_seconds`), and both ``apkm.json`` and ``constraints.json``
record each action's duration statistics in the same form (:func:`duration_document`,
:func:`read_durations`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import InputError
from pipeline.limits import MAX_MODEL_SECONDS
from pipeline.model.apkm import DurationStats

__all__ = ["check_seconds", "duration_document", "read_durations"]


def duration_document(d: DurationStats) -> dict[str, Any]:
    """The JSON form of one action's statistics (``apkm.json`` and ``constraints.json``).

    ``start`` and ``hands`` are left out when unknown (a model fitted before they were
    recorded), so that such a model is written back as it was read.
    """
    doc: dict[str, Any] = {"n": d.n, "mean": d.mean, "std": d.std, "min": d.min, "max": d.max}
    if d.start is not None:
        doc["start"] = d.start
    if d.hands:
        doc["hands"] = dict(sorted(d.hands.items()))
    return doc


def check_seconds(path: Path, where: str, values: Any) -> None:  # noqa: ANN401 - numbers or arrays
    """Raise unless every number of ``values`` (seconds) lies within +-:data:`MAX_MODEL_SECONDS`.

    Raises:
        InputError: One does not; the record is ``where``.
    """
    largest = float(np.max(np.abs(np.asarray(values, dtype=np.float64)), initial=0.0))
    if largest > MAX_MODEL_SECONDS:
        msg = f"{largest:g} s is beyond any time of a keypoint table ({MAX_MODEL_SECONDS:.3g} s)"
        raise InputError(path, msg, where)


def read_durations(doc: dict[str, Any], path: Path) -> dict[str, DurationStats]:
    """The statistics of a (schema-checked) ``durations`` object of the file ``path``.

    Raises:
        InputError: A time is beyond :data:`MAX_MODEL_SECONDS`, or ``min`` exceeds ``max``.
    """
    for action, d in doc.items():
        check_seconds(path, f"durations/{action}", [d[k] for k in ("mean", "std", "min", "max")])
        if d["min"] > d["max"]:  # the planner would report it as an infeasible request
            msg = f"least duration {d['min']} s exceeds the greatest, {d['max']} s"
            raise InputError(path, msg, f"durations/{action}")
    return {a: DurationStats(**d) for a, d in doc.items()}
