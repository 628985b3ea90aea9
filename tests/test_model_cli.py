"""``ttm-pipe fit``, ``infer``, ``report`` and ``sweep`` on a small real task, and their errors.

The task: four bimanual demonstrations, written as a CSV label file by the real writer
and read by ``ttm-pipe extract``. The left hand approaches, holds and places a cup; the
right hand pours milk and places it while the cup is held, then retreats. Both hands
also have ``idle`` and ``unknown`` segments, which ``fit`` drops by default. The start
and end times vary by up to 0.1 s from one demonstration to the next.

Fitting the APKM of this table takes a few seconds, so the artefacts most tests read
are made once per module (:func:`built`); tests that change one work on a copy.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from hashlib import sha256
from itertools import product
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
from conftest import S, error_line
from jsonschema import Draft202012Validator
from typer.testing import Result

from pipeline.io.apkm import read_apkm, samples_schema, write_apkm
from pipeline.io.digest import sha256_of
from pipeline.io.keypoints import read_keypoints
from pipeline.io.truth import write_truth
from pipeline.io.writers import write_csv
from pipeline.model.actions import Observation
from pipeline.model.evaluation.truth import Truth, TruthConstraint
from pipeline.model.mixture import DEFAULT_MIN_STD
from pipeline.model.relations.allen import KEYPOINTS, mirror
from pipeline.stages.extract import extract
from pipeline.stages.fit import fit, fit_table

Cli = Callable[..., Result]

ROOT = Path(__file__).resolve().parent.parent
PREVIOUS = b"the artefact of an earlier run\n"
EPOCH_NS = 1_700_000_000 * S
# Per demonstration: shifts (s) of the cup's hand-over, of the end of holding, of the
# start of pouring and of everything the right hand does after pouring.
JITTER = (
    (0.0, 0.0, 0.0, 0.0),
    (0.1, 0.05, -0.1, 0.02),
    (-0.1, -0.05, 0.1, -0.03),
    (0.05, 0.08, 0.05, 0.06),
)
ACTIONS = ("approach cup", "hold cup", "place cup", "place milk", "pour milk", "retreat")


def schema(name: str) -> dict[str, Any]:
    result: dict[str, Any] = json.loads((ROOT / "schemas" / name).read_text(encoding="utf-8"))
    return result


def valid(path: Path, contract: str) -> dict[str, Any]:
    """Return the JSON document in ``path`` after checking it against ``schemas/<contract>``."""
    doc: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    errors = Draft202012Validator(schema(contract)).iter_errors(doc)
    assert [f"{list(e.absolute_path)}: {e.message}" for e in errors] == []
    return doc


def demonstration(i: int) -> list[Observation]:
    a, b, c, d = JITTER[i]
    demo_id, base = f"demo_{i + 1:02d}", EPOCH_NS + i * 20 * S

    def obs(hand: str, verb: str, obj: str, start: float, end: float) -> Observation:
        return Observation(
            demo_id, hand, verb, obj, base + round(start * S), base + round(end * S)
        )

    return [
        obs("left", "approach", "cup", 0.0, 1.0 + a),
        obs("left", "hold", "cup", 1.0 + a, 6.0 + b),
        obs("left", "place", "cup", 6.0 + b, 6.8 + b),
        obs("left", "idle", "", 6.8 + b, 8.0),
        obs("right", "idle", "", 0.0, 1.5 + c),
        obs("right", "pour", "milk", 2.0 + c, 5.0 + d),
        obs("right", "place", "milk", 5.2 + d, 5.7 + d),
        obs("right", "unknown", "", 5.7 + d, 6.0 + d),
        obs("right", "retreat", "", 6.2 + d, 7.2 + d),
    ]


def truth_of(task: str) -> Truth:
    def c(a1: str, relation: Any, a2: str) -> TruthConstraint:
        return TruthConstraint(a1, relation, a2, "specified")

    return Truth(
        task=task,
        actions=ACTIONS,
        sttcs=(
            c("approach cup", "meets", "hold cup"),
            c("hold cup", "contains", "pour milk"),
            c("hold cup", "meets", "place cup"),
            c("place milk", "after", "pour milk"),
            c("place milk", "before", "retreat"),
        ),
        ambiguous=(),
        subtasks=(ACTIONS,),
        subtask_names=("pour milk into the cup",),
        subtask_precedences=(),
    )


def labels(path: Path, demos: range) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_csv(path, [o for i in demos for o in demonstration(i)])
    return path


@dataclass(frozen=True)
class Built:
    csv: Path
    keypoints: Path
    apkm: Path
    truth: Path


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> Built:
    """The four demonstrations as labels.csv, keypoints.parquet, apkm.json and truth.json."""
    folder = tmp_path_factory.mktemp("task")
    csv = labels(folder / "labels.csv", range(4))
    keypoints = folder / "keypoints.parquet"
    extract([csv], keypoints, show_progress=False)
    fit(keypoints, folder / "apkm.json", show_progress=False)
    write_truth(truth_of("cup and milk"), folder / "truth.json")
    return Built(csv, keypoints, folder / "apkm.json", folder / "truth.json")


def ok(result: Result) -> Result:
    assert result.exit_code == 0, result.output
    assert result.stdout == ""
    assert "error" not in result.stderr
    return result


def fails_cleanly(cli: Cli, out: Path, *args: str | Path, previous: Path | None = None) -> str:
    """Run ``args -o out`` to a new output, then over an existing one; return the error.

    Both runs fail with the same one error line. The first writes nothing; the second
    leaves the existing output (``previous``, by default ``out`` itself) byte for byte as
    it was, and no temporary file beside it.
    """
    previous = previous or out
    line = error_line(cli(*args, "-o", out))
    assert not out.exists()
    assert not out.parent.exists() or not any(out.parent.iterdir())
    previous.parent.mkdir(parents=True, exist_ok=True)
    previous.write_bytes(PREVIOUS)
    assert error_line(cli(*args, "-o", out)) == line
    assert previous.read_bytes() == PREVIOUS
    assert list(previous.parent.iterdir()) == [previous]
    return line


def gmms(doc: dict[str, Any]) -> list[dict[str, Any]]:
    return [gmm for pair in doc["pairs"] for gmm in pair["gmms"].values()]


# --- the pipeline ------------------------------------------------------------------------


@pytest.mark.slow
def test_extract_fit_infer_report_run_and_every_artefact_matches_its_schema(
    cli: Cli, tmp_path: Path
) -> None:
    csv = labels(tmp_path / "rec" / "labels.csv", range(4))
    keypoints, apkm = tmp_path / "keypoints.parquet", tmp_path / "apkm.json"
    constraints, truth = tmp_path / "constraints.json", tmp_path / "truth.json"
    write_truth(truth_of("cup and milk"), truth)

    ok(cli("extract", csv, "-o", keypoints))
    fitted = ok(cli("fit", keypoints, "-o", apkm))
    assert fitted.stderr.splitlines() == [
        f"fit: 15 action pairs of 6 actions from 4 demonstrations -> {apkm}"
    ]
    inferred = ok(cli("infer", apkm, "-o", constraints))
    assert inferred.stderr.startswith("infer: ")
    reported = ok(cli("report", constraints, "--truth", truth, "-o", tmp_path / "report"))

    apkm_doc = valid(apkm, "apkm.schema.json")
    assert apkm_doc["actions"] == list(ACTIONS)
    assert apkm_doc["input"]["path"] == "keypoints.parquet"  # relative to apkm.json
    assert apkm_doc["input"]["sha256"] == sha256(keypoints.read_bytes()).hexdigest()
    doc = valid(constraints, "constraints.schema.json")
    assert doc["input"]["path"] == "apkm.json"
    assert doc["input"]["sha256"] == sha256(apkm.read_bytes()).hexdigest()
    [sttc] = [c for c in doc["sttcs"] if (c["a1"], c["a2"]) == ("hold cup", "pour milk")]
    assert sttc["relation"] == "contains"
    valid(truth, "truth.schema.json")
    # The report found the APKM and the keypoint table through the recorded inputs.
    assert "note:" not in reported.stderr
    assert "recall 1.000" in reported.stderr
    metrics = json.loads((tmp_path / "report" / "metrics.json").read_text(encoding="utf-8"))
    assert metrics["recall"] == 1.0
    assert metrics["counts"]["sttcs"] == len(doc["sttcs"])
    names = {p.name for p in (tmp_path / "report").iterdir()}
    assert {"report.html", "metrics.json", "graph.png", "timeline.png"} <= names
    assert "gmm_hold_cup__pour_milk.png" in names


def test_fit_drops_idle_and_unknown_by_default(built: Built) -> None:
    doc = valid(built.apkm, "apkm.schema.json")
    assert doc["actions"] == list(ACTIONS)
    assert set(doc["durations"]) == set(ACTIONS)
    assert not {"idle", "unknown"} & {a for p in doc["pairs"] for a in (p["a1"], p["a2"])}
    assert doc["parameters"]["ignore"] == ["idle", "unknown"]


def test_fit_drops_an_action_listed_by_its_id_and_keeps_its_verb_elsewhere(
    cli: Cli, built: Built, tmp_path: Path
) -> None:
    out = tmp_path / "apkm.json"
    ok(cli("fit", built.keypoints, "-o", out, "--ignore", "idle, unknown, place milk"))
    doc = valid(out, "apkm.schema.json")
    assert doc["actions"] == [a for a in ACTIONS if a != "place milk"]
    assert "place cup" in doc["actions"]
    assert doc["parameters"]["ignore"] == ["idle", "unknown", "place milk"]


@pytest.mark.parametrize("min_std", [0.05, 0.3])
def test_fit_keeps_every_gmm_std_at_least_min_std(
    cli: Cli, built: Built, tmp_path: Path, min_std: float
) -> None:
    out = tmp_path / "apkm.json"
    ok(cli("fit", built.keypoints, "-o", out, "--min-std", min_std))
    doc = valid(out, "apkm.schema.json")
    stds = [s for gmm in gmms(doc) for s in gmm["stds"]]
    assert len(stds) >= 60
    assert min(stds) >= min_std
    assert doc["parameters"]["mixture"]["min_std"] == min_std


def test_fit_of_a_single_demonstration_gives_one_component_per_set_at_the_floor(
    cli: Cli, tmp_path: Path
) -> None:
    keypoints, out = tmp_path / "keypoints.parquet", tmp_path / "apkm.json"
    ok(cli("extract", labels(tmp_path / "labels.csv", range(1)), "-o", keypoints))
    fitted = ok(cli("fit", keypoints, "-o", out))
    assert fitted.stderr.splitlines() == [
        f"fit: 15 action pairs of 6 actions from 1 demonstration -> {out}"
    ]
    doc = valid(out, "apkm.schema.json")
    samples = pq.read_table(out.with_name("apkm.samples.parquet")).to_pandas()
    for pair in doc["pairs"]:
        rows = samples[(samples["a1"] == pair["a1"]) & (samples["a2"] == pair["a2"])]
        assert len(rows) == pair["n"] == 1
        for key, gmm in pair["gmms"].items():
            [value] = rows[key].tolist()
            assert pair["support"][key] == [value, value]
            assert gmm["weights"] == [1.0]
            assert gmm["means"] == [pytest.approx(value, abs=1e-9)]
            assert gmm["stds"] == [DEFAULT_MIN_STD]
            assert (gmm["n"], len(gmm["bic"])) == (1, 1)
    # hold cup contains pour milk by 1 s at the start and at the end.
    pair = next(p for p in doc["pairs"] if (p["a1"], p["a2"]) == ("hold cup", "pour milk"))
    assert pair["gmms"]["ss"]["means"] == [pytest.approx(-1.0)]
    assert pair["gmms"]["ee"]["means"] == [pytest.approx(1.0)]
    ok(cli("infer", out, "-o", tmp_path / "constraints.json"))
    doc = valid(tmp_path / "constraints.json", "constraints.schema.json")
    assert {"a1": "hold cup", "relation": "contains", "a2": "pour milk", "degree": 1.0} in doc[
        "sttcs"
    ]


def test_fit_twice_gives_identical_bytes(cli: Cli, built: Built, tmp_path: Path) -> None:
    first, second = tmp_path / "a" / "apkm.json", tmp_path / "b" / "apkm.json"
    ok(cli("fit", built.keypoints, "-o", first))
    ok(cli("fit", built.keypoints, "-o", second))
    assert first.read_bytes() == second.read_bytes()
    samples = [p.with_name("apkm.samples.parquet").read_bytes() for p in (first, second)]
    assert samples[0] == samples[1]
    # The stage called directly (the module's fixture) writes the same bytes too; its
    # input's path is relative to the output's folder, so the same one beside it, and
    # its samples file is named after it.
    third = built.apkm.with_name("apkm_cli.json")
    ok(cli("fit", built.keypoints, "-o", third))
    sidecar = built.apkm.with_name("apkm_cli.samples.parquet")
    assert sidecar.read_bytes() == built.apkm.with_name("apkm.samples.parquet").read_bytes()
    renamed = third.read_bytes().replace(b'"apkm_cli.samples.parquet"', b'"apkm.samples.parquet"')
    assert renamed == built.apkm.read_bytes()


def test_fit_with_the_sklearn_fitter_records_it_and_infers_the_same_sttcs(
    cli: Cli, built: Built, tmp_path: Path
) -> None:
    assert valid(built.apkm, "apkm.schema.json")["parameters"]["fitter"] == "batched"
    apkm = tmp_path / "apkm.json"
    ok(cli("fit", built.keypoints, "-o", apkm, "--fitter", "sklearn"))
    assert valid(apkm, "apkm.schema.json")["parameters"]["fitter"] == "sklearn"
    ok(cli("infer", apkm, "-o", tmp_path / "sklearn.json"))
    ok(cli("infer", built.apkm, "-o", tmp_path / "batched.json"))
    reference = json.loads((tmp_path / "sklearn.json").read_text())["sttcs"]
    batched = json.loads((tmp_path / "batched.json").read_text())["sttcs"]
    assert [(c["a1"], c["relation"], c["a2"]) for c in batched] == [
        (c["a1"], c["relation"], c["a2"]) for c in reference
    ]


def test_fit_rejects_an_unknown_fitter(cli: Cli, built: Built, tmp_path: Path) -> None:
    result = cli("fit", built.keypoints, "-o", tmp_path / "apkm.json", "--fitter", "magic")
    assert result.exit_code == 2
    assert not (tmp_path / "apkm.json").exists()


# --- infer -------------------------------------------------------------------------------


def test_infer_symbolic_gives_degrees_that_are_shares_of_the_demonstrations(
    cli: Cli, built: Built, tmp_path: Path
) -> None:
    out = tmp_path / "constraints.json"
    ok(cli("infer", built.apkm, "-o", out, "--method", "symbolic"))
    doc = valid(out, "constraints.schema.json")
    assert doc["parameters"]["method"] == "symbolic"
    assert len(doc["relations"]) == 15
    for pair in doc["relations"]:
        assert sum(pair["degrees"].values()) == pytest.approx(1.0)
        assert {d * 4 for d in pair["degrees"].values()} <= {0.0, 1.0, 2.0, 3.0, 4.0}
    assert {"a1": "hold cup", "relation": "contains", "a2": "pour milk", "degree": 1.0} in doc[
        "sttcs"
    ]


def test_infer_records_epsilon_and_tau_and_keeps_no_sttc_below_tau(
    cli: Cli, built: Built, tmp_path: Path
) -> None:
    out = tmp_path / "constraints.json"
    ok(cli("infer", built.apkm, "-o", out, "--epsilon", "0.2", "--tau", "0.8"))
    doc = valid(out, "constraints.schema.json")
    parameters = doc["parameters"]
    assert (parameters["epsilon"], parameters["tau"], parameters["method"]) == (0.2, 0.8, "apkm")
    # The fit's parameters come along.
    assert parameters["ignore"] == ["idle", "unknown"]
    assert parameters["mixture"]["min_std"] == DEFAULT_MIN_STD
    assert doc["sttcs"]
    assert all(c["degree"] >= 0.8 for c in doc["sttcs"])


# --- the samples file ------------------------------------------------------------------


def copied(built: Built, folder: Path) -> tuple[Path, Path]:
    """``apkm.json`` and its samples file copied into ``folder``, with the keypoints."""
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(built.keypoints, folder / "keypoints.parquet")
    for name in ("apkm.json", "apkm.samples.parquet"):
        shutil.copy(built.apkm.with_name(name), folder / name)
    return folder / "apkm.json", folder / "apkm.samples.parquet"


def test_the_samples_file_holds_every_observation_pair_and_reads_back_as_fitted(
    built: Built, tmp_path: Path
) -> None:
    fitted = fit_table(read_keypoints(built.keypoints))
    path = tmp_path / "apkm.json"
    write_apkm(fitted, path, {"path": "keypoints.parquet", "sha256": "0" * 64})
    doc = valid(path, "apkm.schema.json")
    sidecar = tmp_path / "apkm.samples.parquet"
    assert doc["samples"] == {"path": sidecar.name, "sha256": sha256_of(sidecar)}
    table = pq.read_table(sidecar)
    assert table.schema.remove_metadata().equals(samples_schema())
    assert table.num_rows == sum(p.n for p in fitted.pairs.values())
    read, _ = read_apkm(path)
    assert read.pairs.keys() == fitted.pairs.keys()
    for key, pair in fitted.pairs.items():
        back = read.pairs[key]
        assert (back.n, dict(back.support)) == (pair.n, dict(pair.support))
        for k in KEYPOINTS:
            assert back.samples[k].tolist() == pair.samples[k].tolist()
            assert back.mixtures[k].means.tolist() == pair.mixtures[k].means.tolist()
            # The mirror reads the same file, negated.
            mirrored = read.pair(key[1], key[0])
            assert mirrored is not None
            assert mirrored.samples[k].tolist() == (-pair.samples[mirror(k)]).tolist()


def test_infer_by_the_apkm_method_never_reads_the_samples_file(
    cli: Cli, built: Built, tmp_path: Path
) -> None:
    apkm, sidecar = copied(built, tmp_path / "model")
    constraints = apkm.with_name("constraints.json")
    ok(cli("infer", apkm, "-o", constraints))
    ok(cli("infer", apkm, "-o", tmp_path / "symbolic.json", "--method", "symbolic"))
    expected = constraints.read_bytes()
    sidecar.unlink()
    ok(cli("infer", apkm, "-o", constraints))
    assert constraints.read_bytes() == expected
    # The baseline needs it, and names it; the report notes it and leaves the GMMs out,
    # as it does for a missing APKM.
    out = tmp_path / "out" / "constraints.json"
    line = fails_cleanly(cli, out, "infer", apkm, "--method", "symbolic")
    reason = (
        f"{sidecar}: no such file (the keypoint differences of apkm.json); "
        "refit it (ttm-pipe fit KEYPOINTS -o APKM)"
    )
    assert line == f"error: {reason}"
    report = tmp_path / "report"
    done = cli("report", constraints, "-o", report)
    assert done.exit_code == 0, done.output
    assert f"report: note: the APKM's samples cannot be read ({reason}); GMMs left out" in (
        done.stderr.splitlines()
    )
    pictures = {p.name for p in report.iterdir()}
    assert "timeline.png" in pictures
    assert not [name for name in pictures if name.startswith("gmm_")]


def test_a_samples_file_changed_since_the_fit_is_refused_by_its_sha256(
    cli: Cli, built: Built, tmp_path: Path
) -> None:
    apkm, sidecar = copied(built, tmp_path / "model")
    data = bytearray(sidecar.read_bytes())
    data[len(data) // 2] ^= 0x01
    sidecar.write_bytes(bytes(data))
    recorded = json.loads(apkm.read_text(encoding="utf-8"))["samples"]["sha256"]
    out = tmp_path / "out" / "constraints.json"
    line = fails_cleanly(cli, out, "infer", apkm, "--method", "symbolic")
    assert line == (
        f"error: {sidecar}: SHA-256 {sha256(data).hexdigest()} is not the {recorded} "
        "apkm.json records: changed since the fit; refit it (ttm-pipe fit KEYPOINTS -o APKM)"
    )


def recorded_as(apkm: Path, table: pa.Table) -> Path:
    """Replace the samples file of ``apkm`` by ``table``, its digest recorded in ``apkm``."""
    sidecar = apkm.with_name("apkm.samples.parquet")
    pq.write_table(table, sidecar)
    doc = json.loads(apkm.read_text(encoding="utf-8"))
    doc["samples"]["sha256"] = sha256_of(sidecar)
    apkm.write_text(json.dumps(doc), encoding="utf-8")
    return sidecar


def test_a_samples_file_of_other_columns_is_refused(
    cli: Cli, built: Built, tmp_path: Path
) -> None:
    apkm, sidecar = copied(built, tmp_path / "model")
    table = pq.read_table(sidecar)
    recorded_as(apkm, table.drop_columns(["ee"]))
    out = tmp_path / "out" / "constraints.json"
    line = fails_cleanly(cli, out, "infer", apkm, "--method", "symbolic")
    assert line.startswith(f"error: {sidecar}: columns do not match apkm_samples.schema.json: ")
    recorded_as(apkm, table.replace_schema_metadata({}))
    again = tmp_path / "again" / "constraints.json"
    line = fails_cleanly(cli, again, "infer", apkm, "--method", "symbolic")
    assert line == (
        f"error: {sidecar}: not an APKM samples table of version apkm_samples/1 (found 'no tag')"
    )


def difference(name: str) -> pa.Field[pa.DataType]:
    return pa.field(name, pa.float64(), nullable=False)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda t: t.slice(1), "rows; apkm.json records"),
        (lambda t: t.take(list(range(t.num_rows))[::-1]), "not the pairs apkm.json lists"),
        (
            lambda t: t.set_column(2, difference("ss"), pc.add(t.column("ss"), 1.0)),
            "the range of ss is not the one apkm.json records",
        ),
        (
            lambda t: t.set_column(5, difference("ee"), pc.multiply(t.column("ee"), np.nan)),
            "column ee: holds a difference that is NaN or infinite",
        ),
        (
            lambda t: t.set_column(3, difference("se"), pc.multiply(t.column("se"), 1e300)),
            "e+300 s is beyond any time of a keypoint table",
        ),
    ],
    ids=["a row short", "pairs reordered", "another range", "nan", "beyond a time"],
)
def test_a_samples_file_that_does_not_match_its_apkm_is_refused(
    cli: Cli,
    built: Built,
    tmp_path: Path,
    change: Callable[[pa.Table], pa.Table],
    message: str,
) -> None:
    apkm, sidecar = copied(built, tmp_path / "model")
    recorded_as(apkm, change(pq.read_table(sidecar)))
    out = tmp_path / "out" / "constraints.json"
    line = fails_cleanly(cli, out, "infer", apkm, "--method", "symbolic")
    assert line.startswith(f"error: {sidecar}: ")
    assert message in line


def test_an_apkm_file_names_its_samples_file_in_its_own_folder_only(
    cli: Cli, built: Built, tmp_path: Path
) -> None:
    apkm, _ = copied(built, tmp_path / "model")
    doc = json.loads(apkm.read_text(encoding="utf-8"))
    doc["samples"]["path"] = "../elsewhere.parquet"
    apkm.write_text(json.dumps(doc), encoding="utf-8")
    out = tmp_path / "out" / "constraints.json"
    line = fails_cleanly(cli, out, "infer", apkm)
    assert line.startswith(f"error: {apkm}: samples/path: does not match apkm.schema.json")


def test_fit_writes_neither_file_when_the_samples_file_cannot_be_written(
    cli: Cli, built: Built, tmp_path: Path
) -> None:
    out = tmp_path / "out" / "apkm.json"
    (tmp_path / "out" / "apkm.samples.parquet").mkdir(parents=True)
    line = error_line(cli("fit", built.keypoints, "-o", out))
    assert line == (
        f"error: {out.with_name('apkm.samples.parquet')}: is a directory; "
        "give the path of the file to write"
    )
    assert sorted(p.name for p in out.parent.iterdir()) == ["apkm.samples.parquet"]


# --- errors ------------------------------------------------------------------------------


def test_infer_rejects_a_missing_apkm_file(cli: Cli, tmp_path: Path) -> None:
    missing = tmp_path / "build" / "apkm.json"
    line = fails_cleanly(cli, tmp_path / "out" / "constraints.json", "infer", missing)
    assert line == f"error: {missing}: no such file"


def test_infer_rejects_a_truncated_apkm_file(cli: Cli, built: Built, tmp_path: Path) -> None:
    broken = tmp_path / "apkm.json"
    broken.write_bytes(built.apkm.read_bytes()[:500])
    line = fails_cleanly(cli, tmp_path / "out" / "constraints.json", "infer", broken)
    assert line.startswith(f"error: {broken}: not a JSON file (")


def test_infer_rejects_an_apkm_file_of_another_version(
    cli: Cli, built: Built, tmp_path: Path
) -> None:
    doc = json.loads(built.apkm.read_text(encoding="utf-8"))
    newer = tmp_path / "apkm.json"
    newer.write_text(json.dumps(doc | {"schema": "apkm/3"}), encoding="utf-8")
    line = fails_cleanly(cli, tmp_path / "out" / "constraints.json", "infer", newer)
    assert line.startswith(f"error: {newer}: schema: ")
    assert "version apkm/2" in line
    assert "'apkm/3'" in line


def test_infer_rejects_an_apkm_file_of_an_older_version_saying_to_refit(
    cli: Cli, built: Built, tmp_path: Path
) -> None:
    # An apkm/1 file: the differences inline, in each pair's samples lists.
    doc = json.loads(built.apkm.read_text(encoding="utf-8"))
    del doc["samples"]
    for pair in doc["pairs"]:
        pair["samples"] = {k: [low, high] for k, (low, high) in pair.pop("support").items()}
        del pair["n"]
    old = tmp_path / "apkm.json"
    old.write_text(json.dumps(doc | {"schema": "apkm/1"}), encoding="utf-8")
    line = fails_cleanly(cli, tmp_path / "out" / "constraints.json", "infer", old)
    assert line == (
        f"error: {old}: schema: written by an older ttm-pipe (apkm/1; this one reads "
        "apkm/2); refit it (ttm-pipe fit KEYPOINTS -o APKM)"
    )


def test_infer_rejects_an_apkm_file_that_breaks_the_schema_naming_the_key(
    cli: Cli, built: Built, tmp_path: Path
) -> None:
    doc = json.loads(built.apkm.read_text(encoding="utf-8"))
    doc["pairs"][2]["gmms"]["ee"]["stds"][0] = -0.5
    bad = tmp_path / "apkm.json"
    bad.write_text(json.dumps(doc), encoding="utf-8")
    line = fails_cleanly(cli, tmp_path / "out" / "constraints.json", "infer", bad)
    assert line.startswith(
        f"error: {bad}: pairs/2/gmms/ee/stds/0: does not match apkm.schema.json"
    )
    assert "-0.5" in line


def test_infer_rejects_a_keypoint_table(cli: Cli, built: Built, tmp_path: Path) -> None:
    keypoints = tmp_path / "keypoints.parquet"
    shutil.copy(built.keypoints, keypoints)
    line = fails_cleanly(cli, tmp_path / "out" / "constraints.json", "infer", keypoints)
    assert line.startswith(f"error: {keypoints}: not a JSON file")


@pytest.mark.parametrize(
    ("option", "message"),
    [
        (("--tau", "1.5"), "--tau must lie in [0, 1], got 1.5"),
        (("--tau", "-0.1"), "--tau must lie in [0, 1], got -0.1"),
        (("--tau", "nan"), "--tau must lie in [0, 1], got nan"),
        (("--epsilon", "-0.1"), "--epsilon must be >= 0, got -0.1"),
    ],
    ids=["tau-above-1", "tau-below-0", "tau-nan", "epsilon-negative"],
)
def test_infer_rejects_a_parameter_out_of_range(
    cli: Cli, built: Built, tmp_path: Path, option: tuple[str, str], message: str
) -> None:
    out = tmp_path / "out" / "constraints.json"
    assert fails_cleanly(cli, out, "infer", built.apkm, *option) == f"error: {message}"


def test_fit_rejects_a_file_that_is_not_parquet(cli: Cli, built: Built, tmp_path: Path) -> None:
    line = fails_cleanly(cli, tmp_path / "out" / "apkm.json", "fit", built.csv)
    assert line.startswith(f"error: {built.csv}: not a readable Parquet file: ")


def test_fit_rejects_a_min_std_that_is_not_positive(
    cli: Cli, built: Built, tmp_path: Path
) -> None:
    line = fails_cleanly(
        cli, tmp_path / "out" / "apkm.json", "fit", built.keypoints, "--min-std", "0"
    )
    assert line == "error: --min-std must be positive, got 0.0"


@pytest.mark.parametrize(
    ("verbs", "ignore", "left"),
    [
        (
            ("idle", "hold", "unknown"),
            "idle,unknown",
            "1 action(s) left after ignoring idle, unknown",
        ),
        (
            ("idle", "hold", "pour"),
            "idle,pour,hold",
            "0 action(s) left after ignoring idle, pour, hold",
        ),
    ],
    ids=["one-action-besides-idle-and-unknown", "every-action-ignored"],
)
def test_fit_rejects_a_table_with_fewer_than_two_actions_after_ignoring(
    cli: Cli, tmp_path: Path, verbs: tuple[str, ...], ignore: str, left: str
) -> None:
    csv = tmp_path / "labels.csv"
    write_csv(
        csv,
        [Observation("d1", "left", verb, "", i * S, (i + 1) * S) for i, verb in enumerate(verbs)],
    )
    keypoints = tmp_path / "keypoints.parquet"
    ok(cli("extract", csv, "-o", keypoints))
    out = tmp_path / "out" / "apkm.json"
    line = fails_cleanly(cli, out, "fit", keypoints, "--ignore", ignore)
    assert line == f"error: {keypoints}: {left}; the APKM needs at least two"


def test_report_rejects_a_truncated_constraints_file(
    cli: Cli, built: Built, tmp_path: Path
) -> None:
    good = tmp_path / "good.json"
    ok(cli("infer", built.apkm, "-o", good))
    broken = tmp_path / "constraints.json"
    broken.write_bytes(good.read_bytes()[:300])
    out = tmp_path / "out" / "report"
    line = fails_cleanly(
        cli, out, "report", broken, "--truth", built.truth, previous=out / "report.html"
    )
    assert line.startswith(f"error: {broken}: not a JSON file (")


# --- sweep -------------------------------------------------------------------------------


def test_sweep_writes_one_row_per_dataset_method_and_tau(
    cli: Cli, built: Built, tmp_path: Path
) -> None:
    # A second dataset: the first demonstration alone, with a truth of its own name.
    one = tmp_path / "one"
    ok(cli("extract", labels(one / "labels.csv", range(1)), "-o", one / "keypoints.parquet"))
    ok(cli("fit", one / "keypoints.parquet", "-o", one / "apkm.json"))
    write_truth(truth_of("one demonstration"), one / "truth.json")
    out = tmp_path / "sweep"
    result = ok(
        cli(
            "sweep",
            built.apkm,
            one / "apkm.json",
            "--truth",
            built.truth,
            "--truth",
            one / "truth.json",
            "--taus",
            "0.5,0.8,0.95",
            "-o",
            out,
        )
    )
    csv, png = out / "sweep.csv", out / "sweep.png"
    assert result.stderr.splitlines() == [f"sweep: 12 rows -> {csv}, {png}"]
    table = pd.read_csv(csv)
    keys = list(zip(table["dataset"], table["method"], table["tau"], strict=True))
    datasets = ("cup and milk", "one demonstration")
    assert sorted(keys) == sorted(product(datasets, ("apkm", "symbolic"), (0.5, 0.8, 0.95)))
    assert table["precision"].between(0, 1).all()
    assert table["recall"].between(0, 1).all()
    assert png.read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
