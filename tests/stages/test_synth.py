"""The synth stage: what it writes, that it writes it deterministically, and what it refuses.

Runs use a few demonstrations and a small truth sample (``SynthOptions.truth_samples``)
to stay fast; reading the recordings back is tested through the CLI
(``tests/test_synth_cli.py``).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
from jsonschema import Draft202012Validator

from pipeline.errors import InputError, UsageError
from pipeline.io.taskspec import read_task_spec
from pipeline.io.truth import read_truth
from pipeline.model.synthesis.executions import enumerate_executions, sample_demonstrations
from pipeline.model.synthesis.truth import task_truth
from pipeline.stages.synth import FORMATS, RecordingFormat, SynthOptions, SynthResult, synth

ROOT = Path(__file__).parents[2]
POURING = ROOT / "sample_logs" / "specs" / "pouring.toml"
TRUTH_SCHEMA = json.loads((ROOT / "schemas" / "truth.schema.json").read_text(encoding="utf-8"))
TRUTH_SAMPLES = 20

# The recordings of demonstration demo_001 in each format's folder.
FIRST_RECORDING = {
    "mcap": "demo_001.mcap",
    "mcap-json": "demo_001.mcap",
    "ros2": "demo_001",
    "ros2-mcap": "demo_001",
    "ros1": "demo_001.bag",
    "csv": "labels.csv",
    "bimacs": "demo_001.json",
}


def run(
    out: Path, fmt: RecordingFormat = "csv", seed: int = 0, demos: int | None = 3
) -> SynthResult:
    options = SynthOptions(demos=demos, seed=seed, format=fmt, truth_samples=TRUTH_SAMPLES)
    return synth(POURING, out, options, show_progress=False)


def files(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` by relative path, with its bytes."""
    return {
        p.relative_to(folder).as_posix(): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.mark.parametrize("fmt", FORMATS)
def test_synth_writes_the_recordings_the_spec_and_a_valid_truth(
    tmp_path: Path, fmt: RecordingFormat
) -> None:
    out = tmp_path / "bench"
    result = run(out, fmt)
    assert result.recordings == out / fmt
    assert result.truth == out / "truth.json"
    assert (result.demos, result.executions) == (3, 1)
    assert sorted(p.name for p in out.iterdir()) == sorted([fmt, "spec.toml", "truth.json"])
    names = sorted(p.name for p in (out / fmt).iterdir())
    if fmt == "csv":
        assert names == ["labels.csv"]
    else:
        first = FIRST_RECORDING[fmt]
        assert names == [first.replace("001", f"00{i}") for i in (1, 2, 3)]
    assert (out / "spec.toml").read_bytes() == POURING.read_bytes()
    doc = json.loads(result.truth.read_text(encoding="utf-8"))
    errors = [e.message for e in Draft202012Validator(TRUTH_SCHEMA).iter_errors(doc)]
    assert errors == []
    assert doc["source"] == {
        "spec": "pouring.toml",
        "spec_sha256": hashlib.sha256(POURING.read_bytes()).hexdigest(),
        "seed": 0,
    }
    # No temporary files are left behind.
    assert not list(out.rglob(".*"))


def test_the_truth_file_holds_the_truth_of_the_seeded_sample(tmp_path: Path) -> None:
    result = run(tmp_path / "bench", seed=4)
    spec = read_task_spec(POURING)
    executions = enumerate_executions(spec)
    sample = sample_demonstrations(spec, TRUTH_SAMPLES, 4, executions, stream=1)
    expected = task_truth(spec, executions, sample)
    assert result.truth_model == expected
    assert read_truth(result.truth) == expected


def test_the_truth_sample_is_apart_from_the_demonstrations(tmp_path: Path) -> None:
    # More demonstrations leave the truth as it was: it has its own random stream.
    few = run(tmp_path / "few", demos=2)
    many = run(tmp_path / "many", demos=6)
    assert few.truth.read_bytes() == many.truth.read_bytes()


def test_the_same_seed_gives_byte_identical_output_in_every_format(tmp_path: Path) -> None:
    for fmt in FORMATS:
        run(tmp_path / "one", fmt, seed=9)
        run(tmp_path / "two", fmt, seed=9)
    one, two = files(tmp_path / "one"), files(tmp_path / "two")
    assert sorted(one) == sorted(two)
    differing = [name for name in one if one[name] != two[name]]
    assert differing == []
    assert {name.split("/")[0] for name in one} == {*FORMATS, "spec.toml", "truth.json"}


@pytest.mark.parametrize("fmt", ["csv", "mcap", "bimacs", "ros1"])
def test_another_seed_gives_other_recordings_and_another_truth(
    tmp_path: Path, fmt: RecordingFormat
) -> None:
    run(tmp_path / "one", fmt, seed=1)
    run(tmp_path / "two", fmt, seed=2)
    first = FIRST_RECORDING[fmt]
    one, two = tmp_path / "one", tmp_path / "two"
    assert (one / fmt / first).read_bytes() != (two / fmt / first).read_bytes()
    assert (one / "truth.json").read_bytes() != (two / "truth.json").read_bytes()


def test_writing_a_second_format_keeps_the_first(tmp_path: Path) -> None:
    out = tmp_path / "bench"
    run(out, "csv")
    csv = files(out / "csv")
    run(out, "mcap")
    assert files(out / "csv") == csv
    assert sorted(files(out / "mcap")) == ["demo_001.mcap", "demo_002.mcap", "demo_003.mcap"]
    # Writing a format again replaces that format's folder only.
    run(out, "csv", seed=5, demos=2)
    assert files(out / "csv") != csv
    assert sorted(files(out / "mcap")) == ["demo_001.mcap", "demo_002.mcap", "demo_003.mcap"]


def test_demos_default_to_the_specs_count(tmp_path: Path) -> None:
    result = run(tmp_path / "bench", demos=None)
    assert result.demos == read_task_spec(POURING).demos == 20
    lines = (result.recordings / "labels.csv").read_text(encoding="utf-8").splitlines()
    assert len({line.split(",")[0] for line in lines[1:]}) == 20


def test_an_invalid_spec_writes_nothing(tmp_path: Path) -> None:
    spec = tmp_path / "broken.toml"
    spec.write_text(POURING.read_text(encoding="utf-8").replace('a2 = "lift cup"', 'a2 = "x"'))
    out = tmp_path / "bench"
    with pytest.raises(InputError, match="names unknown action 'x'") as err:
        synth(spec, out, SynthOptions(demos=2, truth_samples=5), show_progress=False)
    assert err.value.path == spec
    assert not out.exists()


def test_a_contradictory_spec_is_an_input_error_naming_the_constraints(tmp_path: Path) -> None:
    spec = tmp_path / "contradictory.toml"
    text = POURING.read_text(encoding="utf-8")
    spec.write_text(
        text + '\n[[constraints]]\na1 = "pour milk"\nrelation = "before"\na2 = "lift milk"\n'
    )
    out = tmp_path / "bench"
    with pytest.raises(InputError, match="admits no execution") as err:
        synth(spec, out, SynthOptions(demos=2, truth_samples=5), show_progress=False)
    assert err.value.path == spec
    assert "pour milk before lift milk" in err.value.reason
    assert "lift milk meets pour milk" in err.value.reason
    assert not out.exists()


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (SynthOptions(demos=0), "--demos and the truth sample must be at least 1"),
        (SynthOptions(truth_samples=0), "--demos and the truth sample must be at least 1"),
        (SynthOptions(format="avi"), "unknown format 'avi'; choose one of mcap, "),  # type: ignore[arg-type]
    ],
    ids=["no demos", "no truth sample", "unknown format"],
)
def test_options_out_of_range_are_usage_errors(
    tmp_path: Path, options: SynthOptions, message: str
) -> None:
    with pytest.raises(UsageError, match=message):
        synth(POURING, tmp_path / "bench", options, show_progress=False)
    assert not (tmp_path / "bench").exists()


def test_kit_labels_need_a_whole_frame_rate(tmp_path: Path) -> None:
    spec = tmp_path / "ntsc.toml"
    spec.write_text(POURING.read_text(encoding="utf-8").replace("fps = 30", "fps = 29.97"))
    with pytest.raises(
        UsageError, match=r"KIT labels need a whole frame rate; the spec has 29\.97"
    ):
        synth(spec, tmp_path / "bench", SynthOptions(format="bimacs"), show_progress=False)
    # Other formats take any rate.
    result = synth(
        spec,
        tmp_path / "bench",
        SynthOptions(demos=1, truth_samples=5, format="csv"),
        show_progress=False,
    )
    assert result.demos == 1
