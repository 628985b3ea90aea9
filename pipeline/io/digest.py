"""Content hashes of inputs, recorded in every artefact."""

from __future__ import annotations

import hashlib
from functools import cache
from pathlib import Path

__all__ = ["code_digest", "sha256_of", "sources_digest"]

_CHUNK = 1 << 20


def sha256_of(path: Path) -> str:
    """Return the SHA-256 of a file, or of a directory's files (names and bytes, sorted).

    A ROS 2 bag is a directory; its digest covers every file in it, each preceded by its
    relative path so that renaming a file changes the digest.
    """
    digest = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for file in files:
        if path.is_dir():
            digest.update(file.relative_to(path).as_posix().encode() + b"\0")
        with file.open("rb") as stream:
            while chunk := stream.read(_CHUNK):
                digest.update(chunk)
    return digest.hexdigest()


def sources_digest(package: Path) -> str:
    """Return the SHA-256 of the Python sources under ``package`` (paths and bytes, sorted).

    Compiled caches and every other file are left out: only what runs counts.
    """
    digest = hashlib.sha256()
    for file in sorted(package.rglob("*.py")):
        digest.update(file.relative_to(package).as_posix().encode() + b"\0")
        digest.update(file.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()


@cache
def code_digest() -> str:
    """Return the SHA-256 of this installation's ttm-pipe sources (:func:`sources_digest`).

    The version alone does not tell two installations apart: every commit between two
    releases carries the same one, and an editable install changes under a running
    project. What reuses an earlier run's results (an evaluation's scenarios, a batch's
    tasks) compares this instead, so results of other code are never mixed in.
    """
    return sources_digest(Path(__file__).resolve().parent.parent)
