"""The bugs the fuzz suite found, each as its smallest input: a clean error now.

Each was a traceback (exit 1), an error of several lines, or an error that did not name
the file, before its fix.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from conftest import S, error_line, pouring_demo
from fuzzing import HUGE_INT, ROOT
from test_fuzz_artefacts import SMALL_SPEC
from test_fuzz_extract import write_strings
from typer.testing import Result

from pipeline.io import writers
from pipeline.io.messages import observation_to_json
from pipeline.io.rejected import read_rejected, rejected_path
from pipeline.stages.extract import extract
from pipeline.stages.fit import fit
from pipeline.stages.infer import infer

Cli = Callable[..., Result]
DEMO = pouring_demo("demo_01", 1_700_000_000 * S)


@pytest.fixture(scope="module")
def artefacts(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, Any]:
    """The documents of a real apkm.json and constraints.json."""
    folder = tmp_path_factory.mktemp("artefacts")
    writers.write_csv(folder / "labels.csv", DEMO + pouring_demo("demo_02", 1_700_000_100 * S))
    extract([folder / "labels.csv"], folder / "k.parquet", show_progress=False)
    fit(folder / "k.parquet", folder / "apkm.json", show_progress=False)
    infer(folder / "apkm.json", folder / "constraints.json")
    return tuple(json.loads((folder / n).read_text()) for n in ("apkm.json", "constraints.json"))


def test_a_lone_surrogate_in_a_json_message_is_a_bad_record(cli: Cli, tmp_path: Path) -> None:
    bad = observation_to_json(DEMO[1]).replace('"demo_01"', '"\\udcff"')
    payloads = [(o.end_ns, observation_to_json(o).encode()) for o in DEMO[2:]]
    recording = tmp_path / "demo_01.mcap"
    write_strings("mcap-json", recording, [(DEMO[1].end_ns, bad.encode()), *payloads])
    out = tmp_path / "k.parquet"
    line = error_line(cli("extract", recording, "-o", out))
    assert "demo id '\\udcff' is not valid Unicode (a lone surrogate)" in line
    assert cli("extract", recording, "-o", out, "--skip-invalid").exit_code == 0
    [rejected] = read_rejected(rejected_path(out))
    assert "lone surrogate" in rejected.reason


def test_a_broken_bag_metadata_gives_one_error_line(cli: Cli, tmp_path: Path) -> None:
    bag = tmp_path / "demo_01"
    writers.write_ros2_bag(bag, DEMO)
    metadata = bag / "metadata.yaml"
    metadata.write_bytes(metadata.read_bytes()[30:])  # a YAML error of several lines
    line = error_line(cli("extract", bag, "-o", tmp_path / "k.parquet"))
    assert line.startswith(f"error: {bag}: unreadable recording: Could not load YAML")


def _set(doc: Any, path: str, value: Any) -> Any:
    """A copy of ``doc`` with the value at ``path`` ("a/0/b") replaced."""
    copy = json.loads(json.dumps(doc))
    *parents, last = [int(p) if p.isdigit() else p for p in path.split("/")]
    node = copy
    for key in parents:
        node = node[key]
    node[last] = value
    return copy


@pytest.mark.parametrize(
    "case",
    [
        ("pairs/0/gmms/ss/means/0", float("nan"), "pairs/0/gmms/ss/means/0: holds a number"),
        ("durations/hold cup/mean", float("inf"), "durations/hold cup/mean: holds a number"),
        ("pairs/0/support/ss/0", 10**400, "pairs/0/support/ss/0: holds a number"),
        ("pairs/0/support/ss/0", -1e300, "pairs/0/support/ss: 1e+300 s is beyond any time"),
    ],
)
def test_infer_rejects_numbers_beyond_a_float_or_a_time(
    cli: Cli, tmp_path: Path, artefacts: tuple[Any, Any], case: tuple[str, Any, str]
) -> None:
    path, value, message = case
    apkm = tmp_path / "apkm.json"
    apkm.write_text(json.dumps(_set(artefacts[0], path, value)))
    line = error_line(cli("infer", apkm, "-o", tmp_path / "c.json"))
    assert line.startswith(f"error: {apkm}: {message}")


def test_infer_rejects_an_integer_of_5000_digits(cli: Cli, tmp_path: Path) -> None:
    apkm = tmp_path / "apkm.json"
    apkm.write_bytes(b'{"schema": ' + HUGE_INT + b"}")
    line = error_line(cli("infer", apkm, "-o", tmp_path / "c.json"))
    assert line.startswith(f"error: {apkm}: not a JSON file (apkm.json expected): Exceeds")


@pytest.mark.parametrize(
    "case",
    [
        ("sttcs/0/a2", "{a1}", "sttcs/0: relates {a1!r} to itself"),
        ("ssttcs/0/mean", 1e308, "ssttcs/0: 1e+308 s is beyond any time"),
        ("durations/hold cup/min", 1e9, "durations/hold cup: least duration 1000000000.0 s"),
        ("parameters/epsilon", 1e308, "parameters/epsilon: does not match"),
    ],
)
def test_plan_rejects_a_model_no_inference_makes(
    cli: Cli, tmp_path: Path, artefacts: tuple[Any, Any], case: tuple[str, Any, str]
) -> None:
    path, value, message = case
    doc = artefacts[1]
    a1 = doc["sttcs"][0]["a1"]
    if value == "{a1}":
        value = a1
    constraints = tmp_path / "constraints.json"
    constraints.write_text(json.dumps(_set(doc, path, value)))
    line = error_line(cli("plan", constraints, "-o", tmp_path / "plan.json"))
    assert line.startswith(f"error: {constraints}: {message.format(a1=a1)}")
    assert not (tmp_path / "plan.json").exists()


@pytest.mark.parametrize(
    "case",
    [
        ("jitter = 0.01", "jitter = nan", (), "noise/jitter: holds a number that is NaN"),
        ("fps = 30", "fps = 1e308", (), "noise/fps: 1e+308 frames per second is not in"),
        ("demos = 3", f"demos = {HUGE_INT.decode()}", (), "not TOML: Exceeds the limit"),
        (
            "demos = 3",
            "demos = 3\nidle = { mean = 9223372036854775808, std = 0.15 }",
            ("--format", "ros1"),
            "idle: 9.22337e+18 s is beyond the 1e+06 s a spec may give",
        ),
    ],
)
def test_synth_rejects_a_spec_it_cannot_sample_or_write(
    cli: Cli, tmp_path: Path, case: tuple[str, str, tuple[str, ...], str]
) -> None:
    old, new, args, message = case
    spec = tmp_path / "spec.toml"
    spec.write_text(SMALL_SPEC.replace(old, new))
    line = error_line(cli("synth", spec, "-o", tmp_path / "out", "--demos", "1", *args))
    assert line.startswith(f"error: {spec}: {message}")
    assert not (tmp_path / "out").exists()


def test_plan_names_the_file_whose_model_lacks_a_duration(
    cli: Cli, tmp_path: Path, artefacts: tuple[Any, Any]
) -> None:
    doc = json.loads(json.dumps(artefacts[1]))
    action = min(doc["durations"])
    del doc["durations"][action]
    constraints = tmp_path / "constraints.json"
    constraints.write_text(json.dumps(doc))
    line = error_line(cli("plan", constraints, "-o", tmp_path / "plan.json"))
    assert line == (
        f"error: {constraints}: durations: no duration statistics of {action!r}, "
        "which the plan needs"
    )


def test_kit_labels_need_a_whole_frame_rate_names_the_spec(cli: Cli, tmp_path: Path) -> None:
    spec = tmp_path / "ntsc.toml"
    pouring = (ROOT / "sample_logs" / "specs" / "pouring.toml").read_text(encoding="utf-8")
    spec.write_text(pouring.replace("fps = 30", "fps = 29.97"))
    line = error_line(cli("synth", spec, "-o", tmp_path / "out", "--format", "bimacs"))
    assert str(spec) in line
