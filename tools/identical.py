"""Are the artefacts of ``make all`` byte-identical to a committed manifest of them?

``make manifest`` writes the manifest (``tests/data/artefacts.sha256``): the SHA-256 of
every file that a fresh ``make all`` wrote under ``build/``, in ``sha256sum``'s line
format, with paths relative to ``build/``. ``make identical`` rebuilds them all and runs
``check``, which prints each file as identical, different, missing or new and exits 1
unless every one is identical. So a change that should change no result (a refactor)
shows that it changed none, file by file::

    python tools/identical.py write --manifest M [--build build] [--since MARKER]
    python tools/identical.py check --manifest M [--build build] [--since MARKER]

make's timestamps know nothing of the code: after a refactor ``make all`` would find
every artefact up to date and rebuild none. The make targets therefore touch a marker
file, rebuild everything (``make -B``) and pass the marker as ``--since``: only files
modified after it count as written by this build. A listed file older than the marker
was left by an earlier build, and is missing from this one; a file under ``build/``
that another target wrote (``make accuracy``, ``make evaluate``) is not looked at.
Without ``--since`` every file under ``build/`` counts, which is right for a ``build/``
that ``make clean all`` just wrote.

Nothing is normalised or excluded, because no artefact of ``make all`` varies from one
run to the next: at commit 10586a2 two runs into empty build folders wrote the same 87
files byte for byte, and a fit on one core the same ``apkm.json`` and samples as on two
(results come back in item order, whatever the number of jobs). ttm-pipe saves its PNG
files without matplotlib's ``Software`` text and PNG has no date unless asked for; the
HTML reports carry no time; Parquet and MCAP files name only the versions of the
libraries that wrote them. Those versions, like the numbers, depend on the installed
packages, and on the CPU: numpy's loops for exp, log and sums round differently with
AVX-512 than with AVX2, and OpenBLAS picks its kernels by CPU (an AVX-512 machine wrote
20 of the 87 files differently). The make targets cap both at AVX2
(``NPY_DISABLE_CPU_FEATURES``, ``OPENBLAS_CORETYPE``); the manifest records the Python
version, the SHA-256 of constraints.txt and the SIMD extensions and kernels in use, and
``check`` says so when they are not those of the manifest. ``make manifest`` builds
twice and writes the manifest only if both builds agree, so a new source of variation
is found when it is made, not when a refactor is checked against it.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import platform
import re
import shutil
import subprocess
import sys
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Final, Literal

__all__ = [
    "Manifest",
    "Status",
    "compare",
    "environment",
    "hash_build",
    "main",
    "read_manifest",
    "render_manifest",
]

ROOT: Final = Path(__file__).resolve().parents[1]
# What the bytes of the artefacts depend on besides the code (README, "Development").
CONSTRAINTS: Final = ROOT / "constraints.txt"
# The inputs of `make all` whose uncommitted changes the manifest's source line names.
SOURCES: Final = ("pipeline", "schemas", "sample_logs", "pyproject.toml", "Makefile")
_LINE: Final = re.compile(r"(?P<sha>[0-9a-f]{64})  (?P<path>\S.*)")
_CHUNK: Final = 1 << 20
# The keys of environment(), which a manifest's header records.
ENVIRONMENT: Final = ("python", "constraints.txt", "numpy dispatch", "openblas")
DESCRIPTION: Final = "Compare the artefacts of `make all` with a manifest of their SHA-256."

Status = Literal["identical", "different", "missing", "new"]


@dataclass(frozen=True, slots=True)
class Manifest:
    """The artefacts' digests by path (relative to the build folder), and how they were made.

    Attributes:
        digests: SHA-256 (hex) of each file, by its path relative to the build folder,
            with ``/`` separators.
        environment: What else the bytes depend on: ``python`` and ``constraints.txt``
            (the SHA-256 of the pinned versions), as :func:`environment` gives them.
    """

    digests: Mapping[str, str]
    environment: Mapping[str, str] = field(default_factory=dict)


def sha256_file(path: Path) -> str:
    """Return the SHA-256 of the file at ``path``, hex."""
    digest = hashlib.sha256()
    with path.open("rb") as stream:
        while chunk := stream.read(_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def hash_build(
    build: Path, since: Path | None = None, skip: Sequence[Path] = ()
) -> dict[str, str]:
    """Return the SHA-256 of every file under ``build``, by path relative to it.

    With ``since``, only the files modified at or after that file was (the build's
    marker) count. The files in ``skip`` (the marker, a manifest being written there)
    never count.
    """
    after = since.stat().st_mtime_ns if since is not None else None
    left_out = {p.resolve() for p in (*skip, *([since] if since is not None else []))}
    digests = {}
    for path in sorted(build.rglob("*")):
        if not path.is_file() or path.resolve() in left_out:
            continue
        if after is not None and path.stat().st_mtime_ns < after:
            continue
        digests[path.relative_to(build).as_posix()] = sha256_file(path)
    return digests


def compare(expected: Mapping[str, str], found: Mapping[str, str]) -> dict[str, Status]:
    """Return the status of every path of either: identical, different, missing or new."""
    statuses: dict[str, Status] = {}
    for path in sorted(expected.keys() | found.keys()):
        if path not in found:
            statuses[path] = "missing"
        elif path not in expected:
            statuses[path] = "new"
        else:
            statuses[path] = "identical" if expected[path] == found[path] else "different"
    return statuses


def environment() -> dict[str, str]:
    """What the artefacts' bytes depend on besides the code.

    Python, the pinned versions, and the CPU code numpy and OpenBLAS run: the SIMD
    extensions numpy dispatches to (``NPY_DISABLE_CPU_FEATURES`` removes some) and
    OpenBLAS's kernels (``OPENBLAS_CORETYPE``), which round differently.
    """
    python = f"{platform.python_version()} ({platform.python_implementation()}, "
    python += f"{platform.machine()} {platform.system()})"
    values = (python, f"sha256 {sha256_file(CONSTRAINTS)}", _numpy_dispatch(), _openblas())
    return dict(zip(ENVIRONMENT, values, strict=True))


def _numpy_dispatch() -> str:
    """The SIMD extensions numpy's loops may use here: its baseline, then those enabled."""
    # numpy keeps these only in its private module; a version without them says so.
    try:
        umath = importlib.import_module("numpy._core._multiarray_umath")
    except ImportError:
        return "unknown"
    features = getattr(umath, "__cpu_features__", {})
    dispatch = [f for f in getattr(umath, "__cpu_dispatch__", ()) if features.get(f)]
    return " ".join([*getattr(umath, "__cpu_baseline__", ()), *dispatch]) or "unknown"


def _openblas() -> str:
    """The kernels OpenBLAS chose (``architecture``), as threadpoolctl reports them."""
    try:
        import numpy as np  # noqa: F401, PLC0415 - loads the BLAS threadpoolctl inspects
        from threadpoolctl import threadpool_info  # noqa: PLC0415
    except ImportError:
        return "unknown"
    found = [i for i in threadpool_info() if i.get("internal_api") == "openblas"]
    return " ".join(sorted({str(i.get("architecture")) for i in found})) or "none"


def source() -> str:
    """The commit the artefacts were built from, and whether inputs differed from it."""
    git = shutil.which("git")
    if git is None:
        return "unknown (no git)"

    def run(*args: str) -> subprocess.CompletedProcess[str]:
        # Our fixed arguments to the git found on PATH: no untrusted input.
        command = [git, "-C", str(ROOT), *args]
        return subprocess.run(command, capture_output=True, text=True, check=False)  # noqa: S603

    head = run("rev-parse", "HEAD")
    if head.returncode != 0:
        return "unknown (not a git checkout)"
    changed = run("status", "--porcelain", "--", *SOURCES).stdout.strip()
    state = "with uncommitted changes" if changed else "as committed"
    return f"git {head.stdout.strip()}, {' '.join(SOURCES)} {state}"


def render_manifest(manifest: Manifest, origin: str) -> str:
    """The manifest's text: a header of comments, then ``sha256  path`` lines."""
    header = [
        "SHA-256 of every file a fresh `make all` writes under build/ (paths relative to",
        "build/). `make manifest` writes it and keeps it only if a second fresh build",
        "matches it; `make identical` rebuilds and compares (tools/identical.py). Nothing",
        "is normalised or excluded: no artefact varies between runs (tools/identical.py).",
        f"source: {origin}",
        *(f"{key}: {value}" for key, value in manifest.environment.items()),
    ]
    lines = [f"# {line}" for line in header]
    lines += [f"{sha}  {path}" for path, sha in sorted(manifest.digests.items())]
    return "\n".join(lines) + "\n"


def read_manifest(path: Path) -> Manifest:
    """Read a manifest that :func:`render_manifest` wrote.

    Raises:
        ValueError: A line is neither a comment nor ``sha256  path``.
    """
    digests: dict[str, str] = {}
    env: dict[str, str] = {}
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if line.startswith("#"):
            key, sep, value = line.removeprefix("#").strip().partition(": ")
            if sep and key in ENVIRONMENT:
                env[key] = value
        elif match := _LINE.fullmatch(line):
            digests[match["path"]] = match["sha"]
        elif line.strip():
            msg = f"{path}:{number}: expected '<sha256>  <path>' or a '#' comment, got {line!r}"
            raise ValueError(msg)
    return Manifest(digests, env)


def _say(line: str) -> None:
    sys.stdout.write(f"{line}\n")


def _check(manifest_path: Path, found: Mapping[str, str]) -> int:
    manifest = read_manifest(manifest_path)
    statuses = compare(manifest.digests, found)
    for path, status in statuses.items():
        _say(f"{status:<9}  {path}")
    counts = Counter(statuses.values())
    _say(
        f"identical: {counts['identical']} of the {len(manifest.digests)} artefacts of "
        f"{manifest_path}; "
        + ", ".join(f"{counts[s]} {s}" for s in ("different", "missing", "new"))
    )
    here = environment()
    for key, value in manifest.environment.items():
        if here.get(key) != value:
            # Not a failure by itself: the bytes may still agree; if not, this may be why.
            _say(f"note: the manifest was made with {key} {value}, this is {here.get(key)}")
    return 0 if counts["identical"] == len(statuses) else 1


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``write`` or ``check``; return the exit status (1: something differs)."""
    parser = argparse.ArgumentParser(description=DESCRIPTION)
    parser.add_argument("command", choices=["write", "check"])
    parser.add_argument("--manifest", type=Path, required=True, help="the manifest file")
    parser.add_argument("--build", type=Path, default=Path("build"), help="the build folder")
    parser.add_argument(
        "--since", type=Path, help="a marker touched before the build: older files do not count"
    )
    args = parser.parse_args(argv)
    if not args.build.is_dir():
        parser.error(f"no build folder {args.build}: run make all first")
    if args.since is not None and not args.since.is_file():
        parser.error(f"no marker file {args.since}: touch it before the build")
    found = hash_build(args.build, args.since, skip=[args.manifest])
    if args.command == "check":
        try:
            return _check(args.manifest, found)
        except (OSError, ValueError) as err:
            parser.error(str(err))
    if not found:
        parser.error(f"no artefact under {args.build} to write a manifest of")
    args.manifest.parent.mkdir(parents=True, exist_ok=True)
    args.manifest.write_text(
        render_manifest(Manifest(found, environment()), source()), encoding="utf-8"
    )
    _say(f"manifest: {len(found)} artefacts of {args.build} -> {args.manifest}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
