"""What a batch writes about all its tasks: ``batch.json`` and ``index.html``.

:func:`batch_doc` is ``batch.json`` (``schemas/batch.schema.json``): the sources, the
parameters and every task's outcome; :func:`write_index` writes ``index.html``, which
lists the tasks with their figures and links to each one's report and validation, or
its error.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

from pipeline._version import __version__
from pipeline.stages.batch.job import TaskOutcome
from pipeline.stages.batch.options import BatchOptions

__all__ = ["BATCH_CONTRACT", "batch_doc", "write_index"]

BATCH_CONTRACT: Final = "batch.schema.json"


def batch_doc(
    sources: Sequence[Path | str], options: BatchOptions, tasks: Sequence[TaskOutcome]
) -> dict[str, Any]:
    """The content of ``batch.json``: the sources, the parameters, every task's outcome."""
    return {
        "schema": "batch/1",
        "ttm_pipe": __version__,
        "sources": [str(s) for s in sources],
        "parameters": {"group_by": options.group_by, **options.fingerprint_parameters()},
        "tasks": [t.row() for t in tasks],
    }


def _share(x: float | None) -> str:
    return "-" if x is None else f"{x:.4f}"


def _percent(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


def write_index(path: Path, tasks: Sequence[TaskOutcome]) -> None:
    """Write ``index.html`` to ``path``: a row per task, with its links or its error."""
    # The HTML helpers bring matplotlib: imported here, after the tasks ran.
    from pipeline.io.atomic import atomic_output  # noqa: PLC0415
    from pipeline.stages.htmlreport import escape, page  # noqa: PLC0415

    head = (
        "task",
        "demonstrations",
        "actions",
        "subtasks",
        "STTCs",
        "held-out violation rate",
        "within 1 / 2 std",
        "report or error",
    )
    out = ["<table><tr>", *(f"<th>{escape(h)}</th>" for h in head), "</tr>"]
    for t in tasks:
        counts = (t.demos, t.actions, t.subtasks, t.sttcs, _share(t.violation_rate))
        within = f"{_percent(t.within_1_std)} / {_percent(t.within_2_std)}"
        if t.error is None:
            last = (
                f'<a href="{escape(t.folder)}/report/report.html">report</a>, '
                f'<a href="{escape(t.folder)}/validation/report.html">validation</a>'
            )
        else:
            last = f'<span class="note">failed: {escape(t.error)}</span>'
        out.append(f'<tr class="{"FP" if t.error else ""}"><td>{escape(t.task)}</td>')
        out.extend(f'<td class="num">{n}</td>' for n in counts)
        out.append(f'<td class="num">{within}</td>')
        out.append(f"<td>{last}</td></tr>")
    out.append("</table>")
    failed = sum(t.error is not None for t in tasks)
    sections = [
        f"<h1>ttm-pipe batch: {len(tasks)} tasks</h1>",
        f"<p>{len(tasks) - failed} learned, {failed} failed.</p>",
        "".join(out),
    ]
    with atomic_output(path) as tmp:
        tmp.write_text(page("ttm-pipe batch", sections), encoding="utf-8")
