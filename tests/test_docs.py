"""Citations of documents in the code point at files and sections that exist.

Docstrings and comments cite the design as ``(docs/design.md, "Infer")`` and the README
as ``README ("Limits")``. A citation of a file the repository does not hold (a spec kept
elsewhere), or of a section that was renamed, sends a reader nowhere; this test finds
both in every file under pipeline/, tests/ and bench/, and the paths and names that
docs/design.md itself gives that no longer exist.
"""

from __future__ import annotations

import importlib
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCANNED = ("pipeline", "tests", "bench")

# A cited file: a path that ends in .md, or any path under docs/, or the README by name.
# The look-behind keeps URLs out: a path inside one follows a "/" or a word character.
_PATH = r"(?<![\w/.-])(?P<path>(?:[\w.-]+/)*[\w.-]+\.md\b|docs/[\w./-]*[\w-]|README\b(?!\.))"
# The sections cited after it: `, "A"`, ` ("A", "B")`, `'s "A" and "B"`, ` "A"`.
_NAME = r'"[^"\n]+"'
_SECTIONS = rf"(?:'s)?(?:,\s*|\s*\(\s*|\s+)(?P<names>{_NAME}(?:(?:,\s*|\s+and\s+){_NAME})*)"
CITATION = re.compile(rf"{_PATH}(?:{_SECTIONS})?")
# A line break inside a comment or docstring is a space: a citation may wrap.
_WRAP = re.compile(r"\s*\n\s*(?:#\s*)?")


@dataclass(frozen=True)
class Citation:
    """One citation: where it is, the file it names, and the sections it quotes."""

    where: str
    path: str
    sections: tuple[str, ...]


def citations(text: str, where: str) -> list[Citation]:
    """Every citation of a document in ``text`` (the contents of the file ``where``)."""
    found = []
    for m in CITATION.finditer(_WRAP.sub(" ", text)):
        path = "README.md" if m["path"] == "README" else m["path"]
        names = tuple(re.findall(r'"([^"]+)"', m["names"] or ""))
        found.append(Citation(where, path, names))
    return found


def headings(markdown: str) -> set[str]:
    """The headings of a Markdown document, outside fenced code blocks."""
    found = set()
    fenced = False
    for line in markdown.splitlines():
        if line.startswith("```"):
            fenced = not fenced
        elif not fenced and (m := re.match(r"#{1,6}\s+(.+?)\s*#*\s*$", line)):
            found.add(m[1])
    return found


def is_heading(name: str, heads: set[str]) -> bool:
    """Whether ``name`` is a heading, or the part before its colon (as README cites)."""
    return any(h == name or h.startswith(f"{name}:") for h in heads)


def problems(root: Path, folders: tuple[str, ...], skip: tuple[Path, ...] = ()) -> list[str]:
    """What is wrong with the citations in the text files under ``folders`` of ``root``."""
    found = []
    for folder in folders:
        for file in sorted((root / folder).rglob("*")):
            if not file.is_file() or file in skip or "__pycache__" in file.parts:
                continue
            try:
                text = file.read_text(encoding="utf-8")
            except UnicodeDecodeError:
                continue  # not text
            found.extend(_check(root, citations(text, str(file.relative_to(root)))))
    return found


def _check(root: Path, cited: list[Citation]) -> list[str]:
    found = []
    for c in cited:
        target = root / c.path
        if not target.is_file():
            found.append(f"{c.where}: cites {c.path}, which is not in the repository")
        elif c.path.endswith(".md"):
            heads = headings(target.read_text(encoding="utf-8"))
            found.extend(
                f'{c.where}: cites {c.path}, "{name}", which is not one of its headings'
                for name in c.sections
                if not is_heading(name, heads)
            )
    return found


def test_every_cited_document_and_section_exists() -> None:
    # This file's own examples are made up on purpose; they are checked below.
    assert problems(ROOT, SCANNED, skip=(Path(__file__).resolve(),)) == []


# What docs/design.md points a reader at: `a/path` in the repository, `pipeline.a.name`.
_DOC_PATH = re.compile(r"`((?:pipeline|tests|bench|schemas|docs|tools|fuzz)/[^`\s]*)`")
_DOC_NAME = re.compile(r"`(pipeline(?:\.\w+)+)`")


def resolves(dotted: str) -> bool:
    """Whether ``pipeline.module.attribute...`` names a module or something in one."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            found: object = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for name in parts[cut:]:
            if not hasattr(found, name):
                return False
            found = getattr(found, name)
        return True
    return False


def test_the_design_document_names_only_files_and_functions_that_exist() -> None:
    # Modules move (a module that grows becomes a package): the page must follow.
    text = (ROOT / "docs" / "design.md").read_text(encoding="utf-8")
    paths = set(_DOC_PATH.findall(text))
    names = set(_DOC_NAME.findall(text))
    assert len(paths) > 10
    assert len(names) > 10
    assert [p for p in sorted(paths) if not (ROOT / p).exists()] == []
    assert [n for n in sorted(names) if not resolves(n)] == []


# A docstring's cross-reference, :func:`~pipeline.model.apkm.fit_apkm` and the like.
_CODE_NAME = re.compile(r":(?:mod|func|class|meth|attr|data|exc):`~?(pipeline(?:\.\w+)+)`")


def test_the_code_cross_references_only_what_exists() -> None:
    # Modules move: a docstring that still names the old place misleads its reader.
    names = {
        (str(file.relative_to(ROOT)), name)
        for file in sorted((ROOT / "pipeline").rglob("*.py"))
        for name in _CODE_NAME.findall(file.read_text(encoding="utf-8"))
    }
    assert len(names) > 100
    assert [(f, n) for f, n in sorted(names) if not resolves(n)] == []


# A file of the repository a docstring or comment points at: ``tests/io/test_x.py``.
_CODE_PATH = re.compile(r"[`(\s]((?:tests|bench|schemas|tools|fuzz|sample_logs)/[\w./-]*\w)")


def test_the_code_points_only_at_files_that_exist() -> None:
    cited = {
        (str(file.relative_to(ROOT)), path)
        for file in sorted((ROOT / "pipeline").rglob("*.py"))
        for path in _CODE_PATH.findall(file.read_text(encoding="utf-8"))
    }
    assert len(cited) > 10
    assert [(f, p) for f, p in sorted(cited) if not (ROOT / p).exists()] == []


def test_a_moved_module_or_function_is_not_resolved() -> None:
    assert resolves("pipeline.model.relations.allen.point_conditions")
    assert not resolves("pipeline.model.relations.allen.no_such_function")
    assert not resolves("pipeline.model.no_such_module")


def test_the_code_cites_the_design_document() -> None:
    # Guards the check itself: were the pattern to stop matching, the test above would
    # pass on nothing.
    this = Path(__file__).resolve()
    design = {
        name
        for folder in SCANNED
        for file in sorted((ROOT / folder).rglob("*.py"))
        if file != this
        for c in citations(file.read_text(encoding="utf-8"), file.name)
        if c.path == "docs/design.md"
        for name in c.sections
    }
    assert {"Data model", "Fit", "Infer", "Baseline", "Scoring", "STTCs"} <= design


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ('(docs/design.md, "Infer", steps 1 and 2)', [("docs/design.md", ("Infer",))]),
        ('with docs/design.md ("Infer", "Baseline")', [("docs/design.md", ("Infer", "Baseline"))]),
        ('the README\'s "Label noise" section', [("README.md", ("Label noise",))]),
        ('The README ("Limits") lists', [("README.md", ("Limits",))]),
        ('(docs/design.md,\n    # "Infer" step 2)', [("docs/design.md", ("Infer",))]),
        ("see README.md for the API", [("README.md", ())]),
        ("docs/notes.txt.", [("docs/notes.txt", ())]),
        ('"A" and "B" of SPEC.md, "C" and "D"', [("SPEC.md", ("C", "D"))]),
        ("https://example.org/docs/x/README.md", []),
        ('README = (ROOT / "README.md").read_text()', [("README.md", ()), ("README.md", ())]),
    ],
)
def test_citations_are_read_with_their_sections(
    text: str, expected: list[tuple[str, tuple[str, ...]]]
) -> None:
    assert [(c.path, c.sections) for c in citations(text, "x.py")] == expected


def test_made_up_files_and_sections_are_reported(tmp_path: Path) -> None:
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "design.md").write_text(
        "# Design\n\n## Fit\n\n```\n## Code\n```\n", encoding="utf-8"
    )
    (tmp_path / "README.md").write_text("## Label noise: the noisy benchmarks\n", "utf-8")
    (tmp_path / "pipeline").mkdir()
    (tmp_path / "pipeline" / "m.py").write_text(
        '"""A (docs/design.md, "Fit"), B (README, "Label noise").\n\n'
        'C (DESIGN.md, "Fit"), D (docs/design.md, "Infer"), E (docs/gone.md),\n'
        'F (docs/design.md, "Code").\n"""\n',
        encoding="utf-8",
    )
    assert problems(tmp_path, ("pipeline",)) == [
        "pipeline/m.py: cites DESIGN.md, which is not in the repository",
        'pipeline/m.py: cites docs/design.md, "Infer", which is not one of its headings',
        "pipeline/m.py: cites docs/gone.md, which is not in the repository",
        'pipeline/m.py: cites docs/design.md, "Code", which is not one of its headings',
    ]
