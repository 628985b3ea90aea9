"""The ``ttm-pipe`` command line: parses options and calls a stage, nothing more.

Errors a user can cause (:class:`~pipeline.errors.PipelineError`) are turned into one
``error: ...`` line on stderr and their exit status here, in one place; ``--debug``
shows the traceback instead. Any other exception is a bug: exit 1 with the traceback.
A command line that does not parse (an unknown option, a value of the wrong type, a
missing ``-o``) is one ``error: ...`` line and exit 2 as well (:class:`_Group`).

Start-up is part of every command's time, so this module imports only typer, the
standard library and :mod:`pipeline.defaults`: each command imports its stage (and
with it numpy, pandas, scikit-learn) when it runs, after its inputs are found to exist,
and ``--help``, ``--version`` or a missing file cost a fraction of a second
(``tests/test_startup.py``).

Unlike the rest of the package, the modules here do not use ``from __future__ import
annotations``: typer reads the signature of every command on every run, even for
``--version``, and string annotations would be compiled and evaluated anew each time
(230 of them: ``--version`` took a fifth longer); evaluated as the module runs from its
bytecode, they cost a fraction of that. Names imported only for type checking are
quoted.
"""

from pipeline.cli.common import app

# The commands register on the app as their modules are imported: this order is that
# of ``ttm-pipe --help``.
# isort: off
from pipeline.cli import learning, evaluation, tools, validation  # noqa: F401
# isort: on

__all__ = ["app", "main"]


def main() -> None:
    """Entry point of the ``ttm-pipe`` console script."""
    app()
