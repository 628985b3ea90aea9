"""Progress on stderr (rich), so that stdout stays clean for data."""

from __future__ import annotations

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

__all__ = ["progress_bar", "stderr"]

stderr = Console(stderr=True)


def progress_bar() -> Progress:
    """Return a progress display on stderr; it draws nothing when stderr is no terminal."""
    return Progress(
        TextColumn("[progress.description]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=stderr,
        transient=True,
        # Off when stderr is a file or pipe: logs then get the summary lines only.
        disable=not stderr.is_terminal,
    )
