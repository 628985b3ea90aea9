"""The timeline stage: a picture of a few demonstrations of a keypoint table."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from pipeline.errors import UsageError
from pipeline.io.atomic import atomic_output
from pipeline.io.keypoints import read_keypoints
from pipeline.plots.timeline import timeline_figure

__all__ = ["timeline"]

_FORMATS = (".png", ".svg", ".pdf")


def timeline(
    keypoints: Path | str,
    output: Path | str,
    demos: Sequence[str] = (),
    count: int = 3,
    title: str = "",
) -> list[str]:
    """Draw ``demos`` (default: the first ``count`` by id) of a keypoint table to ``output``.

    Returns:
        The demo ids drawn.

    Raises:
        InputError: The table cannot be read.
        UsageError: A demo id is not in the table, or the output suffix is unknown.
    """
    output = Path(output)
    if output.suffix.lower() not in _FORMATS:
        msg = f"output must end in {', '.join(_FORMATS)}, got {output.name!r}"
        raise UsageError(msg)
    table = read_keypoints(keypoints)
    known = sorted(table["demo_id"].unique())
    if missing := [d for d in demos if d not in known]:
        msg = f"no demonstration {missing[0]!r} in {keypoints}"
        raise UsageError(msg)
    chosen = list(demos) or known[: max(1, count)]
    figure = timeline_figure(table, chosen, title)
    with atomic_output(output) as tmp:
        # metadata without dates keeps the file the same from one run to the next
        figure.savefig(
            tmp,
            format=output.suffix[1:].lower(),
            dpi=110,
            metadata={"Software": None} if output.suffix.lower() == ".png" else None,
        )
    return chosen
