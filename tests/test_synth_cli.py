"""``ttm-pipe synth``: recordings that ``ttm-pipe extract`` reads back exactly, and errors.

The command has no option for the size of the truth sample (500 demonstrations, about
1.5 s a run); most tests here shrink it through the stage's options so that the suite
stays fast, and one checks the default.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Callable
from pathlib import Path

import pytest
from conftest import error_line
from jsonschema import Draft202012Validator
from typer.testing import Result

from pipeline.io.keypoints import read_keypoints
from pipeline.io.taskspec import read_task_spec
from pipeline.model.synthesis.executions import sample_demonstrations
from pipeline.model.timebase import NS_PER_S
from pipeline.stages import synth as synth_stage
from pipeline.stages.synth import DEMO_SPACING_S, EPOCH_S, FORMATS, SynthOptions

Cli = Callable[..., Result]
Row = tuple[str, str, str, str, int, int]

ROOT = Path(__file__).parent.parent
POURING = ROOT / "sample_logs" / "specs" / "pouring.toml"
TRUTH_SCHEMA = json.loads((ROOT / "schemas" / "truth.schema.json").read_text(encoding="utf-8"))


@pytest.fixture
def small_truth(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make ``ttm-pipe synth`` sample 20 demonstrations for the truth instead of 500."""
    # The command imports the stage's names when it runs: patch them where they live.
    monkeypatch.setattr(
        synth_stage, "SynthOptions", functools.partial(SynthOptions, truth_samples=20)
    )


def synthesised(n: int, seed: int, *, at_epoch: bool, path: Path = POURING) -> list[Row]:
    """The observations synth writes, from the planner itself."""
    spec = read_task_spec(path)
    rows = []
    for i, demo in enumerate(sample_demonstrations(spec, n, seed)):
        base = (EPOCH_S + DEMO_SPACING_S * i) * NS_PER_S if at_epoch else 0
        rows += [
            (o.demo_id, o.hand, o.verb, o.object, base + o.start_ns, base + o.end_ns)
            for o in demo.observations
        ]
    return sorted(rows)


def extracted(cli: Cli, source: Path, out: Path) -> list[Row]:
    result = cli("extract", source, "-o", out)
    assert result.exit_code == 0, result.output
    return sorted(
        (r["demo_id"], r["hand"], r["verb"], r["object"], r["start_ns"], r["end_ns"])
        for r in read_keypoints(out).to_dict("records")
    )


@pytest.mark.usefixtures("small_truth")
@pytest.mark.parametrize("fmt", FORMATS)
def test_extract_reads_back_exactly_what_synth_wrote(cli: Cli, tmp_path: Path, fmt: str) -> None:
    out = tmp_path / "bench"
    result = cli("synth", POURING, "--demos", 3, "--seed", 5, "-o", out, "--format", fmt)
    assert result.exit_code == 0, result.output
    assert result.stdout == ""
    assert result.stderr.splitlines()[0] == (
        f"synth: 3 demonstrations of pouring (1 valid execution) -> {out / fmt}"
    )
    assert result.stderr.splitlines()[1].startswith("synth: truth with ")
    assert (out / "spec.toml").read_bytes() == POURING.read_bytes()
    doc = json.loads((out / "truth.json").read_text(encoding="utf-8"))
    assert [e.message for e in Draft202012Validator(TRUTH_SCHEMA).iter_errors(doc)] == []
    assert doc["source"]["seed"] == 5

    rows = extracted(cli, out / fmt, tmp_path / "keypoints.parquet")
    if fmt == "bimacs":
        # KIT labels count frames from the start of each video, and write a hand's
        # pauses as idle.
        assert [r for r in rows if r[2] != "idle"] == synthesised(3, 5, at_epoch=False)
    else:
        assert rows == synthesised(3, 5, at_epoch=True)


@pytest.mark.usefixtures("small_truth")
def test_kit_labels_write_the_pauses_of_a_hand_as_idle(cli: Cli, tmp_path: Path) -> None:
    # Three unrelated actions, each its own subtask: one hand pauses between two of them.
    spec = tmp_path / "pauses.toml"
    spec.write_text(
        'name = "pauses"\n'
        + "".join(f'[[subtasks]]\nname = "{v}"\n' for v in "abc")
        + "".join(
            f'[[actions]]\nverb = "{v}"\nhand = "{h}"\n'
            f'duration = {{ mean = 1.0, std = 0.1 }}\nsubtask = "{v}"\n'
            for v, h in (("a", "left"), ("b", "left"), ("c", "right"))
        ),
        encoding="utf-8",
    )
    out = tmp_path / "bench"
    result = cli("synth", spec, "--demos", 4, "-o", out, "--format", "bimacs")
    assert result.exit_code == 0, result.output
    rows = extracted(cli, out / "bimacs", tmp_path / "keypoints.parquet")
    assert [r for r in rows if r[2] != "idle"] == synthesised(4, 0, at_epoch=False, path=spec)
    idle = [r for r in rows if r[2] == "idle"]
    assert idle
    for demo_id, hand, _, obj, start, end in idle:
        assert (hand, obj) == ("left", "")
        mine = [r for r in rows if r[0] == demo_id and r[1] == hand]
        assert any(r[5] == start for r in mine)
        assert any(r[4] == end for r in mine)


def test_the_truth_is_sampled_from_500_demonstrations_by_default(cli: Cli, tmp_path: Path) -> None:
    result = cli("synth", POURING, "--demos", 1, "-o", tmp_path, "--format", "csv")
    assert result.exit_code == 0, result.output
    doc = json.loads((tmp_path / "truth.json").read_text(encoding="utf-8"))
    assert doc["parameters"]["samples"] == 500
    assert doc["parameters"]["identifiable"] == 0.95


@pytest.mark.usefixtures("small_truth")
def test_the_same_seed_gives_the_same_bytes_and_another_seed_other_ones(
    cli: Cli, tmp_path: Path
) -> None:
    def run(name: str, seed: int) -> dict[str, bytes]:
        out = tmp_path / name
        for fmt in ("mcap", "csv"):
            result = cli(
                "synth", POURING, "--demos", 2, "--seed", seed, "-o", out, "--format", fmt
            )
            assert result.exit_code == 0, result.output
        return {
            p.relative_to(out).as_posix(): p.read_bytes() for p in out.rglob("*") if p.is_file()
        }

    one, again, other = run("one", 3), run("again", 3), run("other", 4)
    assert one == again
    assert sorted(other) == sorted(one)
    assert {name for name in one if one[name] != other[name]} == {
        "truth.json",
        "csv/labels.csv",
        "mcap/demo_001.mcap",
        "mcap/demo_002.mcap",
    }


# --- errors ---------------------------------------------------------------------------

HEADER = 'name = "broken"\n\n[[subtasks]]\nname = "s"\n'


def spec_text(*constraints: str, a_mean: float = 1.0, a_hand: str = "left") -> str:
    actions = (
        f'\n[[actions]]\nverb = "a"\nhand = "{a_hand}"\n'
        f'duration = {{ mean = {a_mean}, std = 0.1 }}\nsubtask = "s"\n'
        '\n[[actions]]\nverb = "b"\nhand = "right"\n'
        'duration = { mean = 1.0, std = 0.1 }\nsubtask = "s"\n'
    )
    rules = "".join(
        f'\n[[constraints]]\na1 = "{a1}"\nrelation = "{r}"\na2 = "{a2}"\n'
        for a1, r, a2 in (c.split() for c in constraints)
    )
    return HEADER + actions + rules


@pytest.mark.usefixtures("small_truth")
@pytest.mark.parametrize(
    ("text", "fragments"),
    [
        pytest.param(
            spec_text("a before b", "b before a", "a meets b"),
            [
                "mode 'default' admits no execution: constraints conflict: ",
                "a before b",
                "b before a",
            ],
            id="contradictory",
        ),
        pytest.param(
            spec_text("a meets z"),
            ["constraint 'a meets z' names unknown action 'z'"],
            id="unknown action",
        ),
        pytest.param(
            spec_text("a meets b", a_mean=-1.0),
            ["action 'a': duration mean must be positive, got -1.0"],
            id="negative duration",
        ),
        pytest.param(
            spec_text("a meets b", a_hand="middle"),
            ["does not match the task spec schema", "actions/0/hand"],
            id="schema violation",
        ),
        pytest.param(
            spec_text("a before b"),
            ["subtask 's' is not one component", "it falls apart into a | b"],
            id="subtask split by a before",
        ),
        pytest.param('name = "x"\n[[actions]\n', ["not TOML"], id="not TOML"),
    ],
)
def test_a_bad_spec_fails_with_one_error_line_naming_the_file(
    cli: Cli, tmp_path: Path, text: str, fragments: list[str]
) -> None:
    spec = tmp_path / "task.toml"
    spec.write_text(text, encoding="utf-8")
    out = tmp_path / "bench"
    line = error_line(cli("synth", spec, "--demos", 2, "-o", out))
    assert line.startswith(f"error: {spec}: ")
    for fragment in fragments:
        assert fragment in line
    assert not out.exists()


def test_a_missing_spec_fails_with_one_error_line(cli: Cli, tmp_path: Path) -> None:
    spec = tmp_path / "nowhere.toml"
    line = error_line(cli("synth", spec, "-o", tmp_path / "bench"))
    assert line == f"error: {spec}: no such file"
    assert not (tmp_path / "bench").exists()


def test_zero_demonstrations_is_a_usage_error(cli: Cli, tmp_path: Path) -> None:
    line = error_line(cli("synth", POURING, "--demos", 0, "-o", tmp_path / "bench"))
    assert line == "error: --demos and the truth sample must be at least 1"
