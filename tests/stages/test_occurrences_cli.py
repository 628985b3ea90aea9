"""``ttm-pipe fit --occurrences`` and ``evaluate --occurrences`` on a small real task.

Three demonstrations as a CSV label file (the real writer), read by ``ttm-pipe
extract``: the left hand holds a bowl while the right hand stirs, turns it, and holds
it again while the right hand pours; the third demonstration holds it only once (and
neither turns nor pours). Times are chosen so that every keypoint difference below is
known by hand.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest
from conftest import S, error_line
from jsonschema import Draft202012Validator
from typer.testing import Result

from pipeline.io.truth import write_truth
from pipeline.io.writers import write_csv
from pipeline.model.actions import Observation
from pipeline.model.evaluation.truth import Truth, TruthConstraint

Cli = Callable[..., Result]

ROOT = Path(__file__).resolve().parents[2]
EPOCH_NS = 1_700_000_000 * S

# (hand, verb, object, start, end) in seconds from the demonstration's start.
Segment = tuple[str, str, str, float, float]
DEMOS: dict[str, list[Segment]] = {
    "demo_1": [
        ("left", "hold", "bowl", 1.0, 5.0),
        ("left", "turn", "bowl", 5.5, 6.0),
        ("left", "hold", "bowl", 6.0, 9.0),
        ("right", "stir", "whisk", 1.5, 4.5),
        ("right", "pour", "milk", 6.5, 8.5),
    ],
    "demo_2": [
        ("left", "hold", "bowl", 0.8, 5.2),
        ("left", "turn", "bowl", 5.4, 6.1),
        ("left", "hold", "bowl", 6.1, 9.3),
        ("right", "stir", "whisk", 1.4, 4.6),
        ("right", "pour", "milk", 6.6, 8.9),
    ],
    "demo_3": [  # one hold only: it is hold bowl #1
        ("left", "hold", "bowl", 1.0, 5.0),
        ("right", "stir", "whisk", 1.7, 4.2),
    ],
}


def observations(demos: dict[str, list[Segment]]) -> list[Observation]:
    return [
        Observation(
            demo,
            hand,
            verb,
            obj,
            EPOCH_NS + 60 * S * i + round(start * S),
            EPOCH_NS + 60 * S * i + round(end * S),
        )
        for i, (demo, segments) in enumerate(demos.items())
        for hand, verb, obj, start, end in segments
    ]


def ok(result: Result) -> Result:
    assert result.exit_code == 0, result.output
    assert result.stdout == ""
    assert "error" not in result.stderr
    return result


def apkm_document(path: Path) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    contract = json.loads((ROOT / "schemas" / "apkm.schema.json").read_text(encoding="utf-8"))
    Draft202012Validator(contract).validate(doc)
    return doc


def pair_samples(path: Path) -> dict[tuple[str, str], dict[str, list[float]]]:
    """(a1, a2) -> keypoints -> the differences, from the samples file of ``path``."""
    table = pq.read_table(path.parent / apkm_document(path)["samples"]["path"]).to_pandas()
    return {
        (str(a1), str(a2)): {k: rows[k].tolist() for k in ("ss", "se", "es", "ee")}
        for (a1, a2), rows in table.groupby(["a1", "a2"], observed=True, sort=False)
    }


@pytest.fixture
def keypoints(tmp_path: Path, cli: Cli) -> Path:
    csv = tmp_path / "labels.csv"
    write_csv(csv, observations(DEMOS))
    out = tmp_path / "keypoints.parquet"
    ok(cli("extract", csv, "-o", out))
    return out


def test_fit_with_occurrences_learns_each_hold_as_an_action(
    cli: Cli, keypoints: Path, tmp_path: Path
) -> None:
    apkm = tmp_path / "apkm.json"
    result = ok(cli("fit", keypoints, "-o", apkm, "--occurrences"))
    assert result.stderr.splitlines() == [
        f"fit: 10 action pairs of 5 actions from 3 demonstrations -> {apkm}",
        "fit: 1 repeated action learned as occurrences: hold bowl #1 .. #2",
    ]
    doc = apkm_document(apkm)
    assert doc["parameters"]["occurrences"] is True
    assert doc["actions"] == [
        "hold bowl #1",
        "hold bowl #2",
        "pour milk",
        "stir whisk",
        "turn bowl",
    ]
    assert {a: d["n"] for a, d in doc["durations"].items()} == {
        "hold bowl #1": 3,
        "hold bowl #2": 2,  # demo_3 has no second hold
        "pour milk": 2,
        "stir whisk": 3,
        "turn bowl": 2,
    }
    pairs = pair_samples(apkm)
    assert sorted(pairs) == sorted((p["a1"], p["a2"]) for p in doc["pairs"])
    # hold bowl #1 against stir whisk, demo by demo: s1 - s2 and e1 - e2.
    first = pairs[("hold bowl #1", "stir whisk")]
    assert first["ss"] == pytest.approx([-0.5, -0.6, -0.7])
    assert first["ee"] == pytest.approx([0.5, 0.6, 0.8])
    # The second hold comes after the stirring: hold #2 start - stir end.
    assert pairs[("hold bowl #2", "stir whisk")]["se"] == pytest.approx([1.5, 1.5])
    assert pairs[("hold bowl #2", "pour milk")]["ss"] == pytest.approx([-0.5, -0.5])
    assert pairs[("hold bowl #1", "hold bowl #2")]["es"] == pytest.approx([-1.0, -0.9])


def test_fit_without_occurrences_mixes_the_holds_and_says_how_to_part_them(
    cli: Cli, keypoints: Path, tmp_path: Path
) -> None:
    apkm = tmp_path / "apkm.json"
    result = ok(cli("fit", keypoints, "-o", apkm))
    assert result.stderr.splitlines() == [
        f"fit: 6 action pairs of 4 actions from 3 demonstrations -> {apkm}",
        (
            "fit: note: 1 action repeats within a demonstration (hold bowl, up to 2 times); "
            "--occurrences learns each occurrence as an action of its own"
        ),
    ]
    doc = apkm_document(apkm)
    assert "occurrences" not in doc["parameters"]
    assert doc["durations"]["hold bowl"]["n"] == 5
    # Both holds of demo_1 and demo_2 against their stirring: during, then after it.
    mixed = pair_samples(apkm)[("hold bowl", "stir whisk")]
    assert mixed["ss"] == pytest.approx([-0.5, 4.5, -0.6, 4.7, -0.7])


def test_an_occurrence_that_is_already_a_label_is_an_error_naming_the_file(
    cli: Cli, tmp_path: Path
) -> None:
    demos = {**DEMOS, "demo_4": [("left", "hold", "bowl #1", 1.0, 2.0), *DEMOS["demo_3"][1:]]}
    csv = tmp_path / "labels.csv"
    write_csv(csv, observations(demos))
    keypoints = tmp_path / "keypoints.parquet"
    ok(cli("extract", csv, "-o", keypoints))
    line = error_line(cli("fit", keypoints, "-o", tmp_path / "apkm.json", "--occurrences"))
    assert line == (
        f"error: {keypoints}: the occurrence 'hold bowl #1' is also the label of another "
        "action; rename that label, or learn without occurrences"
    )
    assert not (tmp_path / "apkm.json").exists()


def truth() -> Truth:
    def c(a1: str, relation: Any, a2: str) -> TruthConstraint:
        return TruthConstraint(a1, relation, a2, "specified")

    actions = ("hold bowl #1", "hold bowl #2", "pour milk", "stir whisk", "turn bowl")
    return Truth(
        task="bowl",
        actions=actions,
        sttcs=(  # every pair, read off DEMOS with the 0.1 s margin
            c("hold bowl #1", "before", "hold bowl #2"),
            c("hold bowl #1", "before", "pour milk"),
            c("hold bowl #1", "contains", "stir whisk"),
            c("hold bowl #1", "before", "turn bowl"),
            c("hold bowl #2", "contains", "pour milk"),
            c("hold bowl #2", "after", "stir whisk"),
            c("hold bowl #2", "met_by", "turn bowl"),
            c("pour milk", "after", "stir whisk"),
            c("pour milk", "after", "turn bowl"),
            c("stir whisk", "before", "turn bowl"),
        ),
        ambiguous=(),
        subtasks=(("hold bowl #1", "stir whisk"), ("hold bowl #2", "pour milk", "turn bowl")),
        subtask_names=("stir", "pour"),
        subtask_precedences=((0, 1),),
    )


def test_evaluate_with_occurrences_scores_the_occurrences_and_records_the_option(
    cli: Cli, keypoints: Path, tmp_path: Path
) -> None:
    write_truth(truth(), tmp_path / "truth.json")
    out = tmp_path / "evaluation"
    args = ("evaluate", keypoints, "--truth", tmp_path / "truth.json", "-o", out)
    run = (*args, "--scenarios", "1", "-j", "1", "--methods", "symbolic")
    result = ok(cli(*run, "--occurrences"))
    # After all three demonstrations the baseline finds every relation of the truth.
    assert (
        "evaluate: symbolic after 3 demonstrations: precision 1.000 +- 0.000, "
        "recall 1.000 +- 0.000, 1 of 1 scenario correct"
    ) in result.stderr.splitlines()
    parameters = json.loads((out / "evaluation.json").read_text(encoding="utf-8"))["parameters"]
    assert parameters["occurrences"] is True
    # A run without the option into the same folder is another evaluation.
    line = error_line(cli(*run))
    assert "(occurrences: True there, False now)" in line


def test_synth_of_a_spec_with_a_gap_in_its_occurrences_names_the_file(
    cli: Cli, tmp_path: Path
) -> None:
    text = (ROOT / "sample_logs" / "specs" / "stirring.toml").read_text(encoding="utf-8")
    assert text.count("occurrence = 2") == 1
    spec = tmp_path / "gap.toml"
    spec.write_text(text.replace("occurrence = 2", "occurrence = 3"), encoding="utf-8")
    line = error_line(cli("synth", spec, "-o", tmp_path / "out"))
    assert line == f"error: {spec}: action 'hold bowl' has occurrence 3 but no occurrence 2"
    assert not (tmp_path / "out").exists()
