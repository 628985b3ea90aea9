"""The reader protocol, the recordings it reads, and the options it takes."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, TypeVar

from pipeline.errors import InputError, PipelineError
from pipeline.io.messages import DEFAULT_TOPIC
from pipeline.io.records import Record, Rejected
from pipeline.limits import MAX_MESSAGE_BYTES

__all__ = ["ReadOptions", "Reader", "Recording", "guarded", "library_errors", "oversized"]


@dataclass(frozen=True, slots=True)
class Recording:
    """One recording to read: a file, or a ROS 2 bag directory.

    Attributes:
        path: The file or bag directory.
        root: The directory the user named that contains it (the file's own folder
            when the user named the file); KIT label files take their demo id from the
            path relative to it.
    """

    path: Path
    root: Path

    @property
    def name(self) -> str:
        """The recording's name: the file's stem, or the bag directory's name.

        Messages with an empty demo id take it as their demo id.
        """
        if not self.path.is_dir():
            return self.path.stem
        # A bag directory given as "." or ".." has no name of its own.
        return (self.path.resolve() if self.path.name in {"", ".."} else self.path).name


@dataclass(frozen=True, slots=True)
class ReadOptions:
    """Options every reader receives.

    Attributes:
        topic: The annotation topic in ROS and MCAP recordings.
        fps: Frame rate of KIT Bimanual Actions label files, frames per second.
    """

    topic: str = DEFAULT_TOPIC
    fps: float = 30.0


class Reader(Protocol):
    """Reads labelled segments from one kind of recording."""

    name: str

    def read(self, recording: Recording, options: ReadOptions) -> Iterator[Record]:
        """Yield every segment of the recording, or a rejection for a bad record.

        Raises:
            InputError: The recording as a whole cannot be read.
        """
        ...


@contextlib.contextmanager
def library_errors(path: Path, what: str = "unreadable recording") -> Iterator[None]:
    """Turn any failure of a reading library into an :class:`InputError` for ``path``.

    A corrupted or truncated file can make rosbags, mcap or sqlite fail in many ways
    (struct.error, zstd errors, sqlite3.DatabaseError, KeyError, ...); none of them is
    a bug of ours, so all become one clear input error. Only library calls go inside.
    """
    try:
        yield
    except PipelineError:
        raise
    except Exception as err:
        reason = str(err) or type(err).__name__
        raise InputError(path, f"{what}: {reason}") from err


T = TypeVar("T")


def guarded(items: Iterator[T], path: Path) -> Iterator[T]:
    """Iterate a reading library's iterator, its failures turned into input errors.

    Only the library's ``next`` runs inside :func:`library_errors`; the caller's loop
    body does not, so a bug of ours is never reported as a bad recording.
    """
    while True:
        with library_errors(path):
            try:
                item = next(items)
            except StopIteration:
                return
        yield item


def oversized(path: Path, record: str, data: bytes) -> Rejected | None:
    """The rejection of a message larger than :data:`~pipeline.limits.MAX_MESSAGE_BYTES`.

    Checked before decoding: an ActionSegment takes about 100 bytes, and a huge one
    is a corrupted or foreign message that would cost its size again once decoded.
    """
    if len(data) <= MAX_MESSAGE_BYTES:
        return None
    reason = (
        f"message of {len(data)} bytes; an annotation message may have at most "
        f"{MAX_MESSAGE_BYTES} (pipeline/limits.py)"
    )
    return Rejected(path, record, reason)
