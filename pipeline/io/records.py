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

__all__ = ["Record", "Rejected", "Segment", "source_of"]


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


Record = Segment | Rejected
