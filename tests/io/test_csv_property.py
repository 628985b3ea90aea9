"""Property: any valid demonstrations survive CSV -> extract -> Parquet unchanged."""

from __future__ import annotations

import itertools
import re
import tempfile
from pathlib import Path
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.io import writers
from pipeline.io.keypoints import read_keypoints
from pipeline.model.actions import Observation
from pipeline.stages.extract import extract

INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1
# Any text CSV can carry, with its special characters made likely.
TEXT_ALPHABET = st.one_of(
    st.characters(codec="utf-8"), st.sampled_from([",", '"', "'", "\n", "\r", " ", ";", "\t"])
)
texts = st.text(TEXT_ALPHABET, max_size=8)
nonempty_texts = st.text(TEXT_ALPHABET, min_size=1, max_size=8)


@st.composite
def hand_sequence(draw: st.DrawFn, demo_id: str, hand: str) -> list[Observation]:
    """Non-overlapping segments over the whole int64 range; some touch, some have gaps."""
    bounds = sorted(draw(st.lists(st.integers(INT64_MIN, INT64_MAX), unique=True, max_size=7)))
    observations = []
    for start, end in itertools.pairwise(bounds):
        if draw(st.booleans()):  # otherwise a gap
            verb, obj = draw(nonempty_texts), draw(texts)
            observations.append(Observation(demo_id, hand, verb, obj, start, end))
    return observations


@st.composite
def demonstrations(draw: st.DrawFn) -> list[Observation]:
    demo_ids = draw(st.lists(nonempty_texts, min_size=1, max_size=3, unique=True))
    observations = [
        obs
        for demo_id in demo_ids
        for hand in draw(st.sets(st.sampled_from(["left", "right"]), min_size=1))
        for obs in draw(hand_sequence(demo_id, hand))
    ]
    return draw(st.permutations(observations))


def line_breaks(obs: Observation) -> int:
    """Physical line breaks inside a record's fields (a reader splits at \\n, \\r, \\r\\n)."""
    return sum(len(re.findall(r"\r\n|\r|\n", t)) for t in (obs.demo_id, obs.verb, obs.object))


def expected_rows(observations: list[Observation], path: Path) -> list[dict[str, Any]]:
    """The keypoint table built by hand; ``source`` names each record's first line."""
    first_line: dict[Observation, int] = {}
    line = 2  # line 1 is the header
    for obs in observations:
        first_line[obs] = line
        line += 1 + line_breaks(obs)
    rows: list[dict[str, Any]] = []
    seq_idx: dict[tuple[str, str], int] = {}
    for obs in sorted(observations, key=lambda o: (o.demo_id, o.hand, o.start_ns)):
        group = (obs.demo_id, obs.hand)
        seq_idx[group] = seq_idx.get(group, -1) + 1
        rows.append(
            {
                "demo_id": obs.demo_id,
                "hand": obs.hand,
                "seq_idx": seq_idx[group],
                "verb": obs.verb,
                "object": obs.object,
                "action": obs.verb + (" " + obs.object if obs.object else ""),
                "start_ns": obs.start_ns,
                "end_ns": obs.end_ns,
                "source": f"{path}:line {first_line[obs]}",
            }
        )
    return rows


@settings(max_examples=50, deadline=None)
@given(demonstrations())
def test_valid_demonstrations_survive_csv_extract_and_parquet_unchanged(
    observations: list[Observation],
) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "labels.csv"
        writers.write_csv(path, observations)

        result = extract([path], Path(tmp) / "keypoints.parquet", show_progress=False)
        table = read_keypoints(Path(tmp) / "keypoints.parquet")

        assert result.rejected == ()
        assert table.to_dict("records") == expected_rows(observations, path)
