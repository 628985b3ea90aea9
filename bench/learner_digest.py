"""One SHA-256 over the scores of a few learning scenarios: does a change keep them?

Replays learning scenarios 0 .. S-1 (seed 0, D demonstrations each, the learner's own
defaults: :class:`~pipeline.model.evaluation.learning.LearningConfig`, no frame
resolution, where ``ttm-pipe evaluate`` passes the labels') on a benchmark's MCAP
rendition in ``sample_logs/`` (its first rendition where it has none, as the noisy
benchmarks) and prints the SHA-256 of every step's
:meth:`~pipeline.model.evaluation.learning.StepResult.metrics`, both methods::

    .venv/bin/python bench/learner_digest.py motor_disassembly 2 40

A refactor of the learner should print the same digest before and after (run it in a
worktree of each commit); a change of the metrics' keys changes it by construction. It
takes seconds where ``make evaluate`` takes twenty minutes.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

from pipeline.io.truth import read_truth
from pipeline.model.evaluation.learning import (
    LearningConfig,
    prepare,
    run_scenario,
    scenario_order,
)
from pipeline.stages.fit import DEFAULT_IGNORE, kept_observations, observation_columns
from pipeline.stages.recordings import read_recordings

ROOT = Path(__file__).resolve().parent.parent


def digest(benchmark: str, scenarios: int, demos: int) -> str:
    """The SHA-256 (hex) of the metrics of ``scenarios`` scenarios of ``demos`` each."""
    folder = ROOT / "sample_logs" / benchmark
    truth = read_truth(folder / "truth.json")
    # The MCAP rendition where there is one (the clean benchmarks), else the first.
    renditions = sorted(p for p in folder.iterdir() if p.is_dir())
    source = folder / "mcap" if (folder / "mcap").is_dir() else renditions[0]
    table = read_recordings([source], show_progress=False).table.to_pandas()
    prepared = prepare(*observation_columns(kept_observations(table, DEFAULT_IGNORE)))
    found = hashlib.sha256()
    for scenario in range(scenarios):
        order = scenario_order(len(prepared.demos), demos, 0, scenario)
        for result in run_scenario(prepared, order, truth, LearningConfig(), scenario=scenario):
            found.update(json.dumps(result.metrics(), sort_keys=True).encode())
    return found.hexdigest()


def main() -> None:
    """Print the digest (see the module docstring)."""
    benchmark, scenarios, demos = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    sys.stdout.write(f"{digest(benchmark, scenarios, demos)}\n")


if __name__ == "__main__":
    main()
