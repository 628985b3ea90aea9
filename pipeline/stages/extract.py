"""The extract stage: recordings in, ``keypoints.parquet`` out.

It finds the recordings in the sources, reads each with the reader its content calls
for, checks the segments against the keypoint table's rules, and writes the table. By
default the first bad record is an error; with ``skip_invalid`` every bad record (or
unreadable recording) is left out and written, with its reason, beside the output
(``keypoints.rejected.parquet`` for ``keypoints.parquet``, :func:`rejected_path`). A
truncated recording (a recorder that crashed) is an error too by default; with
``skip_invalid`` its complete messages are kept and the loss is one
:class:`~pipeline.io.records.Truncated` entry of the rejected list.
The reading itself is :func:`~pipeline.stages.recordings.read_recordings`, the same in
memory (the evaluate and batch stages read recordings with it), importable from here too.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from pipeline.errors import InputError, UsageError
from pipeline.io.atomic import check_destination
from pipeline.io.keypoints import write_keypoints
from pipeline.io.readers import Artefact
from pipeline.io.records import Rejected, Truncated
from pipeline.io.rejected import rejected_path, write_rejected
from pipeline.stages.recordings import (
    Extracted,
    ExtractOptions,
    read_recordings,
    truncated_among,
)

__all__ = ["ExtractOptions", "ExtractResult", "Extracted", "extract", "read_recordings"]


@dataclass(frozen=True, slots=True)
class ExtractResult:
    """What an extract run wrote."""

    output: Path
    rows: int
    demos: int
    recordings: int
    rejected: tuple[Rejected, ...] = ()
    rejected_output: Path | None = field(default=None)
    artefacts: tuple[Artefact, ...] = ()

    @property
    def truncated(self) -> tuple[Truncated, ...]:
        """The truncated recordings among the rejected (:func:`truncated_among`)."""
        return truncated_among(self.rejected)


def extract(
    sources: Sequence[Path | str],
    output: Path | str,
    options: ExtractOptions | None = None,
    *,
    show_progress: bool = True,
) -> ExtractResult:
    """Read the recordings in ``sources`` and write the keypoint table to ``output``.

    Raises:
        InputError: A source is missing or unreadable, or (without ``skip_invalid``) a
            record is invalid; nothing is written then.
        UsageError: ``output`` (or its rejected list) is a folder, or under a file; or,
            with ``skip_invalid``, every record was rejected: the rejected list is
            written, the table is not.
        OutputError: The output cannot be written.
    """
    options = options or ExtractOptions()
    output = Path(output)
    rejected_output = rejected_path(output)
    # Before reading: a wrong -o is known before the recordings are read.
    check_destination(output)
    if options.skip_invalid:
        check_destination(rejected_output)
    extracted = read_recordings(sources, options, show_progress=show_progress, artefact=output)
    if options.skip_invalid and extracted.table.num_rows == 0 and extracted.rejected:
        # Every input was bad: an empty table would pass for a result. The list says why.
        write_rejected(extracted.rejected, rejected_output)
        raise UsageError(_nothing_kept(extracted.rejected, rejected_output))
    write_keypoints(extracted.table, output)
    if options.skip_invalid:
        write_rejected(extracted.rejected, rejected_output)
    else:
        # A list left by an earlier --skip-invalid run would describe another table.
        rejected_output.unlink(missing_ok=True)
    return ExtractResult(
        output=output,
        rows=extracted.table.num_rows,
        demos=extracted.demos,
        recordings=extracted.recordings,
        rejected=extracted.rejected,
        rejected_output=rejected_output if options.skip_invalid else None,
        artefacts=extracted.artefacts,
    )


def _nothing_kept(rejected: Sequence[Rejected], listed: Path) -> str:
    """The error of a run whose every record was rejected: how many, where, the first."""
    files = len({r.path for r in rejected})
    # As the list has it (a truncation's error() would offer --skip-invalid).
    first = InputError(rejected[0].path, rejected[0].reason, rejected[0].record)
    return (
        f"no input gave a record: {files} {'file' if files == 1 else 'files'} rejected "
        f"({len(rejected)} {'record' if len(rejected) == 1 else 'records'}), listed in "
        f"{listed}; the first: {first}"
    )
