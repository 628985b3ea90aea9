"""``apkm.json`` and its samples file: the fitted APKM.

``apkm.json`` (``schemas/apkm.schema.json``) holds the GMMs, the parameters, each action's
duration statistics and, per pair, the number and range of its keypoint differences:
all that inference by the APKM method reads. The differences themselves, millions in a
large fit, go to a Parquet file beside it (``apkm.samples.parquet``,
``schemas/apkm_samples.schema.json``) that ``apkm.json`` names and records the SHA-256
of. Only the baseline (``infer --method symbolic``) and the report's GMM pictures read
them: :func:`read_apkm` gives each pair a mapping that reads and checks the whole file
on the first access to any pair's samples, so a reader that never asks never opens it.

The samples file is :mod:`pipeline.io.apkm_samples` (writing) and
:mod:`pipeline.io.stored_samples` (reading); the duration statistics and the bound on
times, which ``constraints.json`` shares, are :mod:`pipeline.io.model_times`.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final

import numpy as np

from pipeline.errors import InputError, OutputError
from pipeline.io.apkm_samples import (
    REFIT,
    SAMPLES_CONTRACT,
    samples_path,
    samples_schema,
    write_samples,
)
from pipeline.io.atomic import atomic_outputs, check_destination
from pipeline.io.digest import sha256_of
from pipeline.io.inputs import InputRef
from pipeline.io.jsonartefact import json_artefact_text, read_json_artefact
from pipeline.io.model_times import check_seconds, duration_document, read_durations
from pipeline.io.stored_samples import Pair, SamplesFile, StoredSamples
from pipeline.model.apkm import APKM, FitParameters, PairModel, Support
from pipeline.model.mixture import Mixture
from pipeline.model.relations.allen import KEYPOINTS, Keypoints

__all__ = [
    "APKM_CONTRACT",
    "SAMPLES_CONTRACT",
    "InputRef",
    "check_seconds",
    "duration_document",
    "read_apkm",
    "read_durations",
    "samples_path",
    "samples_schema",
    "write_apkm",
]

APKM_CONTRACT: Final = "apkm.schema.json"
_TAG: Final = "apkm/2"


def _gmm(m: Mixture) -> dict[str, Any]:
    return {
        "weights": [float(w) for w in m.weights],
        "means": [float(x) for x in m.means],
        "stds": [float(s) for s in m.stds],
        "n": m.n,
        "bic": [float(b) for b in m.bic],
        "converged": m.converged,
    }


def _pair_document(p: PairModel, support: Mapping[Keypoints, list[float]]) -> dict[str, Any]:
    return {
        "a1": p.a1,
        "a2": p.a2,
        "n": p.n,
        # The range of the differences as written: what a reader of the file computes.
        "support": dict(support),
        "gmms": {k: _gmm(p.mixtures[k]) for k in KEYPOINTS},
    }


def write_apkm(apkm: APKM, path: Path, source: InputRef) -> None:
    """Write ``apkm`` to ``path`` and its samples beside it (:func:`samples_path`).

    Both atomically, the samples first: ``path`` names them by SHA-256, so a reader
    never finds a new ``apkm.json`` with old samples; a failure leaves neither file of
    a first fit (:func:`~pipeline.io.atomic.atomic_outputs`). The same model gives the
    same bytes in both.

    Raises:
        UsageError: A destination is a folder, or under a file.
        OutputError: A file cannot be written.
    """
    check_destination(path)  # a mistaken -o is named as given, before its samples file
    pairs = [p for _, p in sorted(apkm.pairs.items())]
    sidecar = samples_path(path)
    with atomic_outputs(sidecar, path) as (table_tmp, json_tmp):
        try:
            ranges = write_samples(pairs, table_tmp)
        except OSError as err:  # Arrow's errors name no file: name the samples file
            raise OutputError(sidecar, err.strerror or str(err)) from err
        doc = {
            "schema": _TAG,
            "parameters": apkm.parameters.as_dict(),
            "input": source,
            "samples": {"path": sidecar.name, "sha256": sha256_of(table_tmp)},
            "actions": list(apkm.actions),
            "durations": {a: duration_document(d) for a, d in sorted(apkm.durations.items())},
            "pairs": [_pair_document(p, r) for p, r in zip(pairs, ranges, strict=True)],
        }
        json_tmp.write_text(json_artefact_text(doc, APKM_CONTRACT), encoding="utf-8")


def _mixture(doc: dict[str, Any], path: Path, where: str) -> Mixture:
    sizes = {len(doc["weights"]), len(doc["means"]), len(doc["stds"])}
    if len(sizes) != 1:
        raise InputError(path, "weights, means and stds differ in length", where)
    weights = np.asarray(doc["weights"], dtype=np.float64)
    if abs(float(weights.sum()) - 1.0) > 1e-6:  # noqa: PLR2004 - rounding of a sum of 1
        raise InputError(path, f"weights sum to {weights.sum():.6f}, not 1", where)
    return Mixture(
        weights,
        np.asarray(doc["means"], dtype=np.float64),
        np.asarray(doc["stds"], dtype=np.float64),
        int(doc["n"]),
        tuple(float(b) for b in doc["bic"]),
        bool(doc["converged"]),
    )


def _support(item: dict[str, Any], path: Path, where: str) -> dict[Keypoints, Support]:
    support: dict[Keypoints, Support] = {}
    for k in KEYPOINTS:
        low, high = (float(x) for x in item["support"][k])
        check_seconds(path, f"{where}/support/{k}", [low, high])
        if low > high:
            msg = f"least difference {low} s exceeds the greatest, {high} s"
            raise InputError(path, msg, f"{where}/support/{k}")
        support[k] = (low, high)
    return support


def read_apkm(path: Path) -> tuple[APKM, InputRef]:
    """Read and check an APKM file; return it and the reference to its input.

    The pairs' samples are read from the samples file when first asked for (see the
    module docstring): an error in that file is raised then, by that access.

    Raises:
        InputError: The file is missing, not an APKM of this version (one of an older
            version says to refit), breaks the schema, or is inconsistent (a pair of
            unknown actions or listed twice, a range upside down).
    """
    doc = read_json_artefact(path, APKM_CONTRACT, _TAG, remedy=REFIT)
    actions = tuple(doc["actions"])
    listed: list[tuple[Pair, int, Mapping[Keypoints, Support]]] = []
    pairs: dict[Pair, PairModel] = {}
    file = SamplesFile(
        path.parent / doc["samples"]["path"], path, doc["samples"]["sha256"], listed
    )
    for i, item in enumerate(doc["pairs"]):
        where = f"pairs/{i}"
        a1, a2 = item["a1"], item["a2"]
        if not a1 < a2 or a1 not in actions or a2 not in actions:
            raise InputError(
                path, f"pair ({a1!r}, {a2!r}) is not two known actions, a1 < a2", where
            )
        if (a1, a2) in pairs:
            raise InputError(path, f"pair ({a1!r}, {a2!r}) is listed twice", where)
        for k in KEYPOINTS:
            gmm = item["gmms"][k]
            check_seconds(path, f"{where}/gmms/{k}", [*gmm["means"], *gmm["stds"]])
        mixtures = {k: _mixture(item["gmms"][k], path, f"{where}/gmms/{k}") for k in KEYPOINTS}
        support = _support(item, path, where)
        listed.append(((a1, a2), int(item["n"]), support))
        samples = StoredSamples(file, (a1, a2))
        pairs[(a1, a2)] = PairModel(a1, a2, samples, mixtures, int(item["n"]), support)
    file.pairs = tuple(listed)
    durations = read_durations(doc["durations"], path)
    return APKM(actions, pairs, durations, FitParameters.of(doc["parameters"])), doc["input"]
