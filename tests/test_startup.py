"""Start-up: a command imports only what it uses.

``--help``, ``--version`` and an error in the command line must not pay for numpy,
pandas, pyarrow, scikit-learn, scipy, matplotlib or pydantic (seconds on a 2-core machine):
each command imports its stage when it runs. Checked in a fresh interpreter, since
this test process has long imported them all.
"""

from __future__ import annotations

import inspect
import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import pouring_demo

from pipeline.cli import app
from pipeline.io.writers import write_csv
from pipeline.stages.extract import extract

# pydantic: what typer 0.29 converts every option through, 0.2 s a command (pyproject.toml).
HEAVY = (
    "numpy",
    "pandas",
    "pyarrow",
    "sklearn",
    "scipy",
    "matplotlib",
    "rosbags",
    "mcap",
    "pydantic",
)

# Run ``code`` and print, at exit (after typer's SystemExit too), which heavy packages
# were imported and the command's stderr stays the command's.
_PROBE = """
import atexit, json, sys
heavy = {heavy!r}
def _report():
    found = sorted({{m.split('.')[0] for m in sys.modules}} & set(heavy))
    sys.__stdout__.write('\\n' + json.dumps(found) + '\\n')
atexit.register(_report)
{code}
"""


def _heavy_imports(
    code: str, *args: str, heavy: tuple[str, ...] = HEAVY
) -> tuple[list[str], subprocess.CompletedProcess[str]]:
    script = _PROBE.format(heavy=heavy, code=code)
    done = subprocess.run(
        [sys.executable, "-c", script, *args], capture_output=True, text=True, check=False
    )
    last = done.stdout.strip().splitlines()[-1]
    return json.loads(last), done


@pytest.mark.parametrize("module", ["pipeline", "pipeline.cli", "pipeline.defaults"])
def test_importing_the_package_or_the_cli_imports_nothing_heavy(module: str) -> None:
    found, done = _heavy_imports(f"import {module}")
    assert done.returncode == 0, done.stderr
    assert found == []


@pytest.mark.parametrize(
    "args",
    [
        ("--version",),
        ("--help",),
        ("fit", "--help"),
        ("evaluate", "--help"),
        ("fit", "{missing}", "-o", "{out}"),
        ("infer", "{missing}", "-o", "{out}"),
        ("extract", "{missing}", "-o", "{out}"),
        ("fit", "{missing}"),  # no -o: a usage error
    ],
)
def test_help_version_and_a_missing_file_import_nothing_heavy(
    tmp_path: Path, args: tuple[str, ...]
) -> None:
    missing, out = tmp_path / "missing.parquet", tmp_path / "out.json"
    argv = [a.format(missing=missing, out=out) for a in args]
    found, done = _heavy_imports("from pipeline.cli import main; main()", *argv)
    assert found == [], done.stderr
    if "{missing}" in args and "-o" in args:
        assert done.returncode == 2
        message = "no such file or directory" if args[0] == "extract" else "no such file"
        assert done.stderr == f"error: {missing}: {message}\n"
        assert not out.exists()


@pytest.mark.slow
def test_a_command_given_a_file_imports_its_stage(tmp_path: Path) -> None:
    """The other side: the imports are deferred, not lost."""
    table = tmp_path / "keypoints.parquet"
    table.write_text("not parquet")
    found, done = _heavy_imports(
        "from pipeline.cli import main; main()", "fit", str(table), "-o", str(tmp_path / "a.json")
    )
    assert done.returncode == 2
    assert "not a readable Parquet file" in done.stderr
    assert {"numpy", "pyarrow"} <= set(found)
    found, done = _heavy_imports("import pipeline; pipeline.learn")
    assert done.returncode == 0, done.stderr
    assert {"numpy", "pandas"} <= set(found)


def test_fit_reads_learns_and_writes_without_pandas(tmp_path: Path) -> None:
    """pandas (a third of a second, 45 MiB) is for the stages that use DataFrames."""
    found, done = _heavy_imports("import pipeline.stages.fit")
    assert done.returncode == 0, done.stderr
    assert "pandas" not in found
    write_csv(tmp_path / "labels.csv", pouring_demo("d1") + pouring_demo("d2", 10**9))
    table = tmp_path / "keypoints.parquet"
    extract([tmp_path / "labels.csv"], table, show_progress=False)
    out = tmp_path / "apkm.json"
    found, done = _heavy_imports(
        "from pipeline.cli import main; main()",
        "fit",
        str(table),
        "-o",
        str(out),
        heavy=(*HEAVY, "jsonschema"),
    )
    assert done.returncode == 0, done.stderr
    assert out.is_file()
    assert {"numpy", "pyarrow"} <= set(found)
    # Nor the recordings' libraries, nor jsonschema: a valid artefact needs only
    # fastjsonschema's verdict, and jsonschema only explains a broken one.
    assert not {"pandas", "rosbags", "mcap", "jsonschema"} & set(found)


def test_the_package_names_resolve_on_first_use() -> None:
    import pipeline  # noqa: PLC0415 - the package's lazy names are the subject
    from pipeline.api import learn  # noqa: PLC0415

    assert pipeline.learn is learn
    assert set(pipeline.__all__) <= set(dir(pipeline))
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        _ = pipeline.nothing


def test_the_commands_annotations_are_objects_not_strings() -> None:
    """typer reads every command's signature on every run: strings would be compiled each time.

    See :mod:`pipeline.cli` (no ``from __future__ import annotations`` there).
    """
    commands = [info.callback for info in app.registered_commands if info.callback]
    assert len(commands) >= 10  # every command of ttm-pipe
    for callback in commands:
        annotations = inspect.get_annotations(inspect.unwrap(callback))
        strings = [name for name, value in annotations.items() if isinstance(value, str)]
        assert not strings, (callback.__qualname__, strings)
