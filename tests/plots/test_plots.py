"""Figures: the GMM pictures shade exactly the fuzzy degrees; the constraint graph.

The shaded areas are measured on the drawn polygons (shoelace formula) and compared
with degrees computed here from scipy's normal CDF, independently of
:mod:`pipeline.model.relations.fuzzy`.
"""

from __future__ import annotations

import io
from dataclasses import replace

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.patches import FancyArrowPatch, Rectangle
from numpy.typing import NDArray
from scipy.stats import truncnorm

from pipeline.model.apkm import DurationStats, PairModel
from pipeline.model.constraints.task import STTC, TaskConstraints
from pipeline.model.mixture import Mixture
from pipeline.model.relations.allen import KEYPOINTS
from pipeline.model.relations.fuzzy import point_degrees
from pipeline.plots.gmm import COLOURS, gmm_figure, gmm_panel
from pipeline.plots.graph import constraint_graph_figure, display_edge, graph_layout

EPS = 0.1

MIXTURES = {
    # one component inside the margin: its whole weight is "equals", stacked on f_ne
    "three modes": Mixture(
        np.array([0.3, 0.5, 0.2]), np.array([-0.4, 0.02, 0.6]), np.array([0.15, 0.05, 0.2]), 90
    ),
    # a narrow component at the floor std, with tails inside the margin
    "narrow": Mixture(np.array([1.0]), np.array([-0.12]), np.array([0.0136]), 30),
    "far after": Mixture(np.array([0.6, 0.4]), np.array([3.0, 5.0]), np.array([0.3, 1.0]), 40),
    "only equals": Mixture(np.array([1.0]), np.array([0.0]), np.array([0.03]), 12),
}


def reference_degrees(m: Mixture, eps: float, support: tuple[float, float]) -> dict[str, float]:
    """Each component's mass, cut to ``support``, below -eps and above eps (scipy)."""
    before = after = 0.0
    for w, mu, sd in zip(m.weights, m.means, m.stds, strict=True):
        a, b = ((x - mu) / sd for x in support)
        before += w * truncnorm.cdf(-eps, a, b, loc=mu, scale=sd)
        after += w * truncnorm.sf(eps, a, b, loc=mu, scale=sd)
    return {"before": before, "equals": 1.0 - before - after, "after": after}


def pair_of(m: Mixture, seed: int = 0) -> PairModel:
    rng = np.random.default_rng(seed)
    component = rng.choice(len(m.weights), size=m.n, p=m.weights)
    samples: NDArray[np.float64] = rng.normal(m.means[component], m.stds[component])
    return PairModel.of(
        "hold cup", "pour milk", dict.fromkeys(KEYPOINTS, samples), dict.fromkeys(KEYPOINTS, m)
    )


def polygon_area(vertices: NDArray[np.float64]) -> float:
    x, y = vertices[:, 0], vertices[:, 1]
    return float(abs(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1))) / 2)


def shaded_areas(ax: Axes) -> dict[str, float]:
    areas: dict[str, float] = dict.fromkeys(COLOURS, 0.0)
    for collection in ax.collections:
        gid = collection.get_gid()
        if isinstance(collection, PolyCollection) and gid in areas:
            for path in collection.get_paths():
                areas[gid] += polygon_area(np.asarray(path.vertices, dtype=np.float64))
    return areas


def range_of(pair: PairModel) -> tuple[float, float]:
    """The observed range of the samples (the same for every keypoint here)."""
    return float(pair.samples["ss"].min()), float(pair.samples["ss"].max())


def one_axes(figure: Figure) -> Axes:
    (ax,) = figure.axes
    return ax


@pytest.mark.parametrize("name", MIXTURES)
def test_shaded_areas_are_the_fuzzy_degrees(name: str) -> None:
    m = MIXTURES[name]
    pair = pair_of(m)
    ax = one_axes(gmm_figure(pair, "ee", EPS))
    areas = shaded_areas(ax)
    support = (float(pair.samples["ee"].min()), float(pair.samples["ee"].max()))
    expected = reference_degrees(m, EPS, support)
    for relation in COLOURS:
        assert areas[relation] == pytest.approx(expected[relation], abs=1e-3), relation
    assert sum(areas.values()) == pytest.approx(1.0, abs=1e-3)
    computed = point_degrees(m, EPS, support)
    assert computed == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize("name", MIXTURES)
def test_gmm_figure_has_histogram_black_density_margin_lines_and_degrees(name: str) -> None:
    m = MIXTURES[name]
    pair = pair_of(m)
    ax = one_axes(gmm_figure(pair, "ss", EPS, ax_title="my title"))
    assert ax.get_title() == "my title"
    assert any(isinstance(p, Rectangle) for p in ax.patches)  # the histogram's bars
    (curve,) = [line for line in ax.lines if line.get_color() == "black"]
    x, y = (np.asarray(v, dtype=np.float64) for v in curve.get_data())
    assert float(np.sum((y[1:] + y[:-1]) / 2 * np.diff(x))) == pytest.approx(1.0, abs=1e-3)
    dashed = sorted(
        float(np.asarray(line.get_xdata(), dtype=np.float64)[0])
        for line in ax.lines
        if line.get_linestyle() == "--"
    )
    assert dashed == [-EPS, EPS]
    legend = ax.get_legend()
    assert legend is not None
    texts = [t.get_text() for t in legend.get_texts()]
    expected = reference_degrees(m, EPS, range_of(pair))
    for relation in COLOURS:
        assert f"{relation} {expected[relation]:.3f}" in texts
    assert f"samples (n={m.n})" in texts
    assert "mixture density f (cut)" in texts
    # The density is cut at the observed range: nothing beyond it.
    lo, hi = range_of(pair)
    assert np.all(y[(x < lo) | (x > hi)] == 0.0)


def test_the_shading_follows_the_equality_margin() -> None:
    m = MIXTURES["three modes"]
    wide = shaded_areas(one_axes(gmm_figure(pair_of(m), "ss", 0.5)))
    assert wide == pytest.approx(reference_degrees(m, 0.5, range_of(pair_of(m))), abs=1e-3)
    assert wide["equals"] > shaded_areas(one_axes(gmm_figure(pair_of(m), "ss", EPS)))["equals"]


def test_gmm_panel_draws_the_four_keypoint_sets() -> None:
    m = MIXTURES["three modes"]
    figure = gmm_panel(pair_of(m), EPS)
    assert len(figure.axes) == 4
    for ax, key in zip(figure.axes, KEYPOINTS, strict=True):
        assert ax.get_title().startswith(f"{key}: ")
        expected = reference_degrees(m, EPS, range_of(pair_of(m)))
        assert shaded_areas(ax) == pytest.approx(expected, abs=1e-3)
    suptitle = figure.get_suptitle()
    assert "hold cup" in suptitle
    assert "pour milk" in suptitle


def graph_model() -> TaskConstraints:
    sttcs = (
        STTC("hold cup", "contains", "pour milk", 0.95),
        STTC("approach cup", "meets", "hold cup", 0.9),
        STTC("approach milk", "meets", "pour milk", 0.85),
        STTC("approach cup", "overlaps", "approach milk", 0.7),
        STTC("place cup", "met_by", "hold cup", 0.8),
        STTC("place cup", "before", "retreat", 0.8),
        STTC("pour milk", "before", "retreat", 0.6),
    )
    members = ("approach cup", "approach milk", "hold cup", "place cup", "pour milk")
    return TaskConstraints(
        actions=(*members, "retreat"),
        relations=(),
        sttcs=sttcs,
        dropped=(),
        subtasks=(members, ("retreat",)),
        subtask_precedences=((0, 1),),
        ssttcs=(),
    )


def test_graph_draws_every_action_and_labels_every_tying_sttc_with_a_base_relation() -> None:
    model = graph_model()
    figure = constraint_graph_figure(model)
    (ax,) = figure.axes
    boxes = [p for p in ax.patches if p.get_gid() == "action"]
    assert len(boxes) == len(model.actions)
    colours = np.asarray([p.get_facecolor() for p in boxes], dtype=np.float64)
    assert len(np.unique(colours, axis=0)) == 2  # one colour per subtask
    labels = sorted(t.get_text() for t in ax.texts if t.get_gid() == "relation")
    assert labels == sorted(
        display_edge(c.a1, c.relation, c.a2)[1] for c in model.sttcs if c.relation != "before"
    )
    assert labels.count("during") == 1  # hold cup contains pour milk, turned round
    texts = [t.get_text() for t in ax.texts]
    for action in model.actions:
        assert action in texts
    assert "S2  (1 action, after S1)" in texts


def test_graph_leaves_the_befores_between_subtasks_to_the_precedence() -> None:
    (ax,) = constraint_graph_figure(graph_model()).axes
    arrows = [p for p in ax.patches if isinstance(p, FancyArrowPatch)]
    assert sorted(str(p.get_gid()) for p in arrows) == ["precedence"] + ["sttc"] * 5
    assert all(p.get_linestyle() == "-" for p in arrows if p.get_gid() == "sttc")


def test_without_hands_actions_done_together_go_in_different_rows() -> None:
    layout = graph_layout(graph_model())  # a model without durations: no hands known
    lanes = layout.lanes
    assert set(lanes.values()) == {"lane 1", "lane 2"}
    for c in graph_model().sttcs:
        if c.relation in {"contains", "overlaps"}:
            assert lanes[c.a1] != lanes[c.a2]
            assert layout.nodes[c.a1].y != layout.nodes[c.a2].y
    assert lanes["approach cup"] == lanes["hold cup"] == "lane 1"  # one after the other
    given = graph_layout(graph_model(), hands=dict.fromkeys(graph_model().actions, "left"))
    assert set(given.lanes.values()) == {"left"}
    # Seen as often on either hand (people swapped hands): no hand is known either.
    swapped = DurationStats(2, 1.0, 0.1, 0.9, 1.1, hands={"left": 1, "right": 1})
    model = replace(graph_model(), durations=dict.fromkeys(graph_model().actions, swapped))
    assert graph_layout(model).lanes == lanes
    mostly = DurationStats(3, 1.0, 0.1, 0.9, 1.1, hands={"left": 1, "right": 2})
    model = replace(graph_model(), durations=dict.fromkeys(graph_model().actions, mostly))
    assert set(graph_layout(model).lanes.values()) == {"right"}


def test_graph_layout_is_deterministic_and_ordered_by_precedence() -> None:
    model = graph_model()
    first, second = graph_layout(model), graph_layout(model)
    assert first == second
    assert all(first.nodes[a].y > first.nodes["retreat"].y for a in model.subtasks[0])
    assert first.precedences == ((0, 1),)

    def png() -> bytes:
        buffer = io.BytesIO()
        constraint_graph_figure(model).savefig(buffer, format="png", metadata={"Software": None})
        return buffer.getvalue()

    assert png() == png()


def test_graph_of_an_empty_model_is_a_figure() -> None:
    empty = TaskConstraints((), (), (), (), (), (), ())
    (ax,) = constraint_graph_figure(empty).axes
    assert [t.get_text() for t in ax.texts][-1] == "no actions"
