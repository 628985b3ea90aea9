"""``ttm-pipe fit --jobs N`` and ``--scheduler``: the same apkm.json however the fit runs.

The table: three demonstrations of fourteen actions (seven per hand, one after the
other, with a per-demonstration drift), written as CSV labels by the real writer and
read by the extract stage: 91 pairs, so that the fit has two chunks of pairs to share
out (a table of up to 64 pairs is one chunk and is fitted in the main process).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pandas as pd
import pytest
from conftest import S, error_line
from typer.testing import Result

from pipeline.io.apkm import write_apkm
from pipeline.io.inputs import input_ref
from pipeline.io.keypoints import read_keypoints
from pipeline.io.writers import write_csv
from pipeline.model.actions import Observation
from pipeline.model.timebase import frame_to_ns
from pipeline.stages.extract import extract
from pipeline.stages.fit import (
    FitOptions,
    fit,
    fit_table,
    kept_observations,
    resolution_of,
    table_repeats,
)

Cli = Callable[..., Result]

EPOCH_NS = 1_700_000_000 * S
VERBS = ("reach", "grasp", "lift", "carry", "place", "release", "retract")
SUMMARY = "fit: 91 action pairs of 14 actions from 3 demonstrations -> {}"


def demonstration(index: int, drift: float) -> list[Observation]:
    demo_id, base = f"demo_{index + 1:02d}", EPOCH_NS + index * 60 * S
    observations = []
    for hand, obj, offset in (("left", "box", 0.0), ("right", "lid", 0.4)):
        for k, verb in enumerate(VERBS):
            start = offset + k * (1.0 + drift)
            observations.append(
                Observation(
                    demo_id,
                    hand,
                    verb,
                    obj,
                    base + round(start * S),
                    base + round((start + 0.8) * S),
                )
            )
    return observations


@pytest.fixture(scope="module")
def keypoints(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("fourteen")
    csv = folder / "labels.csv"
    write_csv(csv, [o for i, d in enumerate((0.0, 0.07, -0.05)) for o in demonstration(i, d)])
    extract([csv], folder / "keypoints.parquet", show_progress=False)
    return folder / "keypoints.parquet"


@pytest.fixture(scope="module")
def reference(keypoints: Path, tmp_path_factory: pytest.TempPathFactory) -> bytes:
    """The apkm.json of the fit stage run with one job."""
    out = tmp_path_factory.mktemp("reference") / "apkm.json"
    fit(keypoints, out, jobs=1, show_progress=False)
    return out.read_bytes()


def fitted(cli: Cli, out: Path, *args: str | Path) -> bytes:
    result = cli("fit", *args, "-o", out)
    assert result.exit_code == 0, result.output
    assert result.stderr.splitlines() == [SUMMARY.format(out)]
    return out.read_bytes()


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_fit_with_one_or_two_jobs_writes_the_same_bytes(
    cli: Cli, keypoints: Path, reference: bytes, tmp_path: Path, jobs: str
) -> None:
    assert fitted(cli, tmp_path / "apkm.json", keypoints, "--jobs", jobs) == reference


def test_fit_on_a_dask_cluster_writes_the_same_bytes(
    cli: Cli, keypoints: Path, reference: bytes, dask_scheduler: str, tmp_path: Path
) -> None:
    out = tmp_path / "apkm.json"
    assert fitted(cli, out, keypoints, "--scheduler", dask_scheduler) == reference


def test_the_console_script_fits_in_two_processes_as_in_one(
    keypoints: Path, reference: bytes, tmp_path: Path
) -> None:
    # The installed script, as a user runs it: spawned workers re-import it as __mp_main__.
    script = Path(sys.executable).with_name("ttm-pipe")
    out = tmp_path / "apkm.json"
    env = {k: v for k, v in os.environ.items() if k not in {"FORCE_COLOR", "TTY_COMPATIBLE"}}
    run = subprocess.run(
        [script, "fit", keypoints, "-o", out, "-j", "2"],
        capture_output=True,
        text=True,
        check=False,
        env=env,
    )
    assert (run.returncode, run.stdout, run.stderr) == (0, "", SUMMARY.format(out) + "\n")
    assert out.read_bytes() == reference


def test_fit_records_the_batched_fitter_by_default_and_no_execution_setting(
    reference: bytes,
) -> None:
    parameters = json.loads(reference)["parameters"]
    assert parameters["fitter"] == "batched"
    assert set(parameters) == {"mixture", "ignore", "fitter", "resolution"}
    # The fixture's labels lie on hundredths of a second: 100 fps frames.
    assert parameters["resolution"] == 0.01


@pytest.mark.parametrize("jobs", ["0", "-3"])
def test_fit_rejects_fewer_than_one_job_before_it_reads(
    cli: Cli, tmp_path: Path, jobs: str
) -> None:
    out = tmp_path / "apkm.json"
    table = tmp_path / "keypoints.parquet"
    table.write_text("not read: the option is refused first")
    line = error_line(cli("fit", table, "-o", out, "--jobs", jobs))
    assert line == f"error: --jobs must be at least 1, got {jobs}"
    assert not out.exists()


@pytest.mark.parametrize("fitter", ["batched", "sklearn"])
def test_fit_rejects_a_negative_seed_with_either_fitter(
    cli: Cli, keypoints: Path, tmp_path: Path, fitter: str
) -> None:
    # scikit-learn refused it mid-fit, with a traceback and status 1.
    out = tmp_path / "apkm.json"
    result = cli("fit", keypoints, "-o", out, "--seed", "-1", "--fitter", fitter)
    assert result.exit_code == 2
    assert error_line(result) == "error: --seed must be >= 0, got -1"
    assert not out.exists()


def test_fit_names_a_scheduler_it_cannot_reach(cli: Cli, keypoints: Path, tmp_path: Path) -> None:
    out = tmp_path / "apkm.json"
    line = error_line(cli("fit", keypoints, "-o", out, "--scheduler", "no-port-here"))
    assert line.startswith("error: --scheduler no-port-here: no Dask scheduler reached: ")
    assert not out.exists()


def test_labels_on_no_frame_grid_have_no_resolution() -> None:
    table = pd.DataFrame(
        {
            "demo_id": ["d", "d", "e"],
            "start_ns": [5, 1_012_345_678, 7],
            "end_ns": [900_000_003, 2_000_000_000, 400_000_000],
        }
    )
    assert resolution_of(table) == 0.0
    on_frames = table.assign(
        start_ns=[frame_to_ns(f, 25) for f in (3, 30, 0)],
        end_ns=[frame_to_ns(f, 25) for f in (20, 51, 9)],
    )
    assert resolution_of(on_frames) == 1 / 25


@pytest.fixture(scope="module")
def repeated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The fourteen actions, with the left hand reaching for the box again at the end."""
    folder = tmp_path_factory.mktemp("repeated")
    observations = []
    for i, drift in enumerate((0.0, 0.07, -0.05)):
        demo = demonstration(i, drift)
        last = demo[len(VERBS) - 1]
        again = round(0.5 * S) + last.end_ns
        observations += [
            *demo,
            Observation(last.demo_id, "left", "reach", "box", again, again + S),
        ]
    write_csv(folder / "labels.csv", observations)
    extract([folder / "labels.csv"], folder / "keypoints.parquet", show_progress=False)
    return folder / "keypoints.parquet"


@pytest.mark.parametrize(
    ("options", "actions"),
    [
        (FitOptions(), 14),
        (FitOptions(ignore=("carry", "release lid")), 11),  # carry box, carry lid, release lid
        (FitOptions(occurrences=True), 15),  # reach box #1 and #2
    ],
    ids=["default", "ignore", "occurrences"],
)
def test_fit_learns_from_the_file_what_fit_table_learns_from_its_dataframe(
    repeated: Path, tmp_path: Path, options: FitOptions, actions: int
) -> None:
    """``fit`` reads the table without pandas; the Python API passes a DataFrame."""
    staged, api = tmp_path / "staged" / "apkm.json", tmp_path / "api" / "apkm.json"
    result = fit(repeated, staged, options, jobs=1, show_progress=False)
    table = read_keypoints(repeated)
    write_apkm(fit_table(table, options, jobs=1), api, input_ref(repeated, api))
    for name in ("apkm.json", "apkm.samples.parquet"):
        assert staged.with_name(name).read_bytes() == api.with_name(name).read_bytes()
    assert (result.demos, result.actions) == (3, actions)
    assert result.repeats == table_repeats(kept_observations(table, options.ignore))
    assert [(r.action, r.most, r.demos) for r in result.repeats] == [("reach box", 2, 3)]
