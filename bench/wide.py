"""The wide task of ``make bench``: 43 actions, 60 demonstrations, fit and infer.

Real tasks are wider than the bundled benchmarks (at most 25 actions): the Bimacs
cereals takes have 43 actions. ``bench/specs/cereals.toml`` is such a task (7 subtasks,
7 subtask orders, annotation noise of boundary sigma 0.1 s); ``ttm-pipe synth`` writes
its 60 demonstrations once, ``extract`` turns them into a keypoint table, and then
``fit`` and ``infer`` (both methods) run on it, each stage its own process, timed whole
(imports, reading, writing and all) as a user waits for it. The target is fit + infer
within :data:`TARGET_S`; the reference in the same run is the same fit with
``--fitter sklearn``, the scikit-learn loop, and ``python -c "import pipeline.cli"``
shows how much of each stage is the start-up alone.

Run alone from the repository's root (``python bench/wide.py``) it prints its figures.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Final

from pipeline.io.apkm import read_apkm
from pipeline.io.constraints import read_constraints
from pipeline.io.keypoints import read_keypoints
from pipeline.io.truth import read_truth
from pipeline.model.evaluation.scoring import score
from whole import ttm_run

SPEC: Final = Path(__file__).with_name("specs") / "cereals.toml"
FOLDER: Final = Path("build/bench/wide")
TARGET_S: Final = 5.0
"""Whole-process seconds that fit + infer (default method) of the wide task should take."""

__all__ = ["FOLDER", "SPEC", "TARGET_S", "bench_wide", "summary", "synthesise"]


def synthesise(folder: Path, spec: Path = SPEC) -> dict[str, Any]:
    """Write the task's demonstrations and their keypoint table into ``folder``, once.

    Skipped when ``folder`` holds a keypoint table made from the same spec (synth copies
    the spec there): the same spec and seed give the same bytes. Returns the two
    stages' figures, empty when skipped.
    """
    table = folder / "keypoints.parquet"
    copied = folder / "synth" / "spec.toml"
    if table.exists() and copied.exists() and copied.read_bytes() == spec.read_bytes():
        return {}
    recordings = folder / "synth"
    return {
        "synth": ttm_run("synth", spec, "-o", recordings, "--format", "csv"),
        "extract": ttm_run("extract", recordings / "csv", "-o", table),
    }


def _startup() -> dict[str, Any]:
    """Wall time of a process that only imports the command line (no command)."""
    return _run_python("import pipeline.cli")


def _run_python(code: str) -> dict[str, Any]:
    began = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True)  # noqa: S603 - our interpreter
    return {"seconds": time.perf_counter() - began}


def _accuracy(constraints: Path, truth: Path) -> dict[str, Any]:
    s = score(read_constraints(constraints), read_truth(truth))
    return {
        "tp": s.tp,
        "fp": s.fp,
        "fn": len(s.false_negatives),
        "subtasks_correct": s.subtasks_correct,
        "precedences_correct": s.precedences_correct,
    }


def bench_wide(folder: Path = FOLDER) -> dict[str, Any]:
    """Fit and infer the wide task whole process; its figures, with the reference's.

    ``folder`` gets the demonstrations (once, :func:`synthesise`) and each stage's
    artefacts. The figures (plain JSON values): the load average before and after,
    the task's size (actions, demonstrations, co-occurring pairs, the GMM sample sets
    the fit fits: four a pair), each stage's ``seconds`` and ``peak_kib``, the start-up
    alone, fit + infer against :data:`TARGET_S`, the scikit-learn fit's time over the
    default fit's, and each method's STTCs scored against the task's truth.
    """
    figures: dict[str, Any] = {"load_before": os.getloadavg()[0]}
    figures["prepare"] = synthesise(folder)
    table, out = folder / "keypoints.parquet", folder / "run"
    apkm, reference = out / "apkm.json", out / "sklearn" / "apkm.json"
    constraints, symbolic = out / "constraints.json", out / "symbolic" / "constraints.json"
    stages = {
        "startup": _startup(),
        "fit": ttm_run("fit", table, "-o", apkm),
        "fit_sklearn": ttm_run("fit", table, "-o", reference, "--fitter", "sklearn"),
        "infer": ttm_run("infer", apkm, "-o", constraints),
        "infer_symbolic": ttm_run("infer", apkm, "-o", symbolic, "--method", "symbolic"),
    }
    figures["stages"] = stages
    model, _ = read_apkm(apkm)
    figures["actions"] = len(model.actions)
    figures["demos"] = int(read_keypoints(table)["demo_id"].nunique())
    figures["pairs"] = len(model.pairs)
    figures["sets"] = 4 * len(model.pairs)
    total = stages["fit"]["seconds"] + stages["infer"]["seconds"]
    figures["fit_plus_infer_s"] = total
    figures["target_s"] = TARGET_S
    figures["within_target"] = total <= TARGET_S
    figures["fit_speedup_vs_sklearn"] = stages["fit_sklearn"]["seconds"] / stages["fit"]["seconds"]
    truth = folder / "synth" / "truth.json"
    figures["accuracy"] = {
        "apkm": _accuracy(constraints, truth),
        "symbolic": _accuracy(symbolic, truth),
    }
    figures["load_after"] = os.getloadavg()[0]
    return figures


_VERDICTS: Final = ("subtasks_correct", "precedences_correct")


def summary(figures: dict[str, Any]) -> list[str]:
    """The figures of :func:`bench_wide` as lines of plain text."""
    stages = figures["stages"]
    size = (
        f"wide task: {figures['actions']} actions, {figures['demos']} demonstrations, "
        f"{figures['pairs']} pairs, {figures['sets']} sample sets; load average "
        f"{figures['load_before']:.2f} -> {figures['load_after']:.2f}"
    )
    lines = [size]
    for name, s in stages.items():
        memory = f"  {s['peak_kib'] / 1024:5.0f} MiB" if "peak_kib" in s else ""
        lines.append(f"  {name:<15} {s['seconds']:7.2f} s{memory}")
    verdict = "met" if figures["within_target"] else "not met"
    lines.append(
        f"  fit + infer     {figures['fit_plus_infer_s']:7.2f} s, target "
        f"{figures['target_s']:.0f} s {verdict}; fit "
        f"{figures['fit_speedup_vs_sklearn']:.1f}x as fast as with --fitter sklearn"
    )
    for method, a in figures["accuracy"].items():
        right = {k: "right" if a[k] else "wrong" for k in _VERDICTS}
        lines.append(
            f"  {method:<9} TP {a['tp']} FP {a['fp']} FN {a['fn']}, subtasks "
            f"{right['subtasks_correct']}, precedences {right['precedences_correct']}"
        )
    return lines


if __name__ == "__main__":
    result = bench_wide()
    sys.stdout.write(json.dumps(result, indent=1) + "\n" + "\n".join(summary(result)) + "\n")
