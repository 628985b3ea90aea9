"""Where one method misses a true STTC the other finds, step by step of a scenario.

Replays learning scenario S of ``ttm-pipe evaluate`` (the same demonstrations in the
same order, the defaults) on a benchmark of ``sample_logs/`` and prints, at the steps
asked for, each method's false negatives and false positives and, for each STTC the
APKM misses, its three highest degrees under both methods::

    .venv/bin/python bench/missed_sttcs.py noisy/muesli_sigma0.2 0 6,10
    .venv/bin/python bench/missed_sttcs.py noisy/motor_disassembly_sigma0.2 7 20,62

The README's "Label noise" section quotes it for the steps at which the APKM is behind.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from pathlib import Path

from pipeline.io.truth import read_truth
from pipeline.model.evaluation.learning import (
    METHODS,
    Learner,
    LearningConfig,
    prepare,
    scenario_order,
)
from pipeline.model.evaluation.scoring import closure_of, score
from pipeline.model.relations.allen import Relation
from pipeline.stages.evaluate import DEFAULT_DEMOS
from pipeline.stages.extract import read_recordings
from pipeline.stages.fit import (
    DEFAULT_IGNORE,
    kept_observations,
    observation_columns,
    resolution_of,
)

ROOT = Path(__file__).resolve().parent.parent


def _say(line: str) -> None:
    sys.stdout.write(line + "\n")


def _top(degrees: Mapping[Relation, float]) -> str:
    best = sorted(degrees.items(), key=lambda kv: -kv[1])[:3]
    return ", ".join(f"{r} {d:.3f}" for r, d in best)


def main() -> None:
    """Print the misses (see the module docstring)."""
    benchmark, scenario, wanted = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    steps = sorted(int(s) for s in wanted.split(","))
    folder = ROOT / "sample_logs" / benchmark
    truth = read_truth(folder / "truth.json")
    sources = sorted(p for p in folder.iterdir() if p.is_dir())[:1]  # one rendition
    table = read_recordings(sources, show_progress=False).table.to_pandas()
    kept = kept_observations(table, DEFAULT_IGNORE)
    prepared = prepare(*observation_columns(kept))
    demos = min(DEFAULT_DEMOS, len(prepared.demos))
    order = scenario_order(len(prepared.demos), demos, 0, scenario)
    learner = Learner(prepared, LearningConfig(resolution=resolution_of(kept)))
    closure = closure_of(truth)
    for step, index in enumerate(order[: steps[-1]], start=1):
        learner.add(index)
        if step not in steps:
            continue
        for method in METHODS:
            result = score(learner.constraints(method), truth, closure=closure)
            _say(f"step {step} {method}: FN {list(result.false_negatives)}")
            _say(f"step {step} {method}: FP {list(result.false_positives)}")
        missed = score(learner.constraints("apkm"), truth, closure=closure).false_negatives
        for a1, relation, a2 in missed:
            pair = (a1, a2) if a1 < a2 else (a2, a1)
            apkm, symbolic = (learner.degrees(m)[pair] for m in METHODS)
            shown = f"{pair[0]} | {pair[1]}"
            _say(f"  {a1} {relation} {a2} ({shown}): apkm {_top(apkm)}; symbolic {_top(symbolic)}")


if __name__ == "__main__":
    main()
