"""Write-then-rename, so that an interrupted stage leaves the previous artefact intact."""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import shutil
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

from pipeline.errors import OutputError, UsageError

__all__ = ["atomic_directory", "atomic_output", "atomic_outputs", "check_destination"]


def check_destination(dest: Path, *, folder: bool = False) -> None:
    """Refuse a destination that names the wrong kind of path, before anything is written.

    A file cannot replace a folder (``-o /tmp`` for a table), nor a folder a file, nor
    can a path go through a file (``-o notes.txt`` for a report folder, whose files go
    under it): those are mistakes in the command, not failures to write.

    Args:
        dest: The file (or, with ``folder``, the folder) to be written.
        folder: ``dest`` is a folder.

    Raises:
        UsageError: ``dest`` is a folder where a file is written or a file where a
            folder is, or one of its parents is a file.
    """
    try:
        if not folder and dest.is_dir():
            msg = f"{dest}: is a directory; give the path of the file to write"
            raise UsageError(msg)
        if folder and dest.exists() and not dest.is_dir():
            msg = f"{dest}: is a file; give the path of a folder to write into"
            raise UsageError(msg)
        name = dest.name
        for parent in dest.parents:
            if parent.exists():
                if not parent.is_dir():
                    msg = f"{parent}: is a file; give the path of a folder to write {name} into"
                    raise UsageError(msg)
                return
    except OSError:
        return  # a path the system cannot look at (too long, no access): writing says why


@contextlib.contextmanager
def atomic_output(dest: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``dest``; rename it to ``dest`` on success.

    The temporary file sits in the destination's folder so that the final
    :func:`os.replace` is atomic (same file system). On any exception the temporary
    file is removed and ``dest`` is left as it was.

    Raises:
        UsageError: ``dest`` is a folder, or under a file (:func:`check_destination`).
        OutputError: The destination's folder cannot be created or written.
    """
    check_destination(dest)
    with _temporary(dest) as tmp:
        try:
            yield tmp
            tmp.replace(dest)
        except OSError as err:
            raise OutputError(dest, _reason(err, dest)) from err


@contextlib.contextmanager
def atomic_outputs(*dests: Path) -> Iterator[tuple[Path, ...]]:
    """Yield a temporary path beside each of ``dests``; rename them in that order on success.

    For files that belong together: the last is the one that refers to the others (by
    digest), so a reader never finds it new while another is old. Any exception before
    the renames removes every temporary file and changes no destination. One during
    them (a rename that fails, Ctrl-C between two) removes the temporary files left and
    the files already renamed that had no previous version, so that a first run leaves
    all files or none; a previous version already replaced stays replaced, and its
    referrer, still the old one, finds the digest changed.

    Raises:
        UsageError: A destination is a folder, or under a file (:func:`check_destination`).
        OutputError: A destination's folder cannot be created or written.
    """
    for dest in dests:
        check_destination(dest)
    with contextlib.ExitStack() as stack:
        temporaries = tuple(stack.enter_context(_temporary(dest)) for dest in dests)
        try:
            yield temporaries
        except OSError as err:
            named = Path(os.fsdecode(err.filename)) if err.filename is not None else None
            at = [d for t, d in zip(temporaries, dests, strict=True) if t == named]
            dest = at[0] if at else dests[-1]
            raise OutputError(dest, _reason(err, dest)) from err
        fresh = [not dest.exists() for dest in dests]
        done = 0
        try:
            for tmp, dest in zip(temporaries, dests, strict=True):
                tmp.replace(dest)
                done += 1
        except BaseException as err:
            for dest, new in zip(dests[:done], fresh[:done], strict=True):
                if new:
                    dest.unlink(missing_ok=True)
            if isinstance(err, OSError):
                raise OutputError(dests[done], _reason(err, dests[done])) from err
            raise


@contextlib.contextmanager
def _temporary(dest: Path) -> Iterator[Path]:
    """A temporary file beside ``dest``, removed on leaving unless renamed away."""
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent)
    except OSError as err:
        raise OutputError(dest, _reason(err, dest)) from err
    os.close(fd)
    tmp = Path(name)
    tmp.chmod(0o644)  # mkstemp makes the file private (0600); an artefact is an ordinary file
    try:
        yield tmp
    finally:
        tmp.unlink(missing_ok=True)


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

    rename(2) cannot replace a folder that has files. Where the system can, the new
    folder and the old one swap places in one step (:func:`_exchange`) and the old one,
    now at the temporary name, is removed: an interruption (even SIGKILL) leaves either
    the old folder or the new one at ``dest``, and at worst a hidden leftover. Elsewhere
    the old folder is first renamed aside, the new one renamed into place, then the old
    one removed; a kill between the two renames leaves no folder at ``dest``, the old
    one hidden in ``.<name>.*.old/``.

    Raises:
        UsageError: ``dest`` is a file, or under one (:func:`check_destination`).
        OutputError: The folder cannot be created or renamed.
    """
    check_destination(dest, folder=True)
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent))
    except OSError as err:
        raise OutputError(dest, _reason(err, dest)) from err
    try:
        yield tmp
        tmp.chmod(0o755)
        if dest.is_dir() and not dest.is_symlink() and _exchange(tmp, dest):
            shutil.rmtree(tmp)  # the old folder now
            return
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


_AT_FDCWD = -100
_RENAME_EXCHANGE = 2
"""renameat2's flag to swap two existing paths (``linux/fs.h``)."""


def _exchange(first: Path, second: Path) -> bool:
    """Swap two paths of one folder in one atomic step; ``False`` where unsupported.

    The test of issue 8 (tests/test_faults.py) killed ``synth`` between the two renames
    of the fallback in :func:`atomic_directory` and found no recordings folder at all:
    so on Linux (glibc >= 2.28) use renameat2(2) with ``RENAME_EXCHANGE``, which ext4,
    xfs, btrfs and tmpfs support; the kernel or file system refusing the flag (ENOSYS,
    EINVAL, EOPNOTSUPP) or another platform means the fallback.

    Raises:
        OSError: The swap failed for another reason (nothing was changed).
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):  # an older C library
        return False
    renameat2.argtypes = [
        ctypes.c_int,
        ctypes.c_char_p,
        ctypes.c_int,
        ctypes.c_char_p,
        ctypes.c_uint,
    ]
    renameat2.restype = ctypes.c_int
    paths = os.fsencode(first), os.fsencode(second)
    if renameat2(_AT_FDCWD, paths[0], _AT_FDCWD, paths[1], _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in {errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP}:
        return False
    raise OSError(code, os.strerror(code), os.fsdecode(second))
