"""tools/identical.py, behind `make identical` and `make manifest`, on small build folders."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pytest

from tools.identical import environment, main, read_manifest

# A build folder's files, by path below it.
FILES = {
    "muesli/keypoints.parquet": b"PAR1",
    "pouring/apkm.json": b'{"schema": "apkm/2"}\n',
    "pouring/report/plan.png": b"\x89PNG\r\n\x1a\n",
}


def build_folder(root: Path) -> Path:
    build = root / "build"
    for name, content in FILES.items():
        (build / name).parent.mkdir(parents=True, exist_ok=True)
        (build / name).write_bytes(content)
    return build


def run(capsys: pytest.CaptureFixture[str], *args: str | Path) -> tuple[int, list[str]]:
    status = main([str(a) for a in args])
    return status, capsys.readouterr().out.splitlines()


def test_a_manifest_lists_each_file_as_sha256sum_does(tmp_path: Path) -> None:
    build = build_folder(tmp_path)
    manifest = tmp_path / "artefacts.sha256"

    assert main(["write", "--manifest", str(manifest), "--build", str(build)]) == 0

    lines = manifest.read_text(encoding="utf-8").splitlines()
    header = [line for line in lines if line.startswith("#")]
    assert [line for line in lines if not line.startswith("#")] == [
        f"{hashlib.sha256(content).hexdigest()}  {name}" for name, content in FILES.items()
    ]
    assert any(line.startswith("# source: ") for line in header)
    assert read_manifest(manifest).environment == environment()


def test_check_names_every_file_and_passes_when_all_are_identical(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    build = build_folder(tmp_path)
    manifest = tmp_path / "artefacts.sha256"
    run(capsys, "write", "--manifest", manifest, "--build", build)

    status, out = run(capsys, "check", "--manifest", manifest, "--build", build)

    assert status == 0
    assert out == [
        "identical  muesli/keypoints.parquet",
        "identical  pouring/apkm.json",
        "identical  pouring/report/plan.png",
        f"identical: 3 of the 3 artefacts of {manifest}; 0 different, 0 missing, 0 new",
    ]


def test_check_fails_on_a_different_a_missing_and_a_new_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    build = build_folder(tmp_path)
    manifest = tmp_path / "artefacts.sha256"
    run(capsys, "write", "--manifest", manifest, "--build", build)
    (build / "pouring" / "apkm.json").write_text('{"schema": "apkm/3"}\n', encoding="utf-8")
    (build / "muesli" / "keypoints.parquet").unlink()
    (build / "pouring" / "report" / "index.html").write_text("<html>", encoding="utf-8")

    status, out = run(capsys, "check", "--manifest", manifest, "--build", build)

    assert status == 1
    assert out == [
        "missing    muesli/keypoints.parquet",
        "different  pouring/apkm.json",
        "new        pouring/report/index.html",
        "identical  pouring/report/plan.png",
        f"identical: 1 of the 3 artefacts of {manifest}; 1 different, 1 missing, 1 new",
    ]


def test_with_a_marker_only_the_files_written_since_count(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    build = build_folder(tmp_path)
    since = build / ".identical-since"
    since.touch()
    marked = since.stat().st_mtime_ns
    for name in FILES:  # as if this build wrote them, a second after the marker
        os.utime(build / name, ns=(marked + 10**9,) * 2)
    manifest = build / "artefacts.sha256.new"  # written into build/ as make manifest does
    run(capsys, "write", "--manifest", manifest, "--build", build, "--since", since)
    # A file an earlier build left, and one another make target wrote before this build:
    # neither was written by this one.
    stale = build / "pouring" / "report" / "plan.png"
    other = build / "pouring" / "validation.html"
    other.write_text("<html>", encoding="utf-8")
    for path in (stale, other):
        os.utime(path, ns=(marked - 10**9,) * 2)

    status, out = run(capsys, "check", "--manifest", manifest, "--build", build, "--since", since)

    assert status == 1
    assert out == [
        "identical  muesli/keypoints.parquet",
        "identical  pouring/apkm.json",
        "missing    pouring/report/plan.png",
        # Neither the marker nor the manifest is an artefact.
        f"identical: 2 of the 3 artefacts of {manifest}; 0 different, 1 missing, 0 new",
    ]


def test_check_notes_a_python_other_than_the_manifests(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    build = build_folder(tmp_path)
    manifest = tmp_path / "artefacts.sha256"
    run(capsys, "write", "--manifest", manifest, "--build", build)
    text = manifest.read_text(encoding="utf-8")
    python = f"# python: {environment()['python']}"
    manifest.write_text(text.replace(python, "# python: 3.99.0 (CPython)"), encoding="utf-8")

    status, out = run(capsys, "check", "--manifest", manifest, "--build", build)

    assert status == 0  # the bytes decide; the note says what may explain a difference
    here = environment()["python"]
    assert out[-1] == f"note: the manifest was made with python 3.99.0 (CPython), this is {here}"


def test_a_line_that_is_no_digest_is_an_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    build = build_folder(tmp_path)
    manifest = tmp_path / "artefacts.sha256"
    manifest.write_text("# a header\nd41d8cd9  pouring/apkm.json\n", encoding="utf-8")

    with pytest.raises(SystemExit) as exit_:
        main(["check", "--manifest", str(manifest), "--build", str(build)])

    assert exit_.value.code == 2
    assert f"{manifest}:2: expected '<sha256>  <path>'" in capsys.readouterr().err
