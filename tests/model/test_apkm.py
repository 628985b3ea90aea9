"""fit_apkm through a Mapper: fixed chunks of pairs, the same model however they are run.

The batched fitter's result depends on which sets share a batch, so the chunks must
not depend on how they are mapped. The observations: three demonstrations of fourteen
actions, seven per hand, one after the other with a per-demonstration drift: 91 pairs,
two chunks (64 and 27 pairs).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TypeVar

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.model.apkm import APKM, Mapper, fit_apkm
from pipeline.model.differences import keypoint_differences
from pipeline.model.mixture.batched import fit_mixtures
from pipeline.model.relations.allen import KEYPOINTS

T = TypeVar("T")
R = TypeVar("R")

VERBS = ("reach", "grasp", "lift", "carry", "place", "release", "retract")
PAIRS = 91  # 14 actions


def observations() -> tuple[list[str], list[str], np.ndarray, np.ndarray]:
    demo, action, start = [], [], []
    for d, drift in enumerate((0.0, 0.07, -0.05)):
        for obj, offset in (("box", 0.0), ("lid", 0.4)):
            for k, verb in enumerate(VERBS):
                demo.append(f"demo_{d}")
                action.append(f"{verb} {obj}")
                start.append(offset + k * (1.0 + drift))
    starts = np.array(start)
    return demo, action, starts, starts + 0.8


def fitted(map_: Mapper, on_pair: Callable[[], None] | None = None) -> APKM:
    return fit_apkm(*observations(), fitter=fit_mixtures, on_pair=on_pair, map=map_)


class Backwards:
    """A Mapper that runs the last item first, and notes what it was given and when."""

    def __init__(self, progress: list[None]) -> None:
        self.progress = progress
        self.items: list[object] = []
        self.progress_at_call: list[int] = []

    def __call__(
        self,
        function: Callable[[T], R],
        items: Sequence[T],
        /,
        on_result: Callable[[int, R], None] | None = None,
    ) -> list[R]:
        self.items = list(items)
        results: dict[int, R] = {}
        for index in reversed(range(len(items))):
            self.progress_at_call.append(len(self.progress))
            results[index] = function(items[index])
            if on_result is not None:
                on_result(index, results[index])
        return [results[index] for index in range(len(items))]


def test_a_mapper_that_runs_the_chunks_backwards_gives_the_same_model() -> None:
    reference = fit_apkm(*observations(), fitter=fit_mixtures)
    backwards = fitted(Backwards([]))
    assert list(backwards.pairs) == list(reference.pairs) == sorted(reference.pairs)
    assert len(reference.pairs) == PAIRS
    for key, pair in reference.pairs.items():
        for k in KEYPOINTS:
            ours, theirs = backwards.pairs[key].mixtures[k], pair.mixtures[k]
            assert np.array_equal(ours.weights, theirs.weights)
            assert np.array_equal(ours.means, theirs.means)
            assert np.array_equal(ours.stds, theirs.stds)
            assert ours.bic == theirs.bic


def test_the_chunks_are_64_pairs_of_four_sets_each() -> None:
    mapper = Backwards([])
    fitted(mapper)
    sizes = [len(item) if isinstance(item, list) else None for item in mapper.items]
    assert sizes == [4 * 64, 4 * (PAIRS - 64)]


def test_progress_advances_by_each_chunks_pairs_as_its_result_arrives() -> None:
    progress: list[None] = []
    mapper = Backwards(progress)
    fitted(mapper, on_pair=lambda: progress.append(None))
    # The last chunk ran first: its 27 pairs were counted before the first chunk began.
    assert mapper.progress_at_call == [0, PAIRS - 64]
    assert len(progress) == PAIRS


def reference_differences(
    demo: Sequence[str], action: Sequence[str], start: np.ndarray, end: np.ndarray
) -> dict[tuple[str, str], dict[str, list[float]]]:
    """The definition, pair by pair and demonstration by demonstration (docs/design.md, "Fit")."""
    found: dict[tuple[str, str], dict[str, list[float]]] = {}
    for d in sorted(set(demo)):
        mine = [i for i in range(len(demo)) if demo[i] == d]
        for a1 in sorted(set(action)):
            for a2 in sorted(set(action)):
                if a1 >= a2:
                    continue
                for j in (i for i in mine if action[i] == a1):
                    for k in (i for i in mine if action[i] == a2):
                        sets = found.setdefault((a1, a2), {key: [] for key in KEYPOINTS})
                        sets["ss"].append(round(start[j] - start[k], 9))
                        sets["se"].append(round(start[j] - end[k], 9))
                        sets["es"].append(round(end[j] - start[k], 9))
                        sets["ee"].append(round(end[j] - end[k], 9))
    return found


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.sampled_from(["d1", "d2", "d3"]),
            st.sampled_from(["a", "b", "c", "d"]),
            st.integers(0, 50),
            st.integers(1, 20),
        ),
        max_size=25,
    )
)
def test_keypoint_differences_follow_their_definition(
    rows: list[tuple[str, str, int, int]],
) -> None:
    demo = [r[0] for r in rows]
    action = [r[1] for r in rows]
    start = np.array([r[2] / 10 for r in rows])
    end = start + np.array([r[3] / 10 for r in rows])
    found = keypoint_differences(demo, action, start, end)
    expected = reference_differences(demo, action, start, end)
    assert list(found) == sorted(expected)
    for pair, sets in expected.items():
        for key in KEYPOINTS:
            assert found[pair][key].tolist() == sets[key]
