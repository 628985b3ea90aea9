"""The one error hierarchy of ttm-pipe.

Every error a user can cause derives from :class:`PipelineError` and carries the exit
status the command line returns for it. Errors caused by an input name the file, the
record inside it (a line, or a topic and log time) and the reason, and build their
message from these fields, so that callers can also read them programmatically.

Errors with fields of their own pickle by them (``__reduce__``), so that one raised in a
worker process of :mod:`pipeline.stages.parallel` reaches the main process whole: the
default pickling calls ``__init__(*args)``, and ``args`` holds only the message.

Exit statuses (documented in the README):

* 0: success;
* 1: a bug (an exception that is not a :class:`PipelineError`), printed with traceback;
* 2: bad input or bad usage (:class:`InputError`, :class:`UsageError`);
* 3: an output could not be written (:class:`OutputError`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = [
    "InfeasibleError",
    "InputError",
    "OutputError",
    "PipelineError",
    "SpecError",
    "UsageError",
]


class PipelineError(Exception):
    """Base of every error a user can cause; ``exit_code`` is the CLI's exit status."""

    exit_code: int = 2


class UsageError(PipelineError):
    """Options that do not fit together, or a request the stage cannot serve.

    Args:
        message: What is wrong, in the terms of whoever set it: a stage's check names
            the parameter as the Python API has it (``min_std must be positive``).
        option: That parameter, when the message begins with it: the command line
            shows the message with the parameter's flag instead (``--min-std ...``).
    """

    def __init__(self, message: str, option: str | None = None) -> None:
        self.option = option
        super().__init__(message)

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle by the message and the option (see the module docstring)."""
        return (type(self), (str(self), self.option))

    def flagged(self) -> str:
        """The message as the command line says it: the parameter as its flag."""
        text = str(self)
        if self.option is None or not text.startswith(self.option):
            return text
        return f"--{self.option.replace('_', '-')}{text[len(self.option) :]}"


class InputError(PipelineError):
    """An input file, or a record in it, is missing, unreadable or invalid.

    Args:
        path: The file (or bag directory) at fault.
        reason: What is wrong, in a few words.
        record: Where in the file: ``"line 12"``, ``"/topic @ 1700000000000000000"``;
            ``None`` when the file as a whole is at fault.
    """

    def __init__(self, path: Path | str, reason: str, record: str | None = None) -> None:
        self.path = Path(path)
        self.reason = reason
        self.record = record
        super().__init__(self.message)

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle by the fields (the default passes ``args``, the message, to __init__)."""
        return type(self), (self.path, self.reason, self.record), self.__dict__

    @property
    def message(self) -> str:
        """One line: ``path: record: reason``."""
        where = f"{self.path}: {self.record}" if self.record else str(self.path)
        return f"{where}: {self.reason}"


class OutputError(PipelineError):
    """An output could not be written (the previous artefact, if any, is intact)."""

    exit_code = 3

    def __init__(self, path: Path | str, reason: str) -> None:
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"{self.path}: cannot write: {reason}")

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle by the fields (the default passes ``args``, the message, to __init__)."""
        return type(self), (self.path, self.reason), self.__dict__


class InfeasibleError(PipelineError):
    """A model problem has no solution: constraints that cannot hold together.

    Args:
        message: What conflicts, in one line.
        conflicts: The names of the constraints that conflict, for callers to inspect.
    """

    def __init__(self, message: str, conflicts: tuple[str, ...] = ()) -> None:
        self.conflicts = conflicts
        super().__init__(message)

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle by the message and the conflicts (see the module docstring)."""
        return (type(self), (str(self), self.conflicts))


class SpecError(PipelineError):
    """A task spec that is well-formed but names things that do not exist, or is void."""
