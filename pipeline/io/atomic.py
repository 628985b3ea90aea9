"""Write-then-rename, so that an interrupted stage leaves the previous artefact intact."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from pipeline.errors import OutputError

__all__ = ["atomic_directory", "atomic_output"]


@contextlib.contextmanager
def atomic_output(dest: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``dest``; rename it to ``dest`` on success.

    The temporary file sits in the destination's folder so that the final
    :func:`os.replace` is atomic (same file system). On any exception the temporary
    file is removed and ``dest`` is left as it was.

    Raises:
        OutputError: The destination's folder cannot be created or written.
    """
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent)
    except OSError as err:
        raise OutputError(dest, _reason(err, dest)) from err
    os.close(fd)
    tmp = Path(name)
    # mkstemp makes the file private (0600); an artefact is an ordinary file.
    tmp.chmod(0o644)
    try:
        yield tmp
        tmp.replace(dest)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise OutputError(dest, _reason(err, dest)) from err
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _reason(err: OSError, dest: Path) -> str:
    """Return why writing failed, naming the folder at fault when it is not ``dest``'s own.

    ``build/keypoints.parquet`` with ``build`` a regular file fails with "File exists",
    which only makes sense next to the path it is about.
    """
    reason = err.strerror or str(err)
    if err.filename is not None and Path(os.fsdecode(err.filename)).parent != dest.parent:
        reason = f"{reason}: {os.fsdecode(err.filename)}"
    return reason


@contextlib.contextmanager
def atomic_directory(dest: Path) -> Iterator[Path]:
    """Yield a temporary folder beside ``dest``; swap it in for ``dest`` on success.

    A folder cannot be replaced in one atomic step: the old one is first renamed aside,
    the new one renamed into place, then the old one removed. An interruption leaves
    either the old folder or the new one at ``dest`` (and at worst a hidden leftover).

    Raises:
        OutputError: The folder cannot be created or renamed.
    """
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent))
    except OSError as err:
        raise OutputError(dest, _reason(err, dest)) from err
    try:
        yield tmp
        tmp.chmod(0o755)
        old = None
        if dest.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=".old", dir=dest.parent))
            dest.replace(old / dest.name)
        tmp.replace(dest)
        if old is not None:
            shutil.rmtree(old)
    except OSError as err:
        shutil.rmtree(tmp, ignore_errors=True)
        raise OutputError(dest, _reason(err, dest)) from err
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
