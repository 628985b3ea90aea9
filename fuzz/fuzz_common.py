"""What the atheris harnesses share: the seed corpus and checks of outputs.

An input of a harness is one byte that picks the kind of file (and how it is run), then
the file's bytes. :func:`seed_corpus` fills an empty corpus folder with real files,
each behind its kind byte; libFuzzer mutates them from there.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final

from jsonschema import Draft202012Validator

ROOT: Final = Path(__file__).resolve().parents[1]
SAMPLES: Final = ROOT / "sample_logs"


def corpus_folder(argv: list[str], default: Path) -> Path:
    """The corpus folder libFuzzer gets (its first positional argument), else ``default``.

    ``default`` is appended to ``argv`` when none is given, so that libFuzzer uses it.
    """
    folders = [a for a in argv[1:] if not a.startswith("-")]
    if folders:
        return Path(folders[0])
    argv.append(str(default))
    return default


def seed_corpus(folder: Path, seeds: Mapping[str, tuple[int, bytes]]) -> None:
    """Write ``seeds`` (name -> kind byte, file bytes) into ``folder`` unless it has files."""
    folder.mkdir(parents=True, exist_ok=True)
    if any(folder.iterdir()):
        return
    for name, (kind, data) in seeds.items():
        (folder / name).write_bytes(bytes([kind]) + data)
    print(f"fuzz: seeded {folder} with {len(seeds)} files", file=sys.stderr)  # noqa: T201


def _no_constant(token: str) -> float:
    msg = f"{token} is not JSON"
    raise ValueError(msg)


def check_schema(path: Path, contract: str) -> Any:  # noqa: ANN401 - free-form JSON
    """Raise AssertionError unless ``path`` is strict JSON matching ``schemas/<contract>``."""
    doc = json.loads(path.read_text(encoding="utf-8"), parse_constant=_no_constant)
    schema = json.loads((ROOT / "schemas" / contract).read_text(encoding="utf-8"))
    errors = [e.message for e in Draft202012Validator(schema).iter_errors(doc)]
    if errors:
        msg = f"{path} breaks {contract}: {errors[:3]}"
        raise AssertionError(msg)
    return doc
