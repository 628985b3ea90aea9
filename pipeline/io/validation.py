"""``validation.json``: a cross-validation's figures (``schemas/validation.schema.json``).

Written by ``ttm-pipe validate`` from a :class:`~pipeline.model.evaluation.validation.Validation`;
checked against the schema on write and on read, as the other JSON artefacts are
(:mod:`pipeline.io.jsonartefact`).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final

from pipeline.io.jsonartefact import read_json_artefact, write_json_artefact
from pipeline.model.evaluation.validation import Calibration, Summary, Validation, Violations

__all__ = [
    "VALIDATION_CONTRACT",
    "VALIDATION_FILE",
    "read_validation",
    "validation_document",
    "write_validation",
]

VALIDATION_CONTRACT: Final = "validation.schema.json"
VALIDATION_FILE: Final = "validation.json"
_TAG: Final = "validation/1"


def _violations(v: Violations) -> dict[str, Any]:
    return {
        "checked": v.checked,
        "violated": v.violated,
        "unclassified": v.unclassified,
        "rate": v.rate,
    }


def _calibration(c: Calibration) -> dict[str, Any]:
    return {
        "differences": c.differences,
        "within_1_std": c.within_1,
        "within_2_std": c.within_2,
        "share_within_1_std": c.share_1,
        "share_within_2_std": c.share_2,
    }


def _overall(s: Summary) -> dict[str, Any]:
    return {
        "sttcs": len(s.sttcs),
        "ssttcs": len(s.ssttcs),
        "violations": _violations(s.violations),
        "calibration": _calibration(s.calibration),
        "component_calibration": _calibration(s.component),
    }


def _ssttcs(s: Summary) -> list[dict[str, Any]]:
    return [
        {
            "a1": g.a1,
            "a2": g.a2,
            "relation": g.relation,
            "keypoints": g.keypoints,
            "folds": g.folds,
            "calibration": _calibration(g.calibration),
            "component_calibration": _calibration(g.component),
        }
        for g in s.ssttcs
    ]


def validation_document(
    validation: Validation,
    keypoints: Mapping[str, str],
    parameters: Mapping[str, Any],
    version: str,
) -> dict[str, Any]:
    """Return the JSON document of ``validation``.

    Args:
        validation: The result.
        keypoints: ``{"path": ..., "sha256": ...}`` of the keypoint table.
        parameters: The run's parameters (the schema's ``parameters``).
        version: ttm-pipe's version.
    """
    final = validation.final
    return {
        "schema": _TAG,
        "ttm_pipe": version,
        "keypoints": dict(keypoints),
        "demonstrations": len(validation.groups),
        "groups": len(set(validation.groups.values())),
        "parameters": dict(parameters),
        "folds": [
            {
                "fold": f.fold,
                "held_out": list(f.held_out),
                "training": f.training,
                "sttcs": f.sttcs,
                "ssttcs": f.ssttcs,
                "violations": _violations(f.violations),
                "calibration": _calibration(f.calibration),
                "component_calibration": _calibration(f.component),
            }
            for f in final.folds
        ],
        "overall": _overall(final),
        "sttcs": [
            {
                "a1": c.a1,
                "relation": c.relation,
                "a2": c.a2,
                "folds": c.folds,
                "demos": c.demos,
                "violating_demos": list(c.violating),
                "violations": _violations(c.violations),
            }
            for c in final.sttcs
        ],
        "ssttcs": _ssttcs(final),
        "learning_curve": [
            {
                "fraction": point.fraction,
                "training": [f.training for f in point.summary.folds],
                "mean_training": point.summary.mean_training,
                "overall": _overall(point.summary),
                "sttcs": [
                    {
                        "a1": c.a1,
                        "relation": c.relation,
                        "a2": c.a2,
                        "folds": c.folds,
                        "violations": _violations(c.violations),
                    }
                    for c in point.summary.sttcs
                ],
                "ssttcs": _ssttcs(point.summary),
            }
            for point in validation.curve
        ],
    }


def write_validation(doc: dict[str, Any], path: Path) -> None:
    """Validate ``doc`` (:func:`validation_document`) and write it atomically.

    Raises:
        ValueError: ``doc`` breaks the schema (a bug of the caller).
        OutputError: The file cannot be written.
    """
    write_json_artefact(doc, path, VALIDATION_CONTRACT)


def read_validation(path: Path) -> dict[str, Any]:
    """Read and check ``validation.json``.

    Raises:
        InputError: Missing, not JSON, of another version, or not matching the schema.
    """
    return read_json_artefact(path, VALIDATION_CONTRACT, _TAG)
