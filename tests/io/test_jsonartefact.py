"""JSON artefacts are checked against their schema value by value; wrong kinds are named.

The check is exact: no artefact holds the bulk of a fit any more (the keypoint
differences are a Parquet file beside ``apkm.json``), so every item of every list is
seen and the error names the item at fault. A file of another kind is named as the kind
it is not, with the right article, and one of an older version of the same kind says so.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from pipeline.errors import InputError
from pipeline.io.apkm import read_apkm
from pipeline.io.constraints import read_constraints
from pipeline.io.evaluation import read_evaluation_run
from pipeline.io.jsonartefact import read_json_artefact
from pipeline.io.keypoints import read_keypoints
from pipeline.io.plan import read_plan
from pipeline.io.truth import read_truth


def _gmm(weights: list[Any]) -> dict[str, Any]:
    size = len(weights)
    return {
        "weights": weights,
        "means": [0.0] * size,
        "stds": [1.0] * size,
        "n": 5,
        "bic": [0.0],
        "converged": True,
    }


def test_the_schema_sees_every_item_of_a_long_number_list(tmp_path: Path) -> None:
    weights: list[Any] = [1 / 40] * 40
    weights[27] = 1.5  # beyond the maximum of 1, between the list's extremes of old
    doc = {
        "schema": "apkm/2",
        "parameters": {},
        "input": {"path": "k.parquet", "sha256": "0" * 64},
        "samples": {"path": "apkm.samples.parquet", "sha256": "0" * 64},
        "actions": ["a", "b"],
        "durations": {},
        "pairs": [
            {
                "a1": "a",
                "a2": "b",
                "n": 5,
                "support": {k: [0.0, 1.0] for k in ("ss", "se", "es", "ee")},
                "gmms": {k: _gmm(weights) for k in ("ss", "se", "es", "ee")},
            }
        ],
    }
    path = tmp_path / "apkm.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises(InputError) as caught:
        read_json_artefact(path, "apkm.schema.json", "apkm/2")
    assert caught.value.record == "pairs/0/gmms/ss/weights/27"
    assert "1.5 is greater than the maximum of 1" in caught.value.reason


def test_a_file_of_an_older_version_of_its_kind_says_what_to_do(tmp_path: Path) -> None:
    path = tmp_path / "apkm.json"
    path.write_text(json.dumps({"schema": "apkm/1", "pairs": []}), encoding="utf-8")
    with pytest.raises(InputError) as caught:
        read_apkm(path)
    assert caught.value.record == "schema"
    assert caught.value.reason == (
        "written by an older ttm-pipe (apkm/1; this one reads apkm/2); "
        "refit it (ttm-pipe fit KEYPOINTS -o APKM)"
    )


# --- the kind a file is not ------------------------------------------------------------------

READERS: dict[str, Callable[[Path], object]] = {
    "an APKM file of version apkm/2": read_apkm,
    "a constraints file of version constraints/1": read_constraints,
    "an evaluation file of version evaluation/1": read_evaluation_run,
    "a plan file of version plan/1": read_plan,
    "a truth file of version truth/1": read_truth,
}


@pytest.mark.parametrize("kind", READERS)
def test_a_file_of_another_kind_is_named_with_its_article(tmp_path: Path, kind: str) -> None:
    path = tmp_path / "other.json"
    path.write_text(json.dumps({"schema": "spec/1"}), encoding="utf-8")
    with pytest.raises(InputError) as caught:
        READERS[kind](path)
    assert (caught.value.path, caught.value.record) == (path, "schema")
    assert caught.value.reason == f"not {kind} (its schema tag is 'spec/1')"


def test_a_parquet_file_of_another_kind_is_named_with_its_article(tmp_path: Path) -> None:
    path = tmp_path / "scores.parquet"
    pq.write_table(pa.table({"x": [1]}), path)
    with pytest.raises(InputError, match=r": not a keypoint table of version keypoints/"):
        read_keypoints(path)
