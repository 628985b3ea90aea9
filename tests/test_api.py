"""The Python API: ``pipeline.learn`` and ``TaskModel`` on a hand-made keypoint table.

The task: in each of four demonstrations the left hand approaches a cup, holds it and
places it; the right hand pours milk while the cup is held and retreats while it is
placed, then wipes the table. Times vary by up to 0.1 s between demonstrations. Its
STTCs tie everything but the wiping into one subtask, which comes before the wiping.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
from conftest import S
from typer.testing import Result

import pipeline
from pipeline import TaskModel
from pipeline.errors import InputError, UsageError
from pipeline.io.writers import write_csv
from pipeline.model.actions import Observation
from pipeline.model.relations.allen import RELATIONS, Relation, converse
from pipeline.stages.extract import extract

Cli = Callable[..., Result]

COLUMNS = ["demo_id", "hand", "verb", "object", "start_ns", "end_ns"]
EPOCH_NS = 1_700_000_000 * S
# Per demonstration: shifts (s) of the cup's hand-over, of the end of holding, of the
# start of pouring and of everything the right hand does after pouring.
JITTER = (
    (0.0, 0.0, 0.0, 0.0),
    (0.1, 0.05, -0.1, 0.02),
    (-0.1, -0.05, 0.1, -0.03),
    (0.05, 0.08, 0.05, 0.06),
)
CUP_AND_MILK = ("approach cup", "hold cup", "place cup", "pour milk", "retreat")


def rows() -> list[tuple[str, str, str, str, int, int]]:
    """The observations, in seconds turned into epoch nanoseconds, hand by hand."""
    table = []
    for i, (a, b, c, d) in enumerate(JITTER):
        demo_id, base = f"demo_{i + 1:02d}", EPOCH_NS + i * 30 * S
        for hand, verb, obj, start, end in (
            ("left", "approach", "cup", 0.0, 1.0 + a),
            ("left", "hold", "cup", 1.0 + a, 6.0 + b),
            ("left", "place", "cup", 6.0 + b, 6.8 + b),
            ("right", "pour", "milk", 2.0 + c, 5.0 + d),
            ("right", "retreat", "", 5.5 + d, 6.5 + d),
            ("right", "wipe", "table", 8.0 + d, 9.0 + d),
        ):
            table.append(
                (demo_id, hand, verb, obj, base + round(start * S), base + round(end * S))
            )
    return table


def frame() -> pd.DataFrame:
    return pd.DataFrame(rows(), columns=COLUMNS)


def csv_of(path: Path) -> Path:
    write_csv(path, [Observation(*row) for row in rows()])
    return path


@pytest.fixture(scope="module")
def model() -> TaskModel:
    """The task model learned from the DataFrame with the default parameters."""
    return pipeline.learn(frame())


@pytest.fixture(scope="module")
def keypoints(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The same observations as keypoints.parquet, through a CSV file and extract."""
    folder = tmp_path_factory.mktemp("keypoints")
    out = folder / "keypoints.parquet"
    extract([csv_of(folder / "labels.csv")], out, show_progress=False)
    return out


def document(path: Path) -> dict[str, Any]:
    """A JSON artefact without its ``input`` (which names the file it was made from)."""
    doc: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    del doc["input"]
    return doc


# --- learn -------------------------------------------------------------------------------


def test_load_keypoints_fills_in_action_seq_idx_and_source_and_sorts_the_rows() -> None:
    table = pipeline.load_keypoints(frame().iloc[::-1])
    assert list(table.columns) == [
        "demo_id",
        "hand",
        "seq_idx",
        "verb",
        "object",
        "action",
        "start_ns",
        "end_ns",
        "source",
    ]
    first = table[table["demo_id"] == "demo_01"]
    assert list(first["action"]) == [*CUP_AND_MILK[:3], "pour milk", "retreat", "wipe table"]
    assert list(first["seq_idx"]) == [0, 1, 2, 0, 1, 2]
    assert set(table["source"]) == {"<DataFrame>"}
    pd.testing.assert_frame_equal(table, pipeline.load_keypoints(frame()))


def test_learn_on_a_dataframe_finds_the_task(model: TaskModel) -> None:
    assert model.actions == (*CUP_AND_MILK[:3], "pour milk", "retreat", "wipe table")
    assert model.subtasks == (CUP_AND_MILK, ("wipe table",))
    assert model.constraints.subtask_precedences == ((0, 1),)
    parameters = model.constraints.parameters
    assert (parameters.method, parameters.tau) == ("apkm", 0.9)
    assert parameters.fit is not None
    assert parameters.fit.ignore == ("idle", "unknown")


def test_learn_on_a_file_path_gives_what_it_gives_on_the_dataframe(
    model: TaskModel, keypoints: Path
) -> None:
    from_file = pipeline.learn(keypoints)
    assert from_file.constraints == model.constraints
    assert pipeline.learn(str(keypoints)).constraints == from_file.constraints


def test_load_keypoints_of_recordings_reads_them_as_extract_does(keypoints: Path) -> None:
    recordings = keypoints.parent / "labels.csv"
    read = pipeline.load_keypoints(recordings)
    written = pipeline.load_keypoints(keypoints)
    pd.testing.assert_frame_equal(read, written)
    assert pipeline.learn(recordings).constraints == pipeline.learn(keypoints).constraints
    with pytest.raises(InputError, match="no such file"):
        pipeline.load_keypoints(keypoints.parent / "missing")


def test_learn_rejects_a_parameter_out_of_range() -> None:
    # In the API's terms, the parameter's name; the CLI says --tau (UsageError.flagged).
    with pytest.raises(UsageError, match=r"^tau must lie in \[0, 1\], got 1.5$") as err:
        pipeline.learn(frame(), tau=1.5)
    assert err.value.option == "tau"
    assert err.value.flagged() == "--tau must lie in [0, 1], got 1.5"
    with pytest.raises(UsageError, match=r"^min_std must be positive, got 0.0$") as err:
        pipeline.learn(frame(), min_std=0.0)
    assert err.value.flagged() == "--min-std must be positive, got 0.0"


# --- TaskModel ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("a1", "relation", "a2"),
    [
        ("hold cup", "contains", "pour milk"),
        ("approach cup", "meets", "hold cup"),
        ("place cup", "before", "wipe table"),
    ],
)
def test_relation_reads_the_sttc_in_the_order_asked_and_its_converse_swapped(
    model: TaskModel, a1: str, relation: Relation, a2: str
) -> None:
    found = model.relation(a1, a2)
    assert found is not None
    assert found[0] == relation
    assert found[1] >= 0.95
    assert model.relation(a2, a1) == (converse(relation), found[1])


def test_relation_of_a_pair_without_an_sttc_is_none(model: TaskModel) -> None:
    assert model.relation("hold cup", "teleport") is None


def test_degrees_give_all_thirteen_relations_and_their_converses_when_swapped(
    model: TaskModel,
) -> None:
    forward = model.degrees("hold cup", "pour milk")
    assert set(forward) == set(RELATIONS)
    assert max(forward, key=lambda r: forward[r]) == "contains"
    assert all(0.0 <= d <= 1.0 for d in forward.values())
    backward = model.degrees("pour milk", "hold cup")
    assert backward == {converse(r): d for r, d in forward.items()}
    assert backward["during"] == forward["contains"]
    assert model.degrees("hold cup", "teleport") == {}


def test_ssttcs_of_contains_time_both_ends_with_their_signs(model: TaskModel) -> None:
    found = model.ssttcs("hold cup", "pour milk")
    assert found == model.ssttcs("pour milk", "hold cup")
    by_keypoints = {s.keypoints: s for s in found}
    assert set(by_keypoints) == {"start-start", "end-end"}
    assert all((s.a1, s.relation, s.a2) == ("hold cup", "contains", "pour milk") for s in found)
    # The cup is taken about 1 s before pouring starts and put down 1 s after it ends.
    assert by_keypoints["start-start"].mean == pytest.approx(-1.0, abs=0.21)
    assert by_keypoints["end-end"].mean == pytest.approx(1.0, abs=0.05)
    assert all(s.n == 4 and s.std > 0 and 0 < s.weight <= 1 for s in found)
    assert model.ssttcs("hold cup", "teleport") == []


def test_plan_synchronises_hold_cup_and_pour_milk_by_their_ssttcs(model: TaskModel) -> None:
    plan = model.plan(["hold cup", "pour milk"])
    hold, pour = plan.action("hold cup"), plan.action("pour milk")
    by_keypoints = {s.keypoints: s for s in model.ssttcs("hold cup", "pour milk")}
    assert hold.start - pour.start == pytest.approx(by_keypoints["start-start"].mean, abs=1e-6)
    assert hold.end - pour.end == pytest.approx(by_keypoints["end-end"].mean, abs=1e-6)
    assert {hold.hand, pour.hand} == {"left", "right"}
    with pytest.raises(UsageError, match="no action 'teleport' in the model"):
        model.plan(["hold cup", "teleport"])


def test_save_then_load_gives_equal_constraints(model: TaskModel, tmp_path: Path) -> None:
    apkm_path, constraints_path = model.save(tmp_path / "model")
    assert (apkm_path, constraints_path) == (
        tmp_path / "model" / "apkm.json",
        tmp_path / "model" / "constraints.json",
    )
    loaded = TaskModel.load(tmp_path / "model")
    assert loaded.constraints == model.constraints
    assert loaded.apkm.actions == model.apkm.actions
    assert set(loaded.apkm.pairs) == set(model.apkm.pairs)
    assert loaded.relation("pour milk", "hold cup") == model.relation("pour milk", "hold cup")
    # The samples, read from the file beside apkm.json when asked for.
    assert (tmp_path / "model" / "apkm.samples.parquet").is_file()
    for key, pair in model.apkm.pairs.items():
        assert loaded.apkm.pairs[key].samples["se"].tolist() == pair.samples["se"].tolist()


# --- bad tables --------------------------------------------------------------------------


def unsorted() -> pd.DataFrame:
    """The table last row first, numbered 0, 1, ... in that order: rows a user can find."""
    return frame().iloc[::-1].reset_index(drop=True)


def test_a_dataframe_with_overlapping_observations_in_one_hand_is_an_input_error() -> None:
    bad = unsorted()
    hold = bad.index[(bad["demo_id"] == "demo_02") & (bad["verb"] == "hold")][0]
    bad.loc[hold, "start_ns"] -= S // 2  # starts before approach cup ends
    with pytest.raises(InputError) as caught:
        pipeline.learn(bad)
    assert caught.value.path == Path("<DataFrame>")
    assert caught.value.record == f"row {hold}"
    assert caught.value.reason == "breaks rule no-overlap: overlaps the previous observation"


@pytest.mark.parametrize("shift", [0, S], ids=["end-equals-start", "end-before-start"])
def test_a_dataframe_with_an_observation_not_ending_after_it_starts_is_an_input_error(
    shift: int,
) -> None:
    bad = unsorted()
    wipe = bad.index[(bad["demo_id"] == "demo_03") & (bad["verb"] == "wipe")][0]
    bad.loc[wipe, "end_ns"] = bad.loc[wipe, "start_ns"] - shift
    with pytest.raises(InputError) as caught:
        pipeline.learn(bad)
    assert caught.value.path == Path("<DataFrame>")
    assert caught.value.record == f"row {wipe}"
    assert caught.value.reason == "breaks rule positive-duration: end is not after start"


def test_a_dataframe_without_a_required_column_is_an_input_error() -> None:
    with pytest.raises(InputError, match="not a keypoint table: no column end_ns"):
        pipeline.learn(frame().drop(columns="end_ns"))


def test_a_dataframe_with_a_null_is_an_input_error() -> None:
    bad = frame().astype({"object": object})
    bad.loc[0, "object"] = None
    with pytest.raises(InputError, match=r"not a keypoint table: .*null"):
        pipeline.learn(bad)


# --- the CLI and the API agree -----------------------------------------------------------


@pytest.mark.parametrize(
    ("options", "parameters"),
    [
        ((), {}),
        (
            ("--method", "symbolic", "--epsilon", "0.125", "--tau", "0.8"),
            {"method": "symbolic", "epsilon": 0.125, "tau": 0.8},
        ),
    ],
    ids=["defaults", "symbolic"],
)
def test_the_cli_stages_and_the_api_give_the_same_model(
    cli: Cli,
    keypoints: Path,
    tmp_path: Path,
    options: tuple[str, ...],
    parameters: dict[str, Any],
) -> None:
    apkm, constraints = tmp_path / "cli" / "apkm.json", tmp_path / "cli" / "constraints.json"
    assert cli("fit", keypoints, "-o", apkm).exit_code == 0
    result = cli("infer", apkm, "-o", constraints, *options)
    assert result.exit_code == 0, result.output
    saved_apkm, saved_constraints = pipeline.learn(keypoints, **parameters).save(tmp_path / "api")
    assert document(saved_constraints) == document(constraints)
    assert document(saved_apkm) == document(apkm)
    samples = "apkm.samples.parquet"
    assert saved_apkm.with_name(samples).read_bytes() == apkm.with_name(samples).read_bytes()


def test_the_cli_and_the_api_agree_on_a_difference_of_exactly_epsilon(
    cli: Cli, tmp_path: Path
) -> None:
    observations = []
    for i in range(3):
        base = EPOCH_NS + i * 30 * S
        observations += [
            Observation(f"d{i}", "left", "hold", "cup", base, base + 2 * S),
            # pour milk starts 1.1 s in and ends 0.1 s before place milk starts.
            Observation(
                f"d{i}", "right", "pour", "milk", base + 11 * S // 10, base + 15 * S // 10
            ),
            Observation(
                f"d{i}", "right", "place", "milk", base + 16 * S // 10, base + 19 * S // 10
            ),
        ]
    csv, keypoints = tmp_path / "labels.csv", tmp_path / "keypoints.parquet"
    write_csv(csv, observations)
    extract([csv], keypoints, show_progress=False)
    apkm, constraints = tmp_path / "cli" / "apkm.json", tmp_path / "cli" / "constraints.json"
    assert cli("fit", keypoints, "-o", apkm).exit_code == 0
    assert cli("infer", apkm, "-o", constraints, "--method", "symbolic").exit_code == 0
    _, saved = pipeline.learn(keypoints, method="symbolic").save(tmp_path / "api")
    assert document(saved)["relations"] == document(constraints)["relations"]


def test_learn_rejects_a_table_with_fewer_than_two_actions_as_fit_does() -> None:
    table = frame()
    single = table[table["verb"] == "hold"]
    with pytest.raises(InputError, match="1 action\\(s\\) left after ignoring idle, unknown"):
        pipeline.learn(single)
