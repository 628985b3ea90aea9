"""``ttm-pipe validate``: cross-validation on real keypoint files, its artefacts, errors.

The datasets are written as CSV labels by the real writer and read by the extract
stage: three identical pouring demonstrations (conftest's ``demos``), and ten pouring
demonstrations sampled by the planner from ``sample_logs/specs/pouring.toml``. The held
out checks are recomputed here from the labelled intervals with
:func:`pipeline.model.relations.allen.classify`, one observation pair at a time.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
from conftest import error_line
from typer.testing import CliRunner, Result

import pipeline
from pipeline.cli import app
from pipeline.errors import InputError
from pipeline.io.digest import sha256_of
from pipeline.io.keypoints import read_keypoints
from pipeline.io.taskspec import read_task_spec
from pipeline.io.validation import read_validation, write_validation
from pipeline.io.writers import write_csv
from pipeline.model.actions import Observation
from pipeline.model.relations.allen import classify
from pipeline.model.synthesis.executions import sample_demonstrations
from pipeline.model.timebase import NS_PER_S

Cli = Callable[..., Result]

ROOT = Path(__file__).resolve().parents[2]


def keypoints_of(folder: Path, observations: list[Observation]) -> Path:
    """Write ``observations`` as CSV labels in ``folder`` and extract their table."""
    folder.mkdir(parents=True)
    write_csv(folder / "labels.csv", observations)
    out = folder / "keypoints.parquet"
    pipeline.extract([folder / "labels.csv"], out, show_progress=False)
    return out


def sampled(demos: int, seed: int = 3) -> list[Observation]:
    spec = read_task_spec(ROOT / "sample_logs" / "specs" / "pouring.toml")
    return [o for d in sample_demonstrations(spec, demos, seed=seed) for o in d.observations]


@pytest.fixture(scope="module")
def ten(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The keypoint table of ten planner demonstrations of pouring."""
    return keypoints_of(tmp_path_factory.mktemp("ten") / "labels", sampled(10))


@pytest.fixture(scope="module")
def ten_validated(ten: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Result]:
    out = tmp_path_factory.mktemp("validated") / "validation"
    # unsorted, without 1: the learning curve sorts them and adds all of the training
    args = ["validate", str(ten), "-o", str(out), "--fractions", "0.75,0.25"]
    result = CliRunner().invoke(app, args)
    return out, result


def test_the_cli_writes_the_schemad_figures_the_figure_and_the_report(
    ten: Path, ten_validated: tuple[Path, Result]
) -> None:
    out, result = ten_validated
    assert result.exit_code == 0, result.output
    assert result.stdout == ""
    lines = result.stderr.splitlines()
    assert [line.split(":")[0] for line in lines] == ["validate"] * 4
    assert "5 folds of 10 demonstrations, 15 fits" in lines[0]
    doc = read_validation(out / "validation.json")  # checks the schema
    assert doc["keypoints"] == {"path": str(ten), "sha256": sha256_of(ten)}
    assert doc["parameters"]["fractions"] == [0.25, 0.75, 1.0]
    assert (doc["demonstrations"], doc["groups"]) == (10, 10)
    assert (out / "validation.png").read_bytes().startswith(b"\x89PNG")
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "data:image/png;base64," in html
    assert doc["keypoints"]["sha256"] in html


def test_every_demonstration_is_held_out_exactly_once(
    ten: Path, ten_validated: tuple[Path, Result]
) -> None:
    doc = read_validation(ten_validated[0] / "validation.json")
    held = [d for fold in doc["folds"] for d in fold["held_out"]]
    demos = sorted(read_keypoints(ten)["demo_id"].unique())
    assert sorted(held) == demos
    assert [f["training"] for f in doc["folds"]] == [8] * 5
    curve = doc["learning_curve"]
    assert [p["fraction"] for p in curve] == [0.25, 0.75, 1.0]
    assert [p["training"] for p in curve] == [[2] * 5, [6] * 5, [8] * 5]
    assert curve[-1]["overall"] == doc["overall"]


def crisp_checks(
    table: pd.DataFrame, held_out: list[str], sttcs: Sequence[tuple[str, str, str]], eps: float
) -> tuple[int, int, int]:
    """(checked, violated, unclassified) of ``sttcs``, classifying each observation pair
    of the held-out demonstrations from its intervals, in integer nanoseconds."""
    checked = violated = unclassified = 0
    for demo in held_out:
        rows = table[table["demo_id"] == demo]
        for a1, relation, a2 in sttcs:
            first = rows[rows["action"] == a1][["start_ns", "end_ns"]].to_numpy().tolist()
            second = rows[rows["action"] == a2][["start_ns", "end_ns"]].to_numpy().tolist()
            for (s1, e1), (s2, e2) in itertools.product(first, second):
                try:
                    found = classify(s1, e1, s2, e2, eps * NS_PER_S)
                except ValueError:
                    unclassified += 1
                    continue
                checked += 1
                violated += found != relation
    return checked, violated, unclassified


def within(table: pd.DataFrame, held_out: list[str], ssttcs: list[Any]) -> tuple[int, int, int]:
    """(differences, within 1 std, within 2 std) of the SSTTCs on held-out intervals."""
    ends = {"start": "start_ns", "end": "end_ns"}
    n = one = two = 0
    for demo in held_out:
        rows = table[table["demo_id"] == demo]
        for s in ssttcs:
            k1, k2 = (ends[k] for k in s.keypoints.split("-"))
            first = rows[rows["action"] == s.a1][k1].tolist()
            second = rows[rows["action"] == s.a2][k2].tolist()
            for t1, t2 in itertools.product(first, second):
                off = abs((t1 - t2) / NS_PER_S - s.mean)
                n, one, two = n + 1, one + (off <= s.std), two + (off <= 2 * s.std)
    return n, one, two


def test_the_held_out_figures_are_those_of_each_fold_model_on_its_intervals(
    ten: Path, ten_validated: tuple[Path, Result]
) -> None:
    doc = read_validation(ten_validated[0] / "validation.json")
    table = read_keypoints(ten)
    for fold in doc["folds"]:
        training = table[~table["demo_id"].isin(fold["held_out"])]
        model = pipeline.learn(training).constraints  # fit + infer, as the stage does
        assert fold["sttcs"] == len(model.sttcs)
        sttcs = [(c.a1, c.relation, c.a2) for c in model.sttcs]
        v = fold["violations"]
        expected = crisp_checks(table, fold["held_out"], sttcs, 0.1)
        assert (v["checked"], v["violated"], v["unclassified"]) == expected
        c = fold["calibration"]
        got = (c["differences"], c["within_1_std"], c["within_2_std"])
        assert got == within(table, fold["held_out"], list(model.ssttcs))
    total = doc["overall"]["violations"]
    assert total["checked"] == sum(f["violations"]["checked"] for f in doc["folds"])
    assert total["rate"] == total["violated"] / total["checked"]
    per_sttc = sum(s["violations"]["violated"] for s in doc["sttcs"])
    assert per_sttc == total["violated"]


def test_the_python_api_gives_the_cli_figures(
    ten: Path, ten_validated: tuple[Path, Result]
) -> None:
    doc = read_validation(ten_validated[0] / "validation.json")
    found = pipeline.validate(read_keypoints(ten), folds=5, fractions=(1.0,))
    assert len(found.curve) == 1
    final = found.final
    assert dataclasses.asdict(final.violations) == {
        k: doc["overall"]["violations"][k] for k in ("checked", "violated", "unclassified")
    }
    assert final.calibration.within_2 == doc["overall"]["calibration"]["within_2_std"]


def test_identical_demonstrations_predict_each_other_exactly(
    cli: Cli, demos: list[Observation], tmp_path: Path
) -> None:
    keypoints = keypoints_of(tmp_path / "labels", demos)
    out = tmp_path / "out"
    result = cli("validate", keypoints, "-o", out, "--folds", "3", "--fractions", "1")
    assert result.exit_code == 0, result.output
    doc = read_validation(out / "validation.json")
    overall = doc["overall"]
    assert overall["violations"]["violated"] == 0
    assert overall["violations"]["checked"] > 0
    assert overall["component_calibration"]["share_within_1_std"] == 1.0
    # Both hands retreat: a pair with "retreat" has two differences a demonstration, one
    # per retreat, and its GMM one component for each; every other SSTTC takes them all.
    for ssttc in doc["ssttcs"]:
        expected = 0.5 if "retreat" in (ssttc["a1"], ssttc["a2"]) else 1.0
        assert ssttc["calibration"]["share_within_1_std"] == expected, ssttc
    first = (out / "validation.json").read_bytes()
    again = cli("validate", keypoints, "-o", out, "--folds", "3", "--fractions", "1")
    assert again.exit_code == 0
    assert (out / "validation.json").read_bytes() == first  # the same bytes

    # An error afterwards leaves the folder as it was.
    assert error_line(cli("validate", keypoints, "-o", out, "--folds", "4"))
    assert (out / "validation.json").read_bytes() == first


def test_groups_are_held_out_whole(cli: Cli, tmp_path: Path) -> None:
    subjects = {f"demo_{i:03d}": f"s{i % 3}_take{i}" for i in range(1, 10)}
    renamed = [dataclasses.replace(o, demo_id=subjects[o.demo_id]) for o in sampled(9, seed=5)]
    keypoints = keypoints_of(tmp_path / "labels", renamed)
    out = tmp_path / "out"
    args = ("--folds", "3", "--fractions", "1", "--group-by", r"^(?P<group>s\d)_")
    result = cli("validate", keypoints, "-o", out, *args)
    assert result.exit_code == 0, result.output
    doc = read_validation(out / "validation.json")
    assert doc["groups"] == 3
    held = sorted({d.split("_")[0] for d in fold["held_out"]} for fold in doc["folds"])
    assert held == [{"s0"}, {"s1"}, {"s2"}]
    assert [len(f["held_out"]) for f in doc["folds"]] == [3, 3, 3]


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (
            ("--folds", "5"),
            (
                "3 demonstrations (ignoring idle, unknown), fewer than the 5 folds: pass a "
                "smaller --folds"
            ),
        ),
        (
            ("--folds", "2", "--group-by", "demo"),
            (
                "1 group (--group-by) (ignoring idle, unknown), fewer than the 2 folds: pass a "
                "smaller --folds"
            ),
        ),
        (
            ("--group-by", "demo_0(?P<group>[12])", "--folds", "2"),
            "--group-by 'demo_0(?P<group>[12])': demonstration 'demo_03' does not match it",
        ),
    ],
    ids=["fewer-demos-than-folds", "fewer-groups-than-folds", "a-demo-the-regex-misses"],
)
def test_input_that_cannot_be_cross_validated_is_one_line_naming_the_file(
    cli: Cli, demos: list[Observation], tmp_path: Path, args: tuple[str, ...], expected: str
) -> None:
    keypoints = keypoints_of(tmp_path / "labels", demos)
    line = error_line(cli("validate", keypoints, "-o", tmp_path / "out", *args))
    assert line == f"error: {keypoints}: {expected}"
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (("--folds", "1"), "--folds must be at least 2, got 1"),
        (("--group-by", "("), "--group-by '(' is not a regular expression"),
        (("--fractions", "0.5,x"), "--fractions takes numbers in (0, 1]"),
        (("--fractions", "0,1"), "--fractions must lie in (0, 1], got [0.0, 1.0]"),
        (("--tau", "2"), "--tau must lie in [0, 1], got 2.0"),
    ],
)
def test_bad_options_are_one_error_line(
    cli: Cli, tmp_path: Path, args: tuple[str, ...], expected: str
) -> None:
    table = tmp_path / "never-read.parquet"  # options are checked before the input is read
    table.write_text("not a table")
    line = error_line(cli("validate", table, "-o", tmp_path / "out", *args))
    assert line.startswith(f"error: {expected}")
    assert not (tmp_path / "out").exists()


def test_a_missing_table_is_named(cli: Cli, tmp_path: Path) -> None:
    missing = tmp_path / "none.parquet"
    line = error_line(cli("validate", missing, "-o", tmp_path / "out"))
    assert line.startswith(f"error: {missing}: ")


def test_validation_json_is_held_to_its_schema_both_ways(
    ten_validated: tuple[Path, Result], tmp_path: Path
) -> None:
    doc = read_validation(ten_validated[0] / "validation.json")
    broken = json.loads(json.dumps(doc))
    broken["overall"]["violations"]["rate"] = 1.5
    with pytest.raises(ValueError, match="overall/violations/rate"):
        write_validation(broken, tmp_path / "validation.json")
    assert not (tmp_path / "validation.json").exists()
    (tmp_path / "validation.json").write_text(json.dumps(broken), encoding="utf-8")
    with pytest.raises(InputError, match="overall/violations/rate"):
        read_validation(tmp_path / "validation.json")
