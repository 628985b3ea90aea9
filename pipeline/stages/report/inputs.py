"""The inputs a report draws from, found by following the ones each file records.

:func:`load_inputs` follows the ``input`` recorded in ``constraints.json`` to
``apkm.json``, and that one's to ``keypoints.parquet``, as far as they exist: a file
that is missing leaves its pictures out, one that has changed since is drawn anyway,
and :class:`Inputs` notes both. With an APKM fitted ``--occurrences``, the keypoint
table's repeated actions are numbered as the fit numbered them.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from pipeline.errors import InputError
from pipeline.io.apkm import read_apkm
from pipeline.io.inputs import check_recorded
from pipeline.io.keypoints import read_keypoints
from pipeline.model.apkm import APKM
from pipeline.stages.observations import apply_occurrences, kept_observations, table_repeats

__all__ = ["Inputs", "load_inputs"]


@dataclass
class Inputs:
    """What the stage found by following the recorded inputs."""

    notes: list[str] = field(default_factory=list)
    rows: list[tuple[str, str, str]] = field(default_factory=list)  # kind, path, sha256
    apkm: APKM | None = None
    keypoints: pd.DataFrame | None = None
    gmms: bool = True  # the APKM's samples file can be read: its GMMs can be drawn

    def follow(self, referrer: Path, ref: Mapping[str, Any], kind: str, lost: str) -> Path | None:
        """Locate the input ``ref`` of ``referrer``; note a missing (``lost``) or changed one."""
        found = check_recorded(ref, referrer, kind)
        if found.path is None:
            self.notes.append(f"{found.problem}; {lost}")
            return None
        self.rows.append((kind, str(found.path), found.sha256))
        if found.problem is not None:
            self.notes.append(f"{found.problem}; what is drawn from it may not match")
        return found.path


def load_inputs(path: Path) -> Inputs:
    """Follow constraints.json to the APKM and the keypoint table, as far as they exist."""
    found = Inputs()
    ref = json.loads(path.read_bytes())["input"]
    apkm_path = found.follow(path, ref, "APKM", "no GMMs and no timelines")
    if apkm_path is None:
        return found
    try:
        found.apkm, keypoints_ref = read_apkm(apkm_path)
    except InputError as err:
        found.notes.append(f"the APKM cannot be read ({err}); GMMs and timelines left out")
        return found
    # The GMM pictures draw the samples; the samples file is read (and checked) whole on
    # first access, so a missing or changed one is found here, and noted, as the APKM is.
    first = next(iter(found.apkm.pairs.values()), None)
    try:
        if first is not None:
            first.samples["ss"]  # the access reads the file
    except InputError as err:
        found.gmms = False
        found.notes.append(f"the APKM's samples cannot be read ({err}); GMMs left out")
    keypoints_path = found.follow(apkm_path, keypoints_ref, "keypoint table", "no timelines")
    if keypoints_path is None:
        return found
    try:
        keypoints = read_keypoints(keypoints_path)
    except InputError as err:
        found.notes.append(f"the keypoint table cannot be read ({err}); no timelines")
        return found
    if found.apkm.parameters.occurrences:
        # The timelines name the occurrences the model learned, as the fit numbered them.
        ignore = found.apkm.parameters.ignore
        numbered = {r.action for r in table_repeats(kept_observations(keypoints, ignore))}
        keypoints = apply_occurrences(keypoints, keypoints_path, numbered)
    found.keypoints = keypoints
    return found
