"""An import contract that import-linter's own types cannot state; ``lint-imports`` loads it.

``allowed``: every module of the source packages may import the root package's own
modules and the top-level packages the contract names, nothing else (standard library
modules included, by name). import-linter's ``forbidden`` type is a deny-list, so a new
dependency (``json``, ``pathlib``, ``matplotlib`` in the model) passes it unnoticed; an
allow-list fails on it. Which of the root package's own modules a layer may import is
the layers contract's business, not this one's.
"""

from __future__ import annotations

from typing import cast

from grimp import ImportGraph
from importlinter.application import output
from importlinter.domain import fields
from importlinter.domain.contract import Contract, ContractCheck

__all__ = ["AllowedImportsContract"]


class AllowedImportsContract(Contract):
    """The source packages import only the root package and ``allowed_modules``.

    Configuration options:
        - source_modules: The packages held to the list (their submodules included).
        - allowed_modules: Top-level names they may import besides the root package.
    """

    type_name = "allowed"

    source_modules = fields.ListField(subfield=fields.StringField())
    allowed_modules = fields.ListField(subfield=fields.StringField())

    def check(self, graph: ImportGraph, verbose: bool) -> ContractCheck:  # noqa: ARG002 - the interface
        """Every direct import of a source module whose top-level name is not allowed."""
        # The fields hold the parsed lists once the contract is built (import-linter's
        # declarations type them as the field objects).
        sources = cast("list[str]", self.source_modules)
        allowed = set(self.session_options["root_packages"]) | set(
            cast("list[str]", self.allowed_modules)
        )
        violations = []
        for importer in sorted(graph.modules):
            if not any(importer == s or importer.startswith(f"{s}.") for s in sources):
                continue
            for imported in sorted(graph.find_modules_directly_imported_by(importer)):
                if imported.split(".")[0] in allowed:
                    continue
                details = graph.get_import_details(importer=importer, imported=imported)
                lines = sorted({d["line_number"] for d in details})
                violations.append((importer, imported, lines))
        return ContractCheck(kept=not violations, metadata={"violations": violations})

    def render_broken_contract(self, check: ContractCheck) -> None:
        """One line per import outside the list: who imports what, on which lines."""
        for importer, imported, lines in check.metadata["violations"]:
            where = ", ".join(f"l.{n}" for n in lines)
            output.print_error(f"{importer} imports {imported} ({where}), not allowed", bold=False)
        output.new_line()
