"""Section (e) of ``make bench``: 10,000 demonstrations, end to end, twice.

``ttm-pipe synth`` writes 10,000 demonstrations of the motor disassembly task (one ROS 2
MCAP file each); then the command line runs ``extract``, ``fit`` and ``infer`` on them
twice, into the same paths (an artefact records its inputs' paths), the first time
with ``fit --jobs 1``, the second with ``fit --jobs 2``. Each
stage is its own process: its wall time and peak memory (``ru_maxrss`` of that process,
from ``os.wait4``) are its figures. The two runs must give the same bytes in every
artefact (:data:`ARTEFACTS`, the fit's samples file among them); the digests and
sizes are compared here and recorded.

``BENCH_QUICK=1`` shrinks it to 1,000 demonstrations.
"""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path
from typing import Any, Final

from whole import ttm_run

DEMOS: Final = 10_000
QUICK_DEMOS: Final = 1_000
SPEC: Final = Path("sample_logs/specs/motor_disassembly.toml")
FOLDER: Final = Path("build/bench/scale")
ARTEFACTS: Final = (
    "keypoints.parquet",
    "apkm.json",
    "apkm.samples.parquet",  # the keypoint differences, beside apkm.json
    "constraints.json",
)

__all__ = ["ARTEFACTS", "DEMOS", "QUICK_DEMOS", "bench_scale"]


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def bench_scale(quick: bool) -> dict[str, Any]:
    """Synth, then two runs of extract, fit and infer; their figures and digests."""
    demos = QUICK_DEMOS if quick else DEMOS
    shutil.rmtree(FOLDER, ignore_errors=True)
    recordings = FOLDER / "synth"
    figures: dict[str, Any] = {"demos": demos}
    figures["synth"] = ttm_run(
        "synth", SPEC, "-o", recordings, "--demos", demos, "--format", "mcap"
    )
    runs = []
    # Both runs write to the same paths: the artefacts record the paths of their inputs.
    out = FOLDER / "run"
    for jobs in (1, 2):
        stages = {
            "extract": ttm_run("extract", recordings / "mcap", "-o", out / "keypoints.parquet"),
            "fit": ttm_run(
                "fit", out / "keypoints.parquet", "-o", out / "apkm.json", "--jobs", jobs
            ),
            "infer": ttm_run("infer", out / "apkm.json", "-o", out / "constraints.json"),
        }
        digests = {name: _digest(out / name) for name in ARTEFACTS}
        sizes = {name: (out / name).stat().st_size for name in digests}
        runs.append({"fit_jobs": jobs, "stages": stages, "sha256": digests, "bytes": sizes})
    figures["runs"] = runs
    figures["identical"] = runs[0]["sha256"] == runs[1]["sha256"]
    return figures


if __name__ == "__main__":
    # Section (e) alone: ``python bench/scale.py`` (10,000 demonstrations; ``quick`` for 1,000).
    import json
    import sys

    sys.stdout.write(json.dumps(bench_scale("quick" in sys.argv[1:]), indent=1) + "\n")
