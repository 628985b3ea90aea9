"""The report stage on a small real pipeline: CSV -> extract -> APKM -> constraints.

The keypoint table and the APKM are made with the real stages and writers; the
constraints and the truth are written by hand, so that every score is known:

* TP: hold cup contains pour milk, approach cup meets lift cup, place cup before retreat;
* FP: lift cup meets hold cup (the truth has before: also an FN), lift milk before pour
  milk, approach cup before hold cup (entailed: approach cup meets lift cup before hold
  cup);
* FN: lift cup before hold cup, place milk before retreat;
* ambiguous: approach milk meets lift milk.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest
from conftest import pouring_demo
from typer.testing import Result

from pipeline.errors import InputError, UsageError
from pipeline.io.apkm import write_apkm
from pipeline.io.constraints import write_constraints
from pipeline.io.digest import sha256_of
from pipeline.io.keypoints import read_keypoints
from pipeline.io.truth import write_truth
from pipeline.io.writers import write_csv
from pipeline.model.apkm import APKM, FitParameters, fit_apkm
from pipeline.model.constraints.task import (
    SSTTC,
    STTC,
    Dropped,
    InferParameters,
    PairDegrees,
    TaskConstraints,
)
from pipeline.model.evaluation.truth import Ambiguous, Truth, TruthConstraint
from pipeline.model.relations.allen import Relation
from pipeline.model.relations.fuzzy import allen_degrees
from pipeline.model.timebase import NS_PER_S
from pipeline.stages.extract import extract
from pipeline.stages.report import report

Cli = Callable[..., Result]

S = NS_PER_S
SUBTASKS = (
    ("approach cup", "hold cup", "lift cup", "pour milk"),
    ("approach milk", "lift milk"),
    ("place cup",),
    ("place milk",),
    ("retreat",),
)
PRECEDENCES = ((1, 0), (2, 4))
INFERRED: tuple[tuple[str, Relation, str, float], ...] = (
    ("hold cup", "contains", "pour milk", 0.95),
    ("approach cup", "meets", "lift cup", 0.9),
    ("lift cup", "meets", "hold cup", 0.88),
    ("approach milk", "meets", "lift milk", 0.87),
    ("lift milk", "before", "pour milk", 0.8),
    ("approach cup", "before", "hold cup", 0.75),
    ("place cup", "before", "retreat", 0.7),
)


@dataclass(frozen=True)
class Pipeline:
    keypoints: Path
    apkm_path: Path
    apkm: APKM
    constraints: Path
    truth: Path


def fit(keypoints: Path) -> APKM:
    table = read_keypoints(keypoints)
    origin = table.groupby("demo_id")["start_ns"].transform("min")
    start = (table["start_ns"] - origin).to_numpy(np.int64) / S
    end = (table["end_ns"] - origin).to_numpy(np.int64) / S
    return fit_apkm(table["demo_id"].tolist(), table["action"].tolist(), start, end)


def constraints_of(apkm: APKM) -> TaskConstraints:
    return TaskConstraints(
        actions=apkm.actions,
        relations=tuple(
            PairDegrees(a1, a2, allen_degrees(p, 0.1)) for (a1, a2), p in apkm.pairs.items()
        ),
        sttcs=tuple(STTC(*c) for c in INFERRED),
        dropped=(
            Dropped(
                STTC("hold cup", "equals", "pour milk", 0.4),
                (STTC("hold cup", "contains", "pour milk", 0.95),),
            ),
        ),
        subtasks=SUBTASKS,
        subtask_precedences=PRECEDENCES,
        ssttcs=(
            SSTTC("hold cup", "pour milk", "contains", "start-start", -0.5, 0.05, 1.0, 3),
            SSTTC("hold cup", "pour milk", "contains", "end-end", 0.5, 0.04, 1.0, 3),
        ),
        durations=dict(apkm.durations),
        parameters=InferParameters(0.1, 0.5, "apkm"),
    )


def truth_of(apkm: APKM) -> Truth:
    sttcs: list[tuple[str, Relation, str]] = [
        ("hold cup", "contains", "pour milk"),
        ("approach cup", "meets", "lift cup"),
        ("lift cup", "before", "hold cup"),
        ("place cup", "before", "retreat"),
        ("place milk", "before", "retreat"),
    ]
    return Truth(
        task="pouring",
        actions=apkm.actions,
        sttcs=tuple(TruthConstraint(a1, r, a2, "specified") for a1, r, a2 in sttcs),
        ambiguous=(Ambiguous("approach milk", "meets", "lift milk", 0.9),),
        subtasks=SUBTASKS,
        subtask_names=("pour", "reach milk", "put cup", "put milk", "leave"),
        subtask_precedences=PRECEDENCES,
    )


def digest_of(ref: str, beside: Path) -> str:
    """The SHA-256 of a recorded input (relative ones beside ``beside``), zeros if missing."""
    path = beside.parent / ref
    return sha256_of(path) if path.is_file() else "0" * 64


def write_model(path: Path, model: TaskConstraints, apkm_ref: str) -> Path:
    write_constraints(model, path, {"path": apkm_ref, "sha256": digest_of(apkm_ref, path)})
    return path


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory: pytest.TempPathFactory) -> Pipeline:
    root = tmp_path_factory.mktemp("pipeline")
    (root / "csv").mkdir()
    observations = [
        obs
        for i, demo_id in enumerate(("demo_01", "demo_02", "demo_03"))
        for obs in pouring_demo(demo_id, 1_700_000_000 * S + i * 20 * S + i * S // 7)
    ]
    write_csv(root / "csv" / "labels.csv", observations)
    keypoints = extract([root / "csv"], root / "keypoints.parquet", show_progress=False).output
    apkm = fit(keypoints)
    apkm_path = root / "apkm.json"
    write_apkm(apkm, apkm_path, {"path": str(keypoints), "sha256": sha256_of(keypoints)})
    constraints = root / "constraints.json"
    write_constraints(
        constraints_of(apkm), constraints, {"path": str(apkm_path), "sha256": sha256_of(apkm_path)}
    )
    truth = root / "truth.json"
    write_truth(truth_of(apkm), truth)
    return Pipeline(keypoints, apkm_path, apkm, constraints, truth)


@pytest.fixture(scope="module")
def full(pipeline: Pipeline, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The report with a truth, default pairs and timelines."""
    out = tmp_path_factory.mktemp("report")
    report(pipeline.constraints, out, pipeline.truth)
    return out


def row(*cells: str) -> str:
    return "".join(f"<td>{c}</td>" for c in cells)


def test_report_is_one_self_contained_html_file(full: Path) -> None:
    page = (full / "report.html").read_text(encoding="utf-8")
    assert "http" not in page
    assert "<script" not in page
    assert "<link" not in page
    sources = re.findall(r'src="([^"]*)"', page)
    assert len(sources) == 8  # graph, matrix, four GMM panels, timelines, plan
    assert all(s.startswith("data:image/png;base64,") for s in sources)
    assert "url(" not in page


def test_report_lists_the_sttcs_with_their_scores(full: Path) -> None:
    page = (full / "report.html").read_text(encoding="utf-8")
    verdicts = ["TP", "TP", "FP", "ambiguous", "FP", "entailed FP", "TP"]
    truths = ["contains", "meets", "before", "meets (ambiguous)", "", "", "before"]
    for (a1, r, a2, degree), verdict, truth in zip(INFERRED, verdicts, truths, strict=True):
        cells = f'<td>{a1}</td><td>{r}</td><td>{a2}</td><td class="num">{degree:.3f}</td>'
        cls = verdict.replace(" ", "-")
        assert f'<tr class="{cls}">{cells}<td>{verdict}</td><td>{truth}</td></tr>' in page
    assert row("place milk", "before", "retreat") in page  # a false negative
    assert "conflicts with" in page
    assert "hold cup contains pour milk" in page  # the dropped candidate's conflict
    assert "-0.500 ± 0.050" in page  # an SSTTC
    assert "precision" in page
    assert '<td class="num">0.500</td>' in page


def test_metrics_json_holds_the_score_and_the_counts(full: Path, pipeline: Pipeline) -> None:
    metrics = json.loads((full / "metrics.json").read_text(encoding="utf-8"))
    # Paths relative to metrics.json's folder.
    assert metrics["truth"]["sha256"] == sha256_of(pipeline.truth)
    assert (full / metrics["truth"]["path"]).resolve() == pipeline.truth.resolve()
    assert (full / metrics["constraints"]["path"]).resolve() == pipeline.constraints.resolve()
    assert metrics["constraints"]["sha256"] == sha256_of(pipeline.constraints)
    assert (metrics["tp"], metrics["fp"], metrics["fn"]) == (3, 3, 2)
    assert metrics["precision"] == pytest.approx(0.5)
    assert metrics["recall"] == pytest.approx(0.6)
    assert metrics["entailed_false_positives"] == [
        {"a1": "approach cup", "relation": "before", "a2": "hold cup"}
    ]
    assert metrics["ambiguous"] == [
        {"a1": "approach milk", "relation": "meets", "a2": "lift milk"}
    ]
    assert metrics["correct_scenario"] is True
    assert metrics["counts"] == {
        "actions": 9,
        "sttcs": 7,
        "dropped": 1,
        "subtasks": 5,
        "subtask_precedences": 2,
        "merged_subtasks": 0,
        "ssttcs": 2,
    }


def test_report_saves_each_picture_beside_the_html(full: Path) -> None:
    names = sorted(p.name for p in full.glob("*.png"))
    assert names == [
        "gmm_approach_cup__lift_cup.png",
        "gmm_approach_milk__lift_milk.png",
        "gmm_hold_cup__pour_milk.png",
        "gmm_lift_cup__hold_cup.png",
        "graph.png",
        "matrix.png",
        "plan.png",
        "timeline.png",
    ]
    assert all(p.read_bytes().startswith(b"\x89PNG") for p in full.glob("*.png"))


@pytest.mark.slow
def test_same_inputs_give_the_same_bytes(full: Path, pipeline: Pipeline, tmp_path: Path) -> None:
    report(pipeline.constraints, tmp_path, pipeline.truth)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in full.iterdir())
    for path in full.iterdir():
        assert (tmp_path / path.name).read_bytes() == path.read_bytes(), path.name


def test_without_a_truth_metrics_say_so(pipeline: Pipeline, tmp_path: Path) -> None:
    result = report(pipeline.constraints, tmp_path, pairs=[("pour milk", "hold cup")], demos=1)
    assert result.score is None
    metrics = json.loads(result.metrics.read_text(encoding="utf-8"))
    assert metrics["truth"] is None
    assert "precision" not in metrics
    page = result.html.read_text(encoding="utf-8")
    assert "Metrics" not in page
    assert (tmp_path / "gmm_pour_milk__hold_cup.png").is_file()
    assert "The first 1 demonstrations" in page


def test_a_missing_apkm_leaves_its_pictures_out_and_says_so(
    pipeline: Pipeline, tmp_path: Path
) -> None:
    model = constraints_of(pipeline.apkm)
    constraints = write_model(tmp_path / "constraints.json", model, "nowhere/apkm.json")
    result = report(constraints, tmp_path / "out", pipeline.truth)
    assert len(result.notes) == 1
    assert "'nowhere/apkm.json'" in result.notes[0]
    page = result.html.read_text(encoding="utf-8")
    assert "records its APKM as &#x27;nowhere/apkm.json&#x27;: not found beside it" in page
    assert [p.name for p in result.pictures] == ["graph.png", "matrix.png", "plan.png"]
    assert json.loads(result.metrics.read_text(encoding="utf-8"))["tp"] == 3


def test_relative_inputs_are_found_beside_the_file_that_records_them(
    pipeline: Pipeline, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = tmp_path / "build"
    folder.mkdir()
    (folder / "keypoints.parquet").write_bytes(pipeline.keypoints.read_bytes())
    digest = sha256_of(pipeline.keypoints)
    write_apkm(
        pipeline.apkm, folder / "apkm.json", {"path": "keypoints.parquet", "sha256": digest}
    )
    constraints = write_model(
        folder / "constraints.json", constraints_of(pipeline.apkm), "apkm.json"
    )
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    result = report(constraints, tmp_path / "out", pairs=[("hold cup", "pour milk")], demos=2)
    assert result.notes == ()
    names = [p.name for p in result.pictures]
    assert names == [
        "graph.png",
        "matrix.png",
        "gmm_hold_cup__pour_milk.png",
        "timeline.png",
        "plan.png",
    ]


def test_a_changed_apkm_is_noted(pipeline: Pipeline, tmp_path: Path) -> None:
    constraints = tmp_path / "constraints.json"
    write_constraints(
        constraints_of(pipeline.apkm),
        constraints,
        {"path": str(pipeline.apkm_path), "sha256": "0" * 64},
    )
    result = report(constraints, tmp_path / "out", pairs=[("hold cup", "pour milk")], demos=0)
    assert len(result.notes) == 1
    assert "has changed" in result.notes[0]


def test_a_corrupted_constraints_file_is_an_input_error(
    pipeline: Pipeline, tmp_path: Path
) -> None:
    broken = tmp_path / "constraints.json"
    broken.write_bytes(pipeline.constraints.read_bytes()[:200])
    with pytest.raises(InputError, match=r"constraints\.json: not a JSON file"):
        report(broken, tmp_path / "out")
    assert not (tmp_path / "out").exists()
    with pytest.raises(InputError, match="no such file"):
        report(tmp_path / "missing.json", tmp_path / "out")


def test_a_contradictory_truth_is_an_input_error(pipeline: Pipeline, tmp_path: Path) -> None:
    truth = truth_of(pipeline.apkm)
    contradiction = TruthConstraint("approach cup", "after", "hold cup", "specified")
    write_truth(replace(truth, sttcs=(*truth.sttcs, contradiction)), tmp_path / "truth.json")
    with pytest.raises(InputError, match=r"truth\.json: the truth's STTCs contradict"):
        report(pipeline.constraints, tmp_path / "out", tmp_path / "truth.json")


def test_a_pair_without_an_apkm_is_a_usage_error(pipeline: Pipeline, tmp_path: Path) -> None:
    with pytest.raises(UsageError, match=r"no APKM of \('hold cup', 'teleport'\)"):
        report(pipeline.constraints, tmp_path / "out", pairs=[("hold cup", "teleport")])
    assert not (tmp_path / "out").exists()


def test_text_is_escaped_for_html(tmp_path: Path) -> None:
    model = TaskConstraints(
        actions=("<b>", "a&b"),
        relations=(),
        sttcs=(STTC("<b>", "after", "a&b", 0.8),),
        dropped=(),
        subtasks=(("<b>",), ("a&b",)),
        subtask_precedences=((1, 0),),
        ssttcs=(),
        # A label the fit ignored is text of the user's in the parameters table.
        parameters=InferParameters(0.1, 0.5, "apkm", FitParameters(ignore=("<script>",))),
    )
    constraints = write_model(tmp_path / "constraints.json", model, "missing.json")
    page = report(constraints, tmp_path / "out").html.read_text(encoding="utf-8")
    assert "<b>" not in page
    assert "<script>" not in page
    assert "&lt;script&gt;" in page
    assert row("&lt;b&gt;", "after", "a&amp;b", "0.800") in page.replace(' class="num"', "")


def test_report_shows_the_plan_of_all_actions(full: Path) -> None:
    html = (full / "report.html").read_text(encoding="utf-8")
    plan = html[html.index("<h2>Plan</h2>") :]
    assert "STTCs held" in plan
    # hold cup contains pour milk: pouring starts 0.5 s after the cup is held.
    assert "<td>hold cup</td>" in plan
    assert "<td>pour milk</td>" in plan


def test_a_model_without_a_plan_is_reported_with_the_reason(
    pipeline: Pipeline, tmp_path: Path
) -> None:
    model = constraints_of(pipeline.apkm)
    # Pouring that lasts longer than holding the cup it goes into can have no plan.
    hold = model.durations["hold cup"]
    durations = dict(model.durations)
    durations["pour milk"] = replace(durations["pour milk"], min=hold.max + 1, max=hold.max + 2)
    constraints = write_model(
        tmp_path / "constraints.json", replace(model, durations=durations), "apkm.json"
    )
    result = report(constraints, tmp_path / "out")
    html = result.html.read_text(encoding="utf-8")
    assert "No plan of all actions: no plan: constraints conflict:" in html
    assert "hold cup contains pour milk" in html
    assert "plan.png" not in [p.name for p in result.pictures]


# --- inputs recorded relative to each artefact, followed from any working folder ---------


def succeeded(result: Result) -> list[str]:
    """The stderr lines of a run that succeeded with nothing on stdout."""
    assert result.exit_code == 0, result.output
    assert result.stdout == ""
    return result.stderr.splitlines()


def built_in(cli: Cli, root: Path, monkeypatch: pytest.MonkeyPatch, demos: int = 3) -> Path:
    """Run extract, fit and infer in ``root`` with relative paths, as ``make`` does."""
    monkeypatch.chdir(root)
    observations = [
        obs
        for i in range(demos)
        for obs in pouring_demo(f"demo_{i:02d}", 1_700_000_000 * S + i * 20 * S + i * S // 7)
    ]
    Path("rec").mkdir(exist_ok=True)
    write_csv(Path("rec/labels.csv"), observations)
    build = Path("build/pouring")
    succeeded(cli("extract", "rec", "-o", build / "keypoints.parquet"))
    succeeded(cli("fit", build / "keypoints.parquet", "-o", build / "apkm.json"))
    succeeded(cli("infer", build / "apkm.json", "-o", build / "constraints.json"))
    return root / build


def pictures_of(page: str) -> list[str]:
    return re.findall(r"<figcaption>[^<]*\(<code>([^<]*)</code>\)</figcaption>", page)


@pytest.mark.slow
def test_a_report_from_another_folder_finds_the_apkm_and_the_keypoints(
    cli: Cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    build = built_in(cli, tmp_path, monkeypatch)
    # Each artefact records its input relative to its own folder.
    apkm_doc = json.loads((build / "apkm.json").read_text(encoding="utf-8"))
    assert apkm_doc["input"]["path"] == "keypoints.parquet"
    constraints_doc = json.loads((build / "constraints.json").read_text(encoding="utf-8"))
    assert constraints_doc["input"]["path"] == "apkm.json"
    recordings = read_keypoints(build / "keypoints.parquet").attrs["ttm.inputs"]
    assert [r["path"] for r in recordings] == ["../../rec/labels.csv"]

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    lines = succeeded(cli("report", "../build/pouring/constraints.json", "-o", "out"))
    assert [x for x in lines if "note:" in x] == []
    page = (elsewhere / "out" / "report.html").read_text(encoding="utf-8")
    shown = pictures_of(page)
    assert [p for p in shown if p.startswith("gmm_")] != []
    assert "timeline.png" in shown
    assert "The first 3 demonstrations" in page
    metrics = json.loads((elsewhere / "out" / "metrics.json").read_text(encoding="utf-8"))
    assert metrics["constraints"]["path"] == "../../build/pouring/constraints.json"


@pytest.mark.slow
def test_a_changed_or_moved_input_is_one_line_on_stderr_and_in_the_page(
    cli: Cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    build = built_in(cli, tmp_path, monkeypatch)
    # The keypoint table made anew from other demonstrations after the fit.
    write_csv(Path("rec/labels.csv"), pouring_demo("demo_99", 1_700_000_000 * S))
    succeeded(cli("extract", "rec", "-o", build / "keypoints.parquet"))
    monkeypatch.chdir(tmp_path / "rec")
    lines = succeeded(cli("report", build / "constraints.json", "-o", tmp_path / "changed"))
    notes = [x for x in lines if x.startswith("report: note: ")]
    assert len(notes) == 1
    assert f"{build / 'keypoints.parquet'}, the keypoint table {build / 'apkm.json'}" in notes[0]
    assert "has changed since (sha256 " in notes[0]
    page = (tmp_path / "changed" / "report.html").read_text(encoding="utf-8")
    assert "the keypoint table" in page
    assert "has changed since" in page
    assert "timeline.png" in pictures_of(page)  # drawn anyway, with the warning

    # The APKM moved away from its constraints.
    (build / "apkm.json").rename(build.parent / "apkm.json")
    lines = succeeded(cli("report", build / "constraints.json", "-o", tmp_path / "moved"))
    notes = [x for x in lines if x.startswith("report: note: ")]
    expected = (
        f"report: note: {build / 'constraints.json'} records its APKM as 'apkm.json': not "
        f"found beside it ({build / 'apkm.json'}) nor from the working folder; no GMMs and "
        "no timelines"
    )
    assert notes == [expected]
    page = (tmp_path / "moved" / "report.html").read_text(encoding="utf-8")
    assert "records its APKM as &#x27;apkm.json&#x27;: not found beside it" in page
    assert pictures_of(page) == ["graph.png", "matrix.png", "plan.png"]


@pytest.mark.slow
def test_artefacts_that_record_paths_from_the_working_folder_are_still_followed(
    cli: Cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    build = built_in(cli, tmp_path, monkeypatch)
    # As earlier versions wrote them: paths from the folder the commands ran in.
    apkm_doc = json.loads((build / "apkm.json").read_text(encoding="utf-8"))
    apkm_doc["input"]["path"] = "build/pouring/keypoints.parquet"
    (build / "apkm.json").write_text(json.dumps(apkm_doc), encoding="utf-8")
    constraints_doc = json.loads((build / "constraints.json").read_text(encoding="utf-8"))
    constraints_doc["input"] = {
        "path": "build/pouring/apkm.json",
        "sha256": sha256_of(build / "apkm.json"),
    }
    (build / "constraints.json").write_text(json.dumps(constraints_doc), encoding="utf-8")
    lines = succeeded(cli("report", "build/pouring/constraints.json", "-o", "out"))
    assert [x for x in lines if "note:" in x] == []
    shown = pictures_of((tmp_path / "out" / "report.html").read_text(encoding="utf-8"))
    assert "timeline.png" in shown
    assert [p for p in shown if p.startswith("gmm_")] != []
