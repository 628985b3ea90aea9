"""The custom import contract (tools/import_contracts.py) on import graphs built by hand."""

from __future__ import annotations

import grimp
from importlinter.domain.contract import ContractCheck

from tools.import_contracts import AllowedImportsContract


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
