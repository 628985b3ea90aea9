"""Fuzzing the artefact readers: mutated apkm.json, constraints.json and task specs.

The seeds are made by the real stages: a small recording (three noisy demonstrations
of five actions) goes through extract and fit to ``apkm.json``, and infer to
``constraints.json``; the task specs are a small one written here and the bundled
pouring spec. A case mutates a seed as a document (keys dropped, values of the wrong
type, huge, NaN or infinite numbers, unknown actions, empty lists) or as bytes, then runs
``infer``, ``plan``, ``report`` or ``synth`` on it. Every JSON file a run writes must
match its schema in ``schemas/``; see :mod:`fuzzing` for the rest of the contract.
"""

from __future__ import annotations

import hashlib
import json
import math
import tempfile
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import pytest
from conftest import S
from fuzzing import (
    ROOT,
    Json,
    case_settings,
    check_schema,
    fuzz_run,
    json_bytes,
    mutated_bytes,
    mutated_json,
    strict_json,
    write_summary,
)
from hypothesis import given
from hypothesis import strategies as st
from jsonschema import Draft202012Validator

from pipeline.io import writers
from pipeline.io.constraints import read_constraints
from pipeline.io.contracts import load_json_contract, schema_error
from pipeline.io.keypoints import read_keypoints
from pipeline.io.messages import observation_to_json
from pipeline.io.plan import read_plan
from pipeline.io.truth import read_truth
from pipeline.model.actions import Observation
from pipeline.stages.extract import extract
from pipeline.stages.fit import fit
from pipeline.stages.infer import infer
from pipeline.stages.synth import FORMATS


@pytest.fixture(scope="module", autouse=True)
def _summary() -> Iterator[None]:
    """Leave the tally in build/fuzz/summary.json when the module is done."""
    yield
    write_summary()


# --- seeds --------------------------------------------------------------------------------


def small_demo(i: int) -> list[Observation]:
    """Demonstration ``i`` of a small pouring task; timings vary a little between demos."""
    base = (1_700_000_000 + 100 * i) * S
    jitter = (i * 37 % 11) * S // 100  # 0 .. 0.1 s, different in every demonstration

    def obs(hand: str, verb: str, obj: str, start: float, end: float) -> Observation:
        return Observation(
            f"demo_{i:02d}",
            hand,
            verb,
            obj,
            base + round(start * S) + jitter,
            base + round(end * S) + 2 * jitter,
        )

    return [
        obs("left", "approach", "cup", 0.0, 1.2),
        obs("left", "hold", "cup", 1.9, 6.4),
        obs("left", "retreat", "", 7.1, 8.0),
        obs("right", "approach", "milk", 0.3, 1.6),
        obs("right", "pour", "milk", 2.4, 5.9),
    ]


SMALL_SPEC: Final = """\
name = "small"
demos = 3
[noise]
jitter = 0.01
fps = 30
[[subtasks]]
name = "hand over"
[[subtasks]]
name = "tidy"
[[actions]]
verb = "hold"
object = "cup"
hand = "left"
duration = { mean = 2.0, std = 0.2 }
subtask = "hand over"
[[actions]]
verb = "pour"
object = "milk"
hand = "right"
duration = { mean = 1.0, std = 0.1 }
subtask = "hand over"
[[actions]]
verb = "wipe"
hand = "both"
duration = { mean = 0.8, std = 0.1 }
subtask = "tidy"
[[constraints]]
a1 = "hold cup"
relation = "contains"
a2 = "pour milk"
offsets = { "start-start" = { mean = 0.4, std = 0.05 }, "end-end" = { mean = 0.4, std = 0.05 } }
[[precedences]]
before = "hand over"
after = "tidy"
"""


@dataclass(frozen=True, slots=True)
class Seeds:
    """The real artefacts that cases mutate (file contents, and where they live)."""

    apkm: bytes
    samples: bytes
    constraints: bytes
    specs: dict[str, bytes]


@pytest.fixture(scope="module")
def seeds(tmp_path_factory: pytest.TempPathFactory) -> Seeds:
    folder = tmp_path_factory.mktemp("seeds")
    writers.write_csv(folder / "labels.csv", [o for i in range(4) for o in small_demo(i)])
    extract([folder / "labels.csv"], folder / "keypoints.parquet", show_progress=False)
    fit(folder / "keypoints.parquet", folder / "apkm.json", show_progress=False)
    infer(folder / "apkm.json", folder / "constraints.json")
    pouring = ROOT / "sample_logs" / "specs" / "pouring.toml"
    return Seeds(
        apkm=(folder / "apkm.json").read_bytes(),
        samples=(folder / "apkm.samples.parquet").read_bytes(),
        constraints=(folder / "constraints.json").read_bytes(),
        specs={"small.toml": SMALL_SPEC.encode(), "pouring.toml": pouring.read_bytes()},
    )


# --- mutations ----------------------------------------------------------------------------

# The model's own action names, and names it does not know, for the values of mutations.
ACTION_NAMES: Final = ("approach cup", "hold cup", "pour milk", "retreat", "unknown", "")


@st.composite
def mutated_artefact(draw: st.DrawFn, seed: bytes) -> bytes:
    """A JSON artefact with its document (three times in four) or its bytes mutated."""
    if draw(st.integers(0, 3)) == 0:
        return draw(mutated_bytes(seed))
    doc: Json = draw(mutated_json(json.loads(seed)))
    if isinstance(doc, dict) and draw(st.booleans()):
        # An action the rest of the model does not know, where names are listed.
        key = draw(st.sampled_from(["actions", "subtasks", "sttcs", "pairs", "ssttcs"]))
        if isinstance(doc.get(key), list) and doc[key]:
            item = doc[key][draw(st.integers(0, len(doc[key]) - 1))]
            name = draw(st.sampled_from(ACTION_NAMES))
            if isinstance(item, dict) and "a1" in item:
                item["a1"] = name
            elif isinstance(item, list) and item:
                item[0] = name
            else:
                doc[key][0] = name
    return json_bytes(doc)


def _toml_value(value: Json) -> str:
    """``value`` as a TOML inline value; ``None``, which TOML lacks, as an empty table."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, float) and not math.isfinite(value):
        text = "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    elif isinstance(value, int | float):
        text = repr(value)
    elif isinstance(value, str):
        text = json.dumps(value)  # a TOML basic string: the same escapes
    elif isinstance(value, list):
        text = "[" + ", ".join(_toml_value(v) for v in value) + "]"
    elif isinstance(value, dict):
        items = ", ".join(f"{json.dumps(str(k))} = {_toml_value(v)}" for k, v in value.items())
        text = "{" + items + "}"
    else:
        text = "{}"
    return text


def toml_text(doc: Json) -> bytes:
    """``doc`` as TOML: top-level keys, each with an inline value."""
    if not isinstance(doc, dict):
        return _toml_value(doc).encode()
    lines = [f"{json.dumps(str(k))} = {_toml_value(v)}\n" for k, v in doc.items()]
    return "".join(lines).encode("utf-8", errors="surrogateescape")


@st.composite
def mutated_spec(draw: st.DrawFn, seeds: dict[str, bytes]) -> tuple[str, bytes]:
    """A task spec (its name, its bytes) mutated as a document or as bytes."""
    name = draw(st.sampled_from(sorted(seeds)))
    if draw(st.integers(0, 3)) == 0:
        return name, draw(mutated_bytes(seeds[name]))
    return name, toml_text(draw(mutated_json(tomllib.loads(seeds[name].decode()))))


# --- the cases ----------------------------------------------------------------------------


def _check_constraints(out: Path) -> None:
    check_schema(out, "constraints.schema.json")
    read_constraints(out)


@pytest.mark.parametrize("method", ["apkm", "symbolic"])
def test_infer_survives_a_mutated_apkm(method: str, seeds: Seeds) -> None:
    @case_settings(10)
    @given(data=mutated_artefact(seeds.apkm))
    def infer_mutated(data: bytes) -> None:
        with tempfile.TemporaryDirectory() as tmp:
            apkm, out = Path(tmp) / "apkm.json", Path(tmp) / "out" / "constraints.json"
            apkm.write_bytes(data)
            # The samples file it names, for the baseline (a mutated name misses it).
            (Path(tmp) / "apkm.samples.parquet").write_bytes(seeds.samples)
            samples = Path(tmp) / "apkm.samples.parquet"
            fuzz_run(
                "infer",
                ["infer", apkm, "-o", out, "--method", method],
                names=[apkm, samples],
                outputs=[out],
                check=lambda: _check_constraints(out),
            )

    infer_mutated()


def test_the_baseline_survives_a_mutated_samples_file(seeds: Seeds) -> None:
    @case_settings(10)
    @given(data=mutated_bytes(seeds.samples))
    def infer_mutated(data: bytes) -> None:
        with tempfile.TemporaryDirectory() as tmp:
            apkm, out = Path(tmp) / "apkm.json", Path(tmp) / "out" / "constraints.json"
            samples = Path(tmp) / "apkm.samples.parquet"
            samples.write_bytes(data)
            # Its digest recorded, so that the reader goes past the SHA-256 to the table.
            doc = json.loads(seeds.apkm)
            doc["samples"]["sha256"] = hashlib.sha256(data).hexdigest()
            apkm.write_bytes(json_bytes(doc))
            fuzz_run(
                "infer/samples",
                ["infer", apkm, "-o", out, "--method", "symbolic"],
                names=[samples],
                outputs=[out],
                check=lambda: _check_constraints(out),
            )

    infer_mutated()


def _check_plan(plan: Path, mcap: Path) -> None:
    check_schema(plan, "plan.schema.json")
    read_plan(plan)
    # The plan's MCAP file is a recording that extract reads back.
    keypoints = mcap.with_suffix(".parquet")
    extract([mcap], keypoints, show_progress=False)
    read_keypoints(keypoints)


def test_plan_survives_mutated_constraints(seeds: Seeds) -> None:
    @case_settings(20)
    @given(data=mutated_artefact(seeds.constraints))
    def plan_mutated(data: bytes) -> None:
        with tempfile.TemporaryDirectory() as tmp:
            constraints = Path(tmp) / "constraints.json"
            plan, mcap = Path(tmp) / "out" / "plan.json", Path(tmp) / "out" / "plan.mcap"
            constraints.write_bytes(data)
            fuzz_run(
                "plan",
                ["plan", constraints, "-o", plan, "--mcap", mcap],
                # An infeasible model is named by its conflict, not by its file.
                names=[constraints, "error: no plan: "],
                outputs=[plan, mcap],
                check=lambda: _check_plan(plan, mcap),
            )

    plan_mutated()


def _check_report(folder: Path) -> None:
    metrics = strict_json(folder / "metrics.json")
    assert metrics["schema"] == "metrics/1"
    assert (folder / "report.html").read_text(encoding="utf-8").startswith("<!DOCTYPE html>")


def test_report_survives_mutated_constraints(seeds: Seeds) -> None:
    @case_settings(4)
    @given(data=mutated_artefact(seeds.constraints))
    def report_mutated(data: bytes) -> None:
        with tempfile.TemporaryDirectory() as tmp:
            constraints, folder = Path(tmp) / "constraints.json", Path(tmp) / "report"
            constraints.write_bytes(data)
            fuzz_run(
                "report",
                ["report", constraints, "-o", folder],
                names=[constraints],
                outputs=[folder / "report.html", folder / "metrics.json"],
                check=lambda: _check_report(folder),
            )

    report_mutated()


def _check_synth(folder: Path, fmt: str, spec: bytes) -> None:
    check_schema(folder / "truth.json", "truth.schema.json")
    read_truth(folder / "truth.json")
    assert (folder / "spec.toml").read_bytes() == spec
    # What synth writes, extract reads.
    extract([folder / fmt], folder / "keypoints.parquet", show_progress=False)
    read_keypoints(folder / "keypoints.parquet")


def test_synth_survives_a_mutated_task_spec(seeds: Seeds) -> None:
    @case_settings(10)
    @given(spec=mutated_spec(seeds.specs), fmt=st.sampled_from(FORMATS))
    def synth_mutated(spec: tuple[str, bytes], fmt: str) -> None:
        name, data = spec
        with tempfile.TemporaryDirectory() as tmp:
            path, out = Path(tmp) / name, Path(tmp) / "out"
            path.write_bytes(data)
            fuzz_run(
                "synth",
                ["synth", path, "-o", out, "--demos", "2", "--format", fmt],
                names=[path],
                outputs=[out / fmt, out / "truth.json", out / "spec.toml"],
                check=lambda: _check_synth(out, fmt, data),
            )

    synth_mutated()


# --- the schema check ---------------------------------------------------------------------


def _documents(seeds: Seeds) -> dict[str, Json]:
    """A real document of each contract the readers check, by contract."""
    return {
        "apkm.schema.json": json.loads(seeds.apkm),
        "constraints.schema.json": json.loads(seeds.constraints),
        "truth.schema.json": json.loads(
            (ROOT / "sample_logs" / "pouring" / "truth.json").read_text()
        ),
        "task_spec.schema.json": tomllib.loads(seeds.specs["pouring.toml"].decode()),
        "action_segment.schema.json": json.loads(observation_to_json(small_demo(0)[0])),
    }


@pytest.mark.parametrize(
    "contract",
    [
        "apkm.schema.json",
        "constraints.schema.json",
        "truth.schema.json",
        "task_spec.schema.json",
        "action_segment.schema.json",
    ],
)
def test_the_fast_schema_check_and_jsonschema_agree(seeds: Seeds, contract: str) -> None:
    """``schema_error`` trusts fastjsonschema's "valid": jsonschema must say the same.

    On mutated real documents (dropped keys, wrong types, huge, NaN or infinite numbers,
    unknown names), either verdict; a disagreement would let a bad document through, or
    leave a good one refused with no reason.
    """
    reference = Draft202012Validator(load_json_contract(contract))
    seed = _documents(seeds)[contract]
    assert schema_error(seed, contract) is None

    @case_settings(150)
    @given(st.data())
    def agree(data: st.DataObject) -> None:
        doc = data.draw(mutated_json(seed))
        found = schema_error(doc, contract)
        assert (found is None) == reference.is_valid(doc), found

    agree()
