"""The error hierarchy: every error survives pickling, as it must to leave a worker process."""

from __future__ import annotations

import pickle
from pathlib import Path

import pytest

from pipeline import errors
from pipeline.errors import (
    InfeasibleError,
    InputError,
    OutputError,
    PipelineError,
    SpecError,
    UsageError,
)

ERRORS = [
    PipelineError("a user's error"),
    UsageError("--jobs must be at least 1, got 0"),
    UsageError("min_std must be positive, got 0", option="min_std"),
    InputError(Path("labels.csv"), "overlaps labels.csv:line 2", "line 3"),
    InputError("keypoints.parquet", "no such file"),
    OutputError("build/apkm.json", "permission denied"),
    InfeasibleError("a before b and b before a", ("a before b", "b before a")),
    SpecError("no action 'pour tea'"),
]


def test_the_cases_cover_every_error_class() -> None:
    classes = {getattr(errors, name) for name in errors.__all__}
    assert {type(error) for error in ERRORS} == classes


@pytest.mark.parametrize("error", ERRORS, ids=lambda e: f"{type(e).__name__}-{e}")
def test_an_error_pickles_with_its_message_exit_code_and_fields(error: PipelineError) -> None:
    copy = pickle.loads(pickle.dumps(error))  # noqa: S301 - our own bytes
    assert type(copy) is type(error)
    assert str(copy) == str(error)
    assert copy.args == error.args
    assert copy.exit_code == error.exit_code
    assert vars(copy) == vars(error)


def test_an_input_error_pickles_with_its_path_record_and_reason() -> None:
    copy = pickle.loads(pickle.dumps(InputError("labels.csv", "bad hand", "line 3")))  # noqa: S301
    assert (copy.path, copy.record, copy.reason) == (Path("labels.csv"), "line 3", "bad hand")
    assert copy.message == "labels.csv: line 3: bad hand"
    assert copy.exit_code == 2


def test_an_output_error_pickles_with_its_exit_status_three() -> None:
    copy = pickle.loads(pickle.dumps(OutputError("apkm.json", "disk full")))  # noqa: S301
    assert (copy.path, copy.reason, copy.exit_code) == (Path("apkm.json"), "disk full", 3)
    assert str(copy) == "apkm.json: cannot write: disk full"
