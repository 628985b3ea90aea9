"""The digest of ttm-pipe's sources, by which reruns know results of other code."""

from __future__ import annotations

from pathlib import Path

from pipeline.io.digest import code_digest, sources_digest


def _tree(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return root


def test_the_digest_follows_the_sources_and_nothing_else(tmp_path: Path) -> None:
    files = {"a.py": "x = 1\n", "sub/b.py": "y = 2\n"}
    base = sources_digest(_tree(tmp_path / "base", files))
    assert sources_digest(_tree(tmp_path / "same", files)) == base  # not the folder's name
    others = {
        "an edited file": {**files, "sub/b.py": "y = 3\n"},
        "a renamed file": {"a.py": "x = 1\n", "sub/c.py": "y = 2\n"},
        "an added file": {**files, "sub/__init__.py": ""},
        "bytes moved between files": {"a.py": "x = 1\ny", "sub/b.py": " = 2\n"},
    }
    digests = {why: sources_digest(_tree(tmp_path / why, tree)) for why, tree in others.items()}
    assert base not in digests.values()
    assert len(set(digests.values())) == len(digests)
    # Compiled caches and data files do not run as sources.
    ignored = _tree(
        tmp_path / "ignored", {**files, "__pycache__/a.cpython-311.pyc": "\0", "n.txt": "z"}
    )
    assert sources_digest(ignored) == base


def test_the_code_digest_is_that_of_the_installed_package() -> None:
    import pipeline  # noqa: PLC0415 - only for its folder

    assert code_digest() == sources_digest(Path(pipeline.__file__).parent)
