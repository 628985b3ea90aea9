"""Write-then-rename: an output is replaced whole or not at all."""

from __future__ import annotations

import errno
import re
import stat
from collections.abc import Callable
from pathlib import Path

import pytest
from conftest import FORMATS
from typer.testing import Result

from pipeline.errors import OutputError, UsageError
from pipeline.io import atomic
from pipeline.io.atomic import atomic_directory, atomic_output
from pipeline.io.rejected import rejected_path
from pipeline.model.actions import Observation

OLD = b"previous artefact\n"


def fail_inside(dest: Path, error: BaseException) -> None:
    """Write half an artefact inside atomic_output, then fail with ``error``."""
    with atomic_output(dest) as tmp:
        tmp.write_bytes(b"half")
        raise error


def fail_inside_directory(dest: Path, error: BaseException) -> None:
    """Write half a folder inside atomic_directory, then fail with ``error``."""
    with atomic_directory(dest) as tmp:
        (tmp / "new.mcap").write_bytes(b"half")
        raise error


def write_new(dest: Path) -> None:
    with atomic_output(dest) as tmp:
        tmp.write_bytes(b"new")


def test_atomic_output_replaces_the_destination_on_success(tmp_path: Path) -> None:
    dest = tmp_path / "keypoints.parquet"
    dest.write_bytes(OLD)
    with atomic_output(dest) as tmp:
        assert tmp.parent == dest.parent
        assert tmp != dest
        tmp.write_bytes(b"new")
        assert dest.read_bytes() == OLD  # untouched until the body is done
    assert dest.read_bytes() == b"new"
    assert list(tmp_path.iterdir()) == [dest]


def test_atomic_output_creates_the_missing_folders(tmp_path: Path) -> None:
    dest = tmp_path / "build" / "demo" / "keypoints.parquet"
    with atomic_output(dest) as tmp:
        tmp.write_bytes(b"new")
    assert dest.read_bytes() == b"new"
    assert list(dest.parent.iterdir()) == [dest]


def test_atomic_output_writes_an_ordinary_readable_file(tmp_path: Path) -> None:
    dest = tmp_path / "keypoints.parquet"
    with atomic_output(dest) as tmp:
        tmp.write_bytes(b"new")
    assert stat.S_IMODE(dest.stat().st_mode) == 0o644


def test_atomic_output_leaves_the_destination_untouched_when_the_body_raises(
    tmp_path: Path,
) -> None:
    dest = tmp_path / "keypoints.parquet"
    dest.write_bytes(OLD)
    with pytest.raises(RuntimeError, match=r"^half written$"):
        fail_inside(dest, RuntimeError("half written"))
    assert dest.read_bytes() == OLD
    assert list(tmp_path.iterdir()) == [dest]


def test_atomic_output_leaves_the_destination_untouched_when_interrupted(
    tmp_path: Path,
) -> None:
    dest = tmp_path / "keypoints.parquet"
    dest.write_bytes(OLD)
    with pytest.raises(KeyboardInterrupt):
        fail_inside(dest, KeyboardInterrupt())
    assert dest.read_bytes() == OLD
    assert list(tmp_path.iterdir()) == [dest]


def test_atomic_output_creates_nothing_when_the_first_write_fails(tmp_path: Path) -> None:
    dest = tmp_path / "keypoints.parquet"
    with pytest.raises(ValueError, match=r"^bad table$"):
        fail_inside(dest, ValueError("bad table"))
    assert list(tmp_path.iterdir()) == []


def test_atomic_output_reports_a_failed_write_as_an_output_error(tmp_path: Path) -> None:
    dest = tmp_path / "keypoints.parquet"
    dest.write_bytes(OLD)
    with pytest.raises(
        OutputError, match="^" + re.escape(f"{dest}: cannot write: No space left on device") + "$"
    ) as err:
        fail_inside(dest, OSError(errno.ENOSPC, "No space left on device"))
    assert err.value.exit_code == 3
    assert err.value.path == dest
    assert dest.read_bytes() == OLD
    assert list(tmp_path.iterdir()) == [dest]


def test_atomic_output_refuses_a_destination_that_is_a_directory(tmp_path: Path) -> None:
    dest = tmp_path / "keypoints.parquet"
    dest.mkdir()
    message = f"{dest}: is a directory; give the path of the file to write"
    with pytest.raises(UsageError, match="^" + re.escape(message) + "$") as err:
        write_new(dest)
    assert err.value.exit_code == 2
    assert dest.is_dir()
    assert list(tmp_path.iterdir()) == [dest]


def test_atomic_output_refuses_a_destination_under_a_file(tmp_path: Path) -> None:
    blocker = tmp_path / "build"
    blocker.write_bytes(OLD)
    dest = blocker / "demo" / "keypoints.parquet"
    message = f"{blocker}: is a file; give the path of a folder to write keypoints.parquet into"
    with pytest.raises(UsageError, match="^" + re.escape(message) + "$") as err:
        write_new(dest)
    assert err.value.exit_code == 2
    assert blocker.read_bytes() == OLD
    assert list(tmp_path.iterdir()) == [blocker]


def test_atomic_output_raises_an_output_error_when_the_folder_cannot_be_created(
    tmp_path: Path,
) -> None:
    # A name longer than the file system allows: mkdir itself fails.
    dest = tmp_path / ("x" * 300) / "keypoints.parquet"
    with pytest.raises(OutputError, match="^" + re.escape(f"{dest}: cannot write: ")) as err:
        write_new(dest)
    assert err.value.exit_code == 3
    assert list(tmp_path.iterdir()) == []


def test_extract_exits_2_when_the_output_folder_is_a_file(
    cli: Callable[..., Result], tmp_path: Path, demos: list[Observation]
) -> None:
    source = FORMATS["csv"](tmp_path / "rec", demos)
    blocker = tmp_path / "build"
    blocker.write_bytes(OLD)
    out = blocker / "keypoints.parquet"
    for extra in ((), ("--skip-invalid",)):
        result = cli("extract", source, "-o", out, *extra)
        assert result.exit_code == 2, result.output
        assert result.stdout == ""
        assert result.stderr == (
            f"error: {blocker}: is a file; give the path of a folder to write "
            "keypoints.parquet into\n"
        )
        assert blocker.read_bytes() == OLD


def test_extract_leaves_a_directory_where_the_table_should_go_as_it_was(
    cli: Callable[..., Result], tmp_path: Path, demos: list[Observation]
) -> None:
    source = FORMATS["csv"](tmp_path / "rec", demos)
    out = tmp_path / "build" / "keypoints.parquet"
    out.mkdir(parents=True)  # a directory where the table should go
    result = cli("extract", source, "-o", out, "--skip-invalid")
    assert result.exit_code == 2, result.output
    assert result.stderr == f"error: {out}: is a directory; give the path of the file to write\n"
    assert out.is_dir()
    assert not any(out.iterdir())
    assert sorted(out.parent.iterdir()) == [out]
    assert not rejected_path(out).exists()


def test_atomic_directory_refuses_a_destination_that_is_a_file(tmp_path: Path) -> None:
    dest = tmp_path / "mcap"
    dest.write_bytes(OLD)
    message = f"{dest}: is a file; give the path of a folder to write into"
    with (
        pytest.raises(UsageError, match="^" + re.escape(message) + "$"),
        atomic_directory(dest) as tmp,
    ):
        (tmp / "new.mcap").write_bytes(b"new")
    assert dest.read_bytes() == OLD
    assert list(tmp_path.iterdir()) == [dest]


def test_atomic_directory_swaps_the_new_folder_in_for_the_old_one(tmp_path: Path) -> None:
    dest = tmp_path / "mcap"
    dest.mkdir()
    (dest / "old.mcap").write_bytes(OLD)
    with atomic_directory(dest) as tmp:
        (tmp / "new.mcap").write_bytes(b"new")
        assert sorted(p.name for p in dest.iterdir()) == ["old.mcap"]  # untouched until done
    assert sorted(p.name for p in dest.iterdir()) == ["new.mcap"]
    assert stat.S_IMODE(dest.stat().st_mode) == 0o755
    assert list(tmp_path.iterdir()) == [dest]


def test_atomic_directory_renames_the_old_folder_aside_where_it_cannot_swap(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(atomic, "_exchange", lambda first, second: False)  # noqa: ARG005
    dest = tmp_path / "mcap"
    dest.mkdir()
    (dest / "old.mcap").write_bytes(OLD)
    with atomic_directory(dest) as tmp:
        (tmp / "new.mcap").write_bytes(b"new")
    assert sorted(p.name for p in dest.iterdir()) == ["new.mcap"]
    assert list(tmp_path.iterdir()) == [dest]


def test_atomic_directory_leaves_the_old_folder_when_the_body_raises(tmp_path: Path) -> None:
    dest = tmp_path / "mcap"
    dest.mkdir()
    (dest / "old.mcap").write_bytes(OLD)
    with pytest.raises(RuntimeError, match=r"^half written$"):
        fail_inside_directory(dest, RuntimeError("half written"))
    assert [(p.name, p.read_bytes()) for p in dest.iterdir()] == [("old.mcap", OLD)]
    assert list(tmp_path.iterdir()) == [dest]


# --- files that belong together: atomic_outputs ------------------------------------------


def test_atomic_outputs_renames_every_file_in_order_on_success(tmp_path: Path) -> None:
    first, second = tmp_path / "data.parquet", tmp_path / "index.json"
    second.write_bytes(OLD)
    with atomic.atomic_outputs(first, second) as (a, b):
        a.write_bytes(b"data")
        b.write_bytes(b"index")
    assert (first.read_bytes(), second.read_bytes()) == (b"data", b"index")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data.parquet", "index.json"]


@pytest.mark.parametrize("error", [RuntimeError("boom"), KeyboardInterrupt()])
def test_atomic_outputs_changes_nothing_when_the_body_raises(
    tmp_path: Path, error: BaseException
) -> None:
    first, second = tmp_path / "data.parquet", tmp_path / "index.json"
    first.write_bytes(OLD)

    def write_half() -> None:
        with atomic.atomic_outputs(first, second) as (a, b):
            a.write_bytes(b"half")
            b.write_bytes(b"half")
            raise error

    with pytest.raises(type(error)):
        write_half()
    assert first.read_bytes() == OLD
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data.parquet"]


@pytest.mark.parametrize("error", [OSError(errno.EIO, "I/O error"), KeyboardInterrupt()])
def test_atomic_outputs_leaves_neither_new_file_when_a_later_rename_fails(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, error: BaseException
) -> None:
    first, second = tmp_path / "data.parquet", tmp_path / "index.json"
    replace = Path.replace

    def failing(self: Path, target: Path) -> Path:
        if Path(target) == second:
            raise error
        return replace(self, target)

    monkeypatch.setattr(Path, "replace", failing)

    def write_both() -> None:
        with atomic.atomic_outputs(first, second) as (a, b):
            a.write_bytes(b"data")
            b.write_bytes(b"index")

    with pytest.raises(OutputError if isinstance(error, OSError) else KeyboardInterrupt):
        write_both()
    # A first run leaves no file at all: the one renamed already is taken back.
    assert list(tmp_path.iterdir()) == []


def test_atomic_outputs_names_the_file_whose_write_failed(tmp_path: Path) -> None:
    first, second = tmp_path / "data.parquet", tmp_path / "index.json"
    with pytest.raises(OutputError) as caught, atomic.atomic_outputs(first, second) as (a, _):
        raise OSError(errno.ENOSPC, "No space left on device", str(a))
    assert caught.value.path == first
    assert list(tmp_path.iterdir()) == []


def test_atomic_outputs_refuses_a_folder_before_writing_anything(tmp_path: Path) -> None:
    first, second = tmp_path / "data.parquet", tmp_path / "index.json"
    second.mkdir()
    with pytest.raises(UsageError), atomic.atomic_outputs(first, second):
        pytest.fail("the body ran")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["index.json"]
