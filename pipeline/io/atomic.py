"""Write-then-rename, so that an interrupted stage leaves the previous artefact intact."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from pipeline.errors import OutputError

__all__ = ["atomic_output"]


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
