"""The held-out checker of ``ttm-pipe validate`` against the bundled benchmarks' truths.

A truth's STTCs (specified and entailed; its ambiguous relations are not required) hold
in every valid execution, clear of the equality margin and the label noise, so the
checker must find no observation pair of any demonstration that violates one; and it
must find every pair violating the converse of a relation that is not its own converse,
or it could not tell a right model from a wrong one. The keypoint tables are extracted
from the benchmarks' recordings by the extract stage.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.io.keypoints import read_keypoints
from pipeline.io.truth import read_truth
from pipeline.model.evaluation.learning import prepare
from pipeline.model.evaluation.validation import Violations, check_relations
from pipeline.model.relations.allen import Relation, converse
from pipeline.stages.extract import extract
from pipeline.stages.fit import DEFAULT_IGNORE, kept_observations, observation_columns

SAMPLE_LOGS = Path(__file__).resolve().parent.parent / "sample_logs"


@pytest.mark.parametrize(
    ("benchmark", "rendition", "demos"),
    [
        ("pouring", "mcap", 20),
        ("muesli", "mcap", 60),
        pytest.param("motor_disassembly", "csv", 216, marks=pytest.mark.slow),
    ],
)
def test_the_truths_own_sttcs_show_no_violation_on_its_demonstrations(
    benchmark: str, rendition: str, demos: int, tmp_path: Path
) -> None:
    keypoints = tmp_path / "keypoints.parquet"
    extract([SAMPLE_LOGS / benchmark / rendition], keypoints, show_progress=False)
    truth = read_truth(SAMPLE_LOGS / benchmark / "truth.json")
    kept = kept_observations(read_keypoints(keypoints), DEFAULT_IGNORE)
    prepared = prepare(*observation_columns(kept))
    assert len(prepared.demos) == demos
    assert truth.parameters is not None
    epsilon = truth.parameters.epsilon

    def total(sttcs: list[tuple[str, Relation, str]]) -> tuple[Violations, set[object]]:
        checks = [
            c
            for demo, block in zip(prepared.demos, prepared.blocks, strict=True)
            for c in check_relations(sttcs, block, epsilon, demo)
        ]
        return sum((c.violations for c in checks), Violations()), {
            (c.a1, c.relation, c.a2) for c in checks
        }

    sttcs = [(c.a1, c.relation, c.a2) for c in truth.sttcs]
    found, checked = total(sttcs)
    assert found.violated == 0
    assert found.rate == 0.0
    assert checked == set(sttcs)  # every one of them was checked somewhere
    assert found.checked >= len(sttcs) * demos // 2

    wrong = [(a1, converse(r), a2) for a1, r, a2 in sttcs if converse(r) != r]
    against, _ = total(wrong)
    assert against.checked > 0
    assert against.violated == against.checked
