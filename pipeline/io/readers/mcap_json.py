"""MCAP files with a JSON-encoded annotation channel, through the ``mcap`` library.

The channel's message encoding is ``json`` and its schema (encoding ``jsonschema``) is
``schemas/action_segment.schema.json``; every message is validated against our copy of
that schema, whatever the file embeds.
"""

from __future__ import annotations

from collections.abc import Iterator

from mcap.reader import make_reader
from mcap.summary import Summary

from pipeline.errors import InputError
from pipeline.io.messages import observation_from_json
from pipeline.io.readers.base import ReadOptions, Recording, guarded, library_errors, oversized
from pipeline.io.records import Record, Rejected, Segment

__all__ = ["McapJsonReader"]


class McapJsonReader:
    """Reads JSON ActionSegment messages of one topic from a non-ROS MCAP file."""

    name = "mcap-json"

    def read(self, recording: Recording, options: ReadOptions) -> Iterator[Record]:
        """Yield the segments on ``options.topic``, in log-time order."""
        path = recording.path
        with path.open("rb") as stream:
            with library_errors(path):
                # Chunk checksums catch a damaged chunk that would otherwise decode to
                # fewer messages without an error.
                reader = make_reader(stream, validate_crcs=True)
                summary = reader.get_summary()
            if summary is not None:
                channels = [c for c in summary.channels.values() if c.topic == options.topic]
                if not channels:
                    topics = ", ".join(sorted({c.topic for c in summary.channels.values()}))
                    msg = (
                        f"no topic {options.topic!r} (topics: {topics or 'none'}); "
                        "choose one with --topic"
                    )
                    raise InputError(path, msg)
                for channel in channels:
                    if channel.message_encoding != "json":
                        msg = (
                            f"topic {options.topic!r} has message encoding "
                            f"{channel.message_encoding!r}, expected 'json'"
                        )
                        raise InputError(path, msg)
            messages = reader.iter_messages(topics=[options.topic], log_time_order=True)
            read = 0
            for item in guarded(messages, path):
                read += 1
                _schema, channel, message = item
                record = f"{channel.topic}@{message.log_time}"
                if too_large := oversized(path, record, message.data):
                    yield too_large
                    continue
                try:
                    obs = observation_from_json(message.data)
                except ValueError as err:
                    yield Rejected(path, record, str(err))
                    continue
                yield Segment.read(obs, path, record, recording.name)
            expected = _message_count(summary, options.topic)
            if read < expected:
                msg = f"damaged recording: read {read} of {expected} messages on {options.topic!r}"
                raise InputError(path, msg)


def _message_count(summary: Summary | None, topic: str) -> int:
    """Return how many messages on ``topic`` the summary's statistics count (0: unknown)."""
    if summary is None or summary.statistics is None:
        return 0
    counts = summary.statistics.channel_message_counts
    return sum(counts.get(cid, 0) for cid, c in summary.channels.items() if c.topic == topic)
