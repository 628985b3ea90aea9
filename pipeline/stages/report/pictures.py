"""The pictures of a report: constraint graph, relation matrix, GMMs, timelines.

:func:`draw_pictures` draws each as PNG bytes with its file name and caption: the graph
(each action in the lane of its hand in the plan, when there is one), the relation
matrix of every STTC, the four GMMs of each chosen action pair
(:func:`default_pairs` chooses when the command does not) and the first
demonstrations as timelines.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Final

import pandas as pd

from pipeline.model.apkm import APKM
from pipeline.model.constraints.inference import SEPARATING
from pipeline.model.constraints.task import TaskConstraints
from pipeline.plots.gmm import gmm_panel
from pipeline.plots.graph import constraint_graph_figure
from pipeline.plots.matrix import relation_matrix_figure
from pipeline.plots.timeline import timeline_figure
from pipeline.stages.htmlreport import png_bytes, safe_name

__all__ = ["default_pairs", "draw_pictures"]

_GMM_PAIRS: Final = 4
_TOUCHING: Final = frozenset({"meets", "met_by"})


def default_pairs(model: TaskConstraints) -> list[tuple[str, str]]:
    """The pairs of the strongest STTCs that are not before/after, else the strongest.

    Relations that overlap in time (contains, overlaps, ...) come before meets and
    met_by: their GMMs show the most (the offsets a robot must keep).
    """
    ranked = sorted(model.sttcs, key=lambda c: (c.relation in _TOUCHING, -c.degree, c.a1, c.a2))
    tying = [c for c in ranked if c.relation not in SEPARATING]
    return [(c.a1, c.a2) for c in (tying or ranked)[:_GMM_PAIRS]]


def draw_pictures(  # noqa: PLR0913, PLR0917 - the inputs the pictures are drawn from
    model: TaskConstraints,
    apkm: APKM | None,
    keypoints: pd.DataFrame | None,
    chosen: Sequence[tuple[str, str]],
    demos: int,
    hands: Mapping[str, str] | None,
) -> list[tuple[str, str, bytes]]:
    """(file name, caption, PNG) of every picture."""
    graph = constraint_graph_figure(model, hands=hands)
    pictures = [
        ("graph.png", "The constraint graph, by subtask and hand", png_bytes(graph)),
        (
            "matrix.png",
            "Every STTC as a relation matrix",
            png_bytes(relation_matrix_figure(model)),
        ),
    ]
    names = {"graph.png", "matrix.png", "timeline.png"}
    eps = model.parameters.epsilon
    for a1, a2 in chosen:
        pair = apkm.pair(a1, a2) if apkm is not None else None
        if pair is None:
            continue
        name, k = f"gmm_{safe_name(a1)}__{safe_name(a2)}.png", 1
        while name in names:  # two ids with the same safe name
            k += 1
            name = f"gmm_{safe_name(a1)}__{safe_name(a2)}_{k}.png"
        names.add(name)
        caption = f"The GMMs of ({a1}, {a2}), equality margin {eps:g} s"
        resolution = apkm.parameters.resolution if apkm is not None else 0.0
        pictures.append((name, caption, png_bytes(gmm_panel(pair, eps, resolution))))
    if keypoints is not None and demos > 0:
        shown = sorted(keypoints["demo_id"].unique())[:demos]
        caption = f"The first {len(shown)} demonstrations"
        pictures.append(("timeline.png", caption, png_bytes(timeline_figure(keypoints, shown))))
    return pictures
