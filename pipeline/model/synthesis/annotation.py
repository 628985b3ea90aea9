"""Annotation noise: how people who label video segment one hand's true actions.

``ttm-pipe synth`` first times every action of a demonstration exactly
(:mod:`pipeline.model.synthesis.executions`); a person stepping through the video then labels it.
Labels made that way disagree with the true boundaries, and with other people's, in
ways that matter to a learner (:class:`~pipeline.model.synthesis.taskspec.AnnotationNoise`):

1. a segment is not labelled at all (``missed``);
2. a short segment is folded into a neighbour on the same hand (``merge``), which then
   covers it;
3. a segment is labelled as two segments of the same action (``split``), cut at a
   uniform point of its middle half;
4. every cut moves by a truncated normal amount (``boundary``), and all of the hand's
   cuts by one more amount, the annotator's lag in this demonstration (``offset``).
   A cut that ends one segment and starts the next is one cut: it moves once, and the
   two segments still meet. Annotators keep segments in order, so the moved cuts are
   put back in order (a cut cannot pass the next one).

The frame rounding and the small keypoint jitter of the spec come after this, in the
planner, as they do for noise-free labels.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final

import numpy as np

from pipeline.model.synthesis.taskspec import AnnotationNoise

__all__ = ["Segment", "annotate"]

Segment = tuple[str, float, float]
"""(action, start, end) of one segment of a hand, seconds."""

_TRUNCATE: Final = 3.0  # stds: as every distribution of a task spec
_DIGITS: Final = 9  # cuts are compared at ns resolution, as the planner keys them


def _truncated(rng: np.random.Generator, std: float) -> float:
    if not std:
        return 0.0
    return float(np.clip(rng.normal(0.0, std), -_TRUNCATE * std, _TRUNCATE * std))


def _merge(
    segments: list[Segment], noise: AnnotationNoise, rng: np.random.Generator
) -> list[Segment]:
    out = list(segments)
    k = 0
    while k < len(out):
        _, start, end = out[k]
        short = end - start < noise.merge_below
        if len(out) > 1 and short and rng.random() < noise.merge:
            neighbours = [j for j in (k - 1, k + 1) if 0 <= j < len(out)]
            j = neighbours[int(rng.integers(len(neighbours)))]
            other, s, e = out[j]
            out[j] = (other, min(s, start), max(e, end))
            del out[k]
            continue  # the segment now at k has not been looked at yet
        k += 1
    return out


def _split(
    segments: list[Segment], noise: AnnotationNoise, rng: np.random.Generator
) -> list[Segment]:
    out: list[Segment] = []
    for action, start, end in segments:
        if rng.random() < noise.split:
            cut = start + (end - start) * float(rng.uniform(0.25, 0.75))
            out += [(action, start, cut), (action, cut, end)]
        else:
            out.append((action, start, end))
    return out


def annotate(
    segments: Sequence[Segment], noise: AnnotationNoise, rng: np.random.Generator
) -> list[Segment]:
    """Return how an annotator labels one hand's true ``segments`` (in time order).

    Args:
        segments: The hand's actions as (action, start, end), seconds, in order and not
            overlapping.
        noise: What the annotator gets wrong (see the module docstring).
        rng: The random stream of this hand's labels.

    Returns:
        The labelled segments, in order; cuts that were shared stay shared.

    >>> from pipeline.model.synthesis.taskspec import AnnotationNoise
    >>> rng = np.random.default_rng(0)
    >>> labels = annotate([("a", 0.0, 1.0), ("b", 1.0, 2.0)], AnnotationNoise(boundary=0.1), rng)
    >>> labels[0][2] == labels[1][1]  # the shared cut moved once, for both
    True
    """
    out = [s for s in segments if not (noise.missed and rng.random() < noise.missed)]
    if noise.merge:
        out = _merge(out, noise, rng)
    if noise.split:
        out = _split(out, noise, rng)
    if not (noise.boundary or noise.offset):
        return out
    cuts = sorted({round(t, _DIGITS) for _, start, end in out for t in (start, end)})
    lag = _truncated(rng, noise.offset)
    moved = sorted(t + lag + _truncated(rng, noise.boundary) for t in cuts)
    where = dict(zip(cuts, moved, strict=True))
    return [
        (action, where[round(start, _DIGITS)], where[round(end, _DIGITS)])
        for action, start, end in out
    ]
