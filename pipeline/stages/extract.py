"""The extract stage: recordings in, ``keypoints.parquet`` out.

It finds the recordings in the sources, reads each with the reader its content calls
for, checks the segments against the keypoint table's rules, and writes the table. By
default the first bad record is an error; with ``skip_invalid`` every bad record (or
unreadable recording) is left out and written, with its reason, beside the output
(``keypoints.rejected.parquet`` for ``keypoints.parquet``, :func:`rejected_path`). A
truncated recording (a recorder that crashed) is an error too by default; with
``skip_invalid`` its complete messages are kept and the loss is one
:class:`~pipeline.io.records.Truncated` entry of the rejected list.
:func:`read_recordings` is the same reading, in memory (the evaluate stage reads
recordings with it).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import pyarrow as pa

from pipeline.errors import InputError, UsageError
from pipeline.io.atomic import check_destination
from pipeline.io.digest import sha256_of
from pipeline.io.inputs import recorded_path
from pipeline.io.keypoints import InputDigest, check_segments, keypoints_table, write_keypoints
from pipeline.io.messages import DEFAULT_TOPIC
from pipeline.io.readers import Artefact, ReadOptions, find_recordings, reader_for
from pipeline.io.records import Rejected, Segment, Truncated
from pipeline.io.rejected import rejected_path, write_rejected
from pipeline.limits import MAX_FPS, MAX_OBSERVATIONS
from pipeline.stages.progress import progress_bar

__all__ = ["ExtractOptions", "ExtractResult", "Extracted", "extract", "read_recordings"]


@dataclass(frozen=True, slots=True)
class ExtractOptions:
    """Parameters of the extract stage.

    Attributes:
        topic: Annotation topic in ROS and MCAP recordings.
        fps: Frame rate of KIT Bimanual Actions label files.
        skip_invalid: Leave bad records out (and list them) instead of failing.
    """

    topic: str = DEFAULT_TOPIC
    fps: float = 30.0
    skip_invalid: bool = False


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
        """The truncated recordings among the rejected, with what was recovered of each."""
        return tuple(r for r in self.rejected if isinstance(r, Truncated))


@dataclass(frozen=True, slots=True)
class Extracted:
    """The keypoint table of some recordings, in memory (:func:`read_recordings`).

    Attributes:
        table: The keypoint table, with the recordings' digests and the options in its
            metadata, as :func:`extract` writes it.
        demos: Number of demonstrations in it.
        recordings: Number of recordings read.
        rejected: The records left out (``skip_invalid`` only); a truncated recording's
            loss is a :class:`~pipeline.io.records.Truncated` among them.
        artefacts: Files of ttm-pipe's own in the searched directories (a dataset's
            ``truth.json``), left out as no recordings.
    """

    table: pa.Table
    demos: int
    recordings: int
    rejected: tuple[Rejected, ...] = ()
    artefacts: tuple[Artefact, ...] = ()

    @property
    def truncated(self) -> tuple[Truncated, ...]:
        """The truncated recordings among the rejected, with what was recovered of each."""
        return tuple(r for r in self.rejected if isinstance(r, Truncated))


def read_recordings(
    sources: Sequence[Path | str],
    options: ExtractOptions | None = None,
    *,
    show_progress: bool = True,
    artefact: Path | None = None,
) -> Extracted:
    """Read the recordings in ``sources`` into a keypoint table, in memory.

    The table's metadata records each recording's path relative to the folder of
    ``artefact``, the file the table is to be written to (as given without one).

    Raises:
        InputError: A source is missing or unreadable, or (without ``skip_invalid``) a
            record is invalid.
        UsageError: An option is out of range.
    """
    options = options or ExtractOptions()
    if not 0 < options.fps <= MAX_FPS:  # also false for nan
        msg = f"fps must be positive and at most {MAX_FPS:g}, got {options.fps}"
        raise UsageError(msg, option="fps")
    found = find_recordings([Path(s) for s in sources])
    recordings = found.recordings
    read_options = ReadOptions(topic=options.topic, fps=options.fps)
    segments: list[Segment] = []
    rejected: list[Rejected] = []
    with progress_bar() as progress:
        task = progress.add_task("extract", total=len(recordings), visible=show_progress)
        for recording in recordings:
            try:
                for record in reader_for(recording.path).read(recording, read_options):
                    if len(segments) + len(rejected) >= MAX_OBSERVATIONS:
                        # A UsageError, not an InputError: --skip-invalid must not skip it.
                        msg = (
                            f"more than {MAX_OBSERVATIONS} records by {recording.path}: "
                            "one keypoint table takes at most that many; extract fewer "
                            "recordings at a time"
                        )
                        raise UsageError(msg)
                    if isinstance(record, Segment):
                        segments.append(record)
                    elif options.skip_invalid:
                        rejected.append(record)
                    else:
                        raise record.error()
            except InputError as err:
                if not options.skip_invalid:
                    raise
                # The rest of the recording is unreadable: one rejection stands for it;
                # what was read before the fault is kept.
                rejected.append(Rejected(err.path, err.record, err.reason))
            progress.advance(task)
    kept, broken = check_segments(segments)
    if broken and not options.skip_invalid:
        raise broken[0].error()
    rejected.extend(broken)
    paths = [
        str(r.path) if artefact is None else recorded_path(r.path, artefact) for r in recordings
    ]
    inputs = [InputDigest(p, sha256_of(r.path)) for p, r in zip(paths, recordings, strict=True)]
    return Extracted(
        table=keypoints_table(kept, inputs, asdict(options)),
        demos=len({s.demo_id for s in kept}),
        recordings=len(recordings),
        rejected=tuple(rejected),
        artefacts=tuple(found.artefacts),
    )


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
