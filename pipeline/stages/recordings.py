"""Reading recordings into a keypoint table in memory, with a progress bar.

:func:`read_recordings` finds the recordings in the sources, reads each with the reader
its content calls for and checks the segments against the keypoint table's rules, as
:mod:`pipeline.stages.extract` does before it writes the table; the stages that learn
from recordings directly (evaluate, batch) and the Python API read them with it.
:class:`ExtractOptions` are the reading's parameters.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import pyarrow as pa

from pipeline.errors import InputError, UsageError
from pipeline.io.digest import sha256_of
from pipeline.io.inputs import recorded_path
from pipeline.io.keypoints import InputDigest, check_segments, keypoints_table
from pipeline.io.messages import DEFAULT_TOPIC
from pipeline.io.readers import Artefact, ReadOptions, find_recordings, reader_for
from pipeline.io.records import Rejected, Segment, Truncated
from pipeline.limits import MAX_FPS, MAX_OBSERVATIONS
from pipeline.stages.progress import progress_bar

__all__ = ["ExtractOptions", "Extracted", "read_recordings", "truncated_among"]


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
        """The truncated recordings among the rejected (:func:`truncated_among`)."""
        return truncated_among(self.rejected)


def truncated_among(rejected: Iterable[Rejected]) -> tuple[Truncated, ...]:
    """The truncated recordings among ``rejected``, with what was recovered of each."""
    return tuple(r for r in rejected if isinstance(r, Truncated))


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
