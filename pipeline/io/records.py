"""What a reader yields: labelled segments, and records it had to reject.

Readers never raise for one bad record: they yield a :class:`Rejected` naming it, and the
extract stage decides whether that is an error (the default) or a skipped record
(``--skip-invalid``). A file that cannot be read at all raises
:class:`~pipeline.errors.InputError`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pipeline.errors import InputError
from pipeline.model.actions import Observation

__all__ = ["Record", "Rejected", "Segment", "Truncated", "source_of"]


def source_of(path: Path, record: str) -> str:
    """Return the ``source`` text of a record: ``file:record``."""
    return f"{path}:{record}"


@dataclass(frozen=True, slots=True)
class Segment(Observation):
    """An observation as read from a recording, with the file and record it came from."""

    path: Path
    record: str

    @classmethod
    def read(cls, obs: Observation, path: Path, record: str, recording_name: str) -> Segment:
        """Return ``obs`` as read from ``path``; an empty demo id becomes the recording's name."""
        return cls(
            demo_id=obs.demo_id or recording_name,
            hand=obs.hand,
            verb=obs.verb,
            object=obs.object,
            start_ns=obs.start_ns,
            end_ns=obs.end_ns,
            path=path,
            record=record,
        )

    @property
    def source(self) -> str:
        """The ``source`` column: file and record."""
        return source_of(self.path, self.record)


@dataclass(frozen=True, slots=True)
class Rejected:
    """A record that could not be read, with the reason."""

    path: Path
    record: str | None
    reason: str

    def error(self) -> InputError:
        """Return the error that reports this record."""
        return InputError(self.path, self.reason, self.record)


@dataclass(frozen=True, slots=True)
class Truncated(Rejected):
    """The lost end of a truncated recording (a recorder that crashed or was killed).

    A reader that recovers a truncated recording yields its complete messages, then this
    record once: with ``skip_invalid`` it is the recording's entry in the rejected table,
    otherwise :meth:`error` stops extract.

    Attributes:
        size: Where the data stops: the size of the cut file, bytes.
        recovered: How many complete messages on the topic were read before the cut.
        data_complete: Every message was read; only the index after them is lost.
        storage: The cut storage file of a ROS 2 bag directory (``path``), else ``None``.
    """

    size: int
    recovered: int
    data_complete: bool = False
    storage: str | None = None

    @classmethod
    def at(
        cls,
        path: Path,
        size: int,
        recovered: int,
        *,
        data_complete: bool = False,
        storage: str | None = None,
    ) -> Truncated:
        """Return the loss of ``path``, cut at byte ``size`` after ``recovered`` messages."""
        what = f"storage file {storage}" if storage else "file"
        if data_complete:
            reason = (
                f"{what} truncated at byte {size}, after its last message: all {recovered} "
                "messages recovered, only the index lost"
            )
        else:
            reason = (
                f"{what} truncated at byte {size}: {_count(recovered)} recovered, the rest lost"
            )
        return cls(path, None, reason, size, recovered, data_complete, storage)

    def error(self) -> InputError:
        """Return the error that reports the truncation when records may not be skipped."""
        what = f"storage file {self.storage}" if self.storage else "file"
        reason = (
            f"{what} truncated at byte {self.size} (a recorder that stopped mid-write?); "
            f"--skip-invalid keeps the {_count(self.recovered)} before the cut"
        )
        return InputError(self.path, reason)


def _count(messages: int) -> str:
    return f"{messages} complete message{'' if messages == 1 else 's'}"


Record = Segment | Rejected
