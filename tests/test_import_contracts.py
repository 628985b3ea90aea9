"""The import contracts of pyproject.toml reject the imports they forbid.

The custom contract (tools/import_contracts.py) on import graphs built by hand; the
layers and the independence of the stages by ``lint-imports`` itself, run on a copy of
the package with one forbidden import added.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import grimp
import pytest
from importlinter.domain.contract import ContractCheck

from tools.import_contracts import AllowedImportsContract

ROOT = Path(__file__).resolve().parents[1]
LAYERS = "Layers: cli -> stages -> plots | io -> model"
STAGES = "Stages are independent of each other"
# What the independence of the stages leaves out, as pyproject.toml's comment says: the
# stages that run others, and the support modules, which are no stage.
ORCHESTRATING = {"batch", "evaluate_sweep"}
SUPPORT = {
    "checks",
    "fitting",
    "htmlreport",
    "observations",
    "parallel",
    "planning",
    "progress",
    "recordings",
}


def contract(allowed: list[str]) -> AllowedImportsContract:
    return AllowedImportsContract(
        "model",
        {"root_packages": ["pipeline"]},
        {"source_modules": ["pipeline.model"], "allowed_modules": allowed},
    )


def graph(*imports: tuple[str, str, int]) -> grimp.ImportGraph:
    g = grimp.ImportGraph()
    for importer, imported, line in imports:
        g.add_import(
            importer=importer, imported=imported, line_number=line, line_contents="import"
        )
    return g


def test_an_import_outside_the_list_breaks_the_contract_naming_module_and_line() -> None:
    g = graph(
        ("pipeline.model.timebase", "math", 3),
        ("pipeline.model.timebase", "json", 4),
        ("pipeline.model.relations.fuzzy", "numpy", 5),
        (
            "pipeline.model.relations.fuzzy",
            "pipeline.defaults",
            6,
        ),  # the root package: layers' job
        ("pipeline.io.apkm", "json", 7),  # not a source module
    )
    check = contract(["math", "numpy"]).check(g, verbose=False)
    assert not check.kept
    assert check.metadata["violations"] == [("pipeline.model.timebase", "json", [4])]


def test_a_package_inside_an_allowed_one_is_allowed_and_a_clean_graph_keeps_it() -> None:
    g = graph(("pipeline.model.mixture", "scipy.special", 2), ("pipeline.model", "typing", 1))
    check: ContractCheck = contract(["scipy", "typing"]).check(g, verbose=False)
    assert check.kept
    assert check.metadata["violations"] == []


def lint_imports(tmp_path: Path, added: dict[str, str]) -> subprocess.CompletedProcess[str]:
    """``lint-imports`` with pyproject.toml's contracts on a copy of the package.

    ``added``: a line of code appended to each named file of the copy (its path under
    the repository).
    """
    for folder in ("pipeline", "tools"):
        shutil.copytree(
            ROOT / folder, tmp_path / folder, ignore=shutil.ignore_patterns("__pycache__")
        )
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    for path, line in added.items():
        with (tmp_path / path).open("a", encoding="utf-8") as file:
            file.write(f"\n{line}\n")
    command = Path(sys.executable).parent / "lint-imports"
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}  # the copy, not the repository
    return subprocess.run(
        [command, "--no-cache", "--no-logo"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )


def test_the_copy_of_the_package_keeps_every_contract(tmp_path: Path) -> None:
    done = lint_imports(tmp_path, {})
    assert done.returncode == 0, done.stdout
    assert f"{STAGES} KEPT (1 ignored import)" in done.stdout


@pytest.mark.parametrize(
    ("path", "line", "broken"),
    [
        # One stage importing another, directly.
        (
            "pipeline/stages/report/__init__.py",
            "import pipeline.stages.fit",
            "pipeline.stages.report is not allowed to import pipeline.stages.fit",
        ),
        # A stage's part belongs to its stage.
        (
            "pipeline/stages/validate/folds.py",
            "from pipeline.stages.infer import infer",
            "pipeline.stages.validate is not allowed to import pipeline.stages.infer",
        ),
        # evaluate's one ignored import (of evaluation_report) allows no other.
        (
            "pipeline/stages/evaluate/__init__.py",
            "import pipeline.stages.extract",
            "pipeline.stages.evaluate is not allowed to import pipeline.stages.extract",
        ),
        # Through a support module: fit and report import observations, which would
        # import plan.
        (
            "pipeline/stages/observations.py",
            "import pipeline.stages.plan",
            "pipeline.stages.fit is not allowed to import pipeline.stages.plan",
        ),
        # Through an orchestrating stage, left out of the contract but not a way round it.
        (
            "pipeline/stages/sweep.py",
            "import pipeline.stages.batch",
            "pipeline.stages.sweep is not allowed to import pipeline.stages.fit",
        ),
    ],
)
def test_an_import_of_one_stage_in_another_breaks_their_independence(
    tmp_path: Path, path: str, line: str, broken: str
) -> None:
    done = lint_imports(tmp_path, {path: line})
    assert done.returncode == 1, done.stdout
    assert f"{STAGES} BROKEN" in done.stdout
    assert f"{LAYERS} KEPT" in done.stdout
    assert broken in done.stdout


def test_io_importing_plots_breaks_the_layers(tmp_path: Path) -> None:
    """plots and io are one layer of independent siblings: neither imports the other."""
    done = lint_imports(tmp_path, {"pipeline/io/plan.py": "import pipeline.plots.timeline"})
    assert done.returncode == 1, done.stdout
    assert f"{LAYERS} BROKEN" in done.stdout
    assert f"{STAGES} KEPT" in done.stdout
    assert "pipeline.io is not allowed to import pipeline.plots" in done.stdout


def test_every_module_of_the_stages_is_in_the_contract_or_left_out_by_name() -> None:
    """A new stage is held to the contract, or named here as what it is."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    [contract] = [c for c in config["tool"]["importlinter"]["contracts"] if c["name"] == STAGES]
    named = {m.removeprefix("pipeline.stages.") for m in contract["modules"]}
    folder = ROOT / "pipeline" / "stages"
    found = {p.stem for p in folder.glob("*.py") if p.stem != "__init__"}
    found |= {p.parent.name for p in folder.glob("*/__init__.py")}
    assert named.isdisjoint(ORCHESTRATING | SUPPORT)
    assert found == named | ORCHESTRATING | SUPPORT
