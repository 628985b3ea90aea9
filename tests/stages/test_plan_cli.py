"""``ttm-pipe plan`` on the bundled pouring benchmark: files, round trip, errors.

The model is learned once per module from ``sample_logs/pouring/mcap`` by the real
stages (extract, fit, infer). The round trip writes the plan as MCAP, reads it back with
``extract`` and learns it again with the crisp baseline (``infer --method symbolic``):
one demonstration gives every pair its crisp relation with degree 1, so every STTC of
the plan must come back with the same relation.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from conftest import error_line
from jsonschema import Draft202012Validator
from typer.testing import Result

from pipeline.io.constraints import read_constraints, write_constraints
from pipeline.io.keypoints import read_keypoints
from pipeline.io.plan import read_plan
from pipeline.model.apkm import DurationStats
from pipeline.model.constraints.task import SSTTC, STTC, InferParameters, TaskConstraints
from pipeline.model.planning.plan import ssttcs_within_one_std
from pipeline.model.relations.allen import converse
from pipeline.model.timebase import NS_PER_S
from pipeline.stages.extract import extract
from pipeline.stages.fit import fit
from pipeline.stages.infer import InferOptions, infer
from pipeline.stages.report import report

Cli = Callable[..., Result]
ROOT = Path(__file__).resolve().parents[2]
PREVIOUS = b"the plan of an earlier run\n"


@pytest.fixture(scope="module")
def pouring(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``constraints.json`` of the pouring benchmark."""
    folder = tmp_path_factory.mktemp("pouring")
    extract([ROOT / "sample_logs" / "pouring" / "mcap"], folder / "k.parquet", show_progress=False)
    fit(folder / "k.parquet", folder / "apkm.json", show_progress=False)
    infer(folder / "apkm.json", folder / "constraints.json")
    return folder / "constraints.json"


def valid_plan(path: Path) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    schema = json.loads((ROOT / "schemas" / "plan.schema.json").read_text(encoding="utf-8"))
    assert [e.message for e in Draft202012Validator(schema).iter_errors(doc)] == []
    return doc


def test_plan_writes_a_valid_plan_of_every_action(cli: Cli, pouring: Path, tmp_path: Path) -> None:
    out = tmp_path / "plan.json"
    result = cli("plan", pouring, "-o", out)
    assert result.exit_code == 0, result.output
    assert result.stdout == ""
    assert "plan: 10 actions" in result.stderr
    doc = valid_plan(out)
    model = read_constraints(pouring)
    assert sorted(a["action"] for a in doc["actions"]) == list(model.actions)
    assert len(doc["sttcs"]) == len(model.sttcs)
    hands = {a["action"]: a["hand"] for a in doc["actions"]}
    assert {a for a, h in hands.items() if h == "left"} == {
        f"{verb} cup" for verb in ("approach", "lift", "hold", "place", "retreat")
    }
    assert (out.parent / doc["input"]["path"]).resolve() == pouring.resolve()  # beside plan.json
    assert read_plan(out).actions == tuple(
        sorted(read_plan(out).actions, key=lambda a: (a.start, a.hand, a.action))
    )


def test_the_showcase_pair_is_synchronised_by_its_ssttcs(
    cli: Cli, pouring: Path, tmp_path: Path
) -> None:
    out = tmp_path / "plan.json"
    assert cli("plan", pouring, "-o", out, "--actions", "hold cup, pour milk").exit_code == 0
    plan = read_plan(out)
    hold, pour = plan.action("hold cup"), plan.action("pour milk")
    model = read_constraints(pouring)
    ss, ee = (
        next(s for s in model.ssttcs if s.a1 == "hold cup" and s.keypoints == k)
        for k in ("start-start", "end-end")
    )
    # About 0.5 s between the starts and between the ends, as learned.
    assert hold.start - pour.start == pytest.approx(ss.mean, abs=1e-6)
    assert hold.end - pour.end == pytest.approx(ee.mean, abs=1e-6)
    assert 0.4 < pour.start - hold.start < 0.6
    assert 0.4 < hold.end - pour.end < 0.6
    assert (hold.hand, pour.hand) == ("left", "right")
    assert hold.start == 0.0


def test_a_plan_read_back_by_extract_gives_back_its_relations(
    cli: Cli, pouring: Path, tmp_path: Path
) -> None:
    out, mcap = tmp_path / "plan.json", tmp_path / "plan.mcap"
    result = cli("plan", pouring, "-o", out, "--mcap", mcap, "--origin", "1700000000")
    assert result.exit_code == 0, result.output
    plan = read_plan(out)
    extract([mcap], tmp_path / "k.parquet", show_progress=False)
    table = read_keypoints(tmp_path / "k.parquet")
    assert set(table["demo_id"]) == {"plan"}
    for a in plan.actions:
        [row] = table[table["action"] == a.action].itertuples()
        assert row.hand == a.hand
        assert row.start_ns == 1_700_000_000 * NS_PER_S + round(a.start * NS_PER_S)
    fit(tmp_path / "k.parquet", tmp_path / "apkm.json", show_progress=False)
    learned = infer(tmp_path / "apkm.json", tmp_path / "c.json", InferOptions(method="symbolic"))
    found = {(c.a1, c.a2): c.relation for c in learned.model.sttcs}
    found |= {(a2, a1): converse(r) for (a1, a2), r in found.items()}
    assert plan.sttcs
    for c in plan.sttcs:
        assert found[(c.a1, c.a2)] == c.relation, c


def test_the_timeline_and_the_plan_are_the_same_bytes_every_run(
    cli: Cli, pouring: Path, tmp_path: Path
) -> None:
    runs = []
    for k in range(2):
        out, png = tmp_path / f"plan{k}.json", tmp_path / f"plan{k}.png"
        assert cli("plan", pouring, "-o", out, "--timeline", png).exit_code == 0
        runs.append((out.read_bytes(), png.read_bytes()))
    assert runs[0] == runs[1]
    assert runs[0][1].startswith(b"\x89PNG")


def test_durations_that_cannot_fit_name_the_conflict_and_write_nothing(
    cli: Cli, pouring: Path, tmp_path: Path
) -> None:
    out, mcap = tmp_path / "plan.json", tmp_path / "plan.mcap"
    out.write_bytes(PREVIOUS)
    args = ("--actions", "hold cup,pour milk", "--duration", "pour milk=5.5", "--mcap", mcap)
    line = error_line(cli("plan", pouring, "-o", out, *args))
    assert line.startswith(f"error: {pouring}: no plan: constraints conflict: ")
    assert "hold cup contains pour milk" in line
    assert "duration of pour milk in [5.500, 5.500] s (requested)" in line
    assert "duration of hold cup in [" in line
    assert out.read_bytes() == PREVIOUS
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.json"]


def test_hands_that_cannot_both_hold_and_pour_name_the_conflict(
    cli: Cli, pouring: Path, tmp_path: Path
) -> None:
    args = (
        "--actions",
        "hold cup,pour milk",
        "--hand",
        "hold cup=right",
        "--hand",
        "pour milk=right",
    )
    line = error_line(cli("plan", pouring, "-o", tmp_path / "p.json", *args))
    assert "hold cup on the right hand" in line
    assert "pour milk on the right hand" in line


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (("--actions", "hold cup,pour mil"), "no action 'pour mil' in the model"),
        (("--actions", "hold cup,,pour milk"), "--actions takes"),
        (("--duration", "pour milk"), "--duration takes"),
        (("--duration", "pour milk=fast"), "--duration takes"),
        (("--duration", "pour milk=-1"), "must satisfy 0 < least <= greatest"),
        (("--hand", "pour milk=both"), "--hand takes left or right"),
        (("--timeline", "plan.gif"), "--timeline must end in .png, .svg"),
        (("--margin", "-0.1"), "margin must be >= 0"),
    ],
)
def test_bad_options_are_usage_errors(
    cli: Cli, pouring: Path, tmp_path: Path, args: tuple[str, ...], expected: str
) -> None:
    out = tmp_path / "plan.json"
    line = error_line(cli("plan", pouring, "-o", out, *args))
    assert expected in line
    assert not out.exists()


def test_an_unknown_action_names_the_model_file_and_some_of_its_actions(
    cli: Cli, pouring: Path, tmp_path: Path
) -> None:
    out = tmp_path / "plan.json"
    line = error_line(cli("plan", pouring, "-o", out, "--actions", "hold,pour milk,teleport"))
    assert line == (
        f"error: {pouring}: no actions 'hold', 'teleport' in the model; it has 10 actions: "
        "'approach cup', 'approach milk', 'hold cup', 'lift cup', 'lift milk' and 5 more; "
        "did you mean 'hold cup'?"
    )
    assert list(tmp_path.iterdir()) == []


def test_a_missing_or_wrong_model_names_the_file(cli: Cli, tmp_path: Path) -> None:
    wrong = tmp_path / "constraints.json"
    wrong.write_text('{"schema": "apkm/2"}', encoding="utf-8")
    assert "no such file" in error_line(
        cli("plan", tmp_path / "none.json", "-o", tmp_path / "p.json")
    )
    assert str(wrong) in error_line(cli("plan", wrong, "-o", tmp_path / "p.json"))


def test_the_plan_line_and_the_report_count_the_ssttcs_within_one_std_alike(
    cli: Cli, tmp_path: Path
) -> None:
    # The paper's showcase with durations whose means are 1 s further apart than the
    # SSTTCs allow (tests/model/test_plan.py, case (d)): the best plan puts both SSTTCs
    # exactly one std (0.1 s) from their means, up to the floats' rounding.
    hold, pour = "hold cup", "pour milk"
    model = TaskConstraints(
        actions=(hold, pour),
        relations=(),
        sttcs=(STTC(hold, "contains", pour, 1.0),),
        dropped=(),
        subtasks=((hold, pour),),
        subtask_precedences=(),
        ssttcs=(
            SSTTC(hold, pour, "contains", "start-start", -0.5, 0.1, 1.0, 20),
            SSTTC(hold, pour, "contains", "end-end", 0.5, 0.1, 1.0, 20),
        ),
        durations={
            hold: DurationStats(20, 4.5, 0.3, 3.0, 5.0, start=1.0, hands={"left": 20}),
            pour: DurationStats(20, 2.5, 0.4, 1.5, 3.5, start=1.5, hands={"right": 20}),
        },
        parameters=InferParameters(0.1, 0.9, "apkm"),
    )
    constraints = tmp_path / "constraints.json"
    write_constraints(model, constraints, {"path": "apkm.json", "sha256": "0" * 64})
    result = cli("plan", constraints, "-o", tmp_path / "plan.json")
    assert result.exit_code == 0, result.output
    planned = read_plan(tmp_path / "plan.json")
    assert ssttcs_within_one_std(planned) == (2, 2)
    assert ", 2 of 2 SSTTCs within 1 std -> " in result.stderr
    page = report(constraints, tmp_path / "report").html.read_text(encoding="utf-8")
    assert "2 of 2 SSTTC means met within one std" in page
    assert "more than one std from their mean" not in page
