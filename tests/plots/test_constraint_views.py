"""The constraint graph and the relation matrix of a task of 50 actions in 5 subtasks.

The task is made of intervals, its STTCs the Allen relations of every pair of them
(:func:`pipeline.model.relations.allen.classify`), so that the model is consistent; the
pictures are drawn with Agg and measured with its renderer.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import RendererAgg
from matplotlib.figure import Figure
from matplotlib.patches import FancyArrowPatch
from matplotlib.text import Text
from matplotlib.transforms import Bbox

from pipeline.model.apkm import DurationStats
from pipeline.model.constraints.task import STTC, TaskConstraints
from pipeline.model.relations.allen import classify, converse
from pipeline.plots.graph import constraint_graph_figure, display_edge, graph_layout
from pipeline.plots.matrix import relation_matrix_figure
from pipeline.stages.htmlreport import png_bytes

SUBTASKS = 5
PER_HAND = 5
NOUNS = ("cup", "bowl", "board", "knife", "lid", "jar", "tray", "box", "pan", "bag")
VERBS = ("approach", "lift", "hold", "turn", "place")
# (start, end) of a lane's j-th action, 30 s per subtask: the left hand's meet one
# another, the right hand's start, finish, overlap or fall within them.
LEFT = [(3.0 * j, 3.0 * j + 3) for j in range(PER_HAND)]
RIGHT = [(0.0, 2.0), (4.0, 6.0), (7.0, 9.0), (9.5, 12.5), (12.5, 14.0)]


def task(subtasks: int = SUBTASKS) -> TaskConstraints:
    intervals: dict[str, tuple[float, float, str, int]] = {}
    for k in range(subtasks):
        for j in range(PER_HAND):
            for hand, lane, noun in (
                ("left", LEFT, NOUNS[2 * k]),
                ("right", RIGHT, NOUNS[2 * k + 1]),
            ):
                s, e = lane[j]
                intervals[f"{VERBS[j]} {noun}"] = (30.0 * k + s, 30.0 * k + e, hand, k)
    actions = tuple(sorted(intervals))
    sttcs = tuple(
        STTC(
            a, classify(intervals[a][0], intervals[a][1], intervals[b][0], intervals[b][1]), b, 0.9
        )
        for a, b in itertools.combinations(actions, 2)
    )
    members = [tuple(sorted(a for a in actions if intervals[a][3] == k)) for k in range(subtasks)]
    order = sorted(range(subtasks), key=lambda k: members[k][0])  # sorted by first action
    return TaskConstraints(
        actions=actions,
        relations=(),
        sttcs=sttcs,
        dropped=(),
        subtasks=tuple(members[k] for k in order),
        subtask_precedences=tuple(
            (order.index(i), order.index(j)) for i, j in itertools.combinations(range(subtasks), 2)
        ),
        ssttcs=(),
        durations={
            a: DurationStats(10, e - s, 0.1, e - s, e - s, start=s, hands={hand: 10})
            for a, (s, e, hand, _) in intervals.items()
        },
    )


def start_of(model: TaskConstraints, action: str) -> float:
    start = model.durations[action].start
    assert start is not None
    return start


def in_time(model: TaskConstraints) -> tuple[int, ...]:
    """The subtask indices by the start of their first action."""
    first = [min(start_of(model, a) for a in s) for s in model.subtasks]
    return tuple(sorted(range(len(first)), key=lambda i: first[i]))


def drawn(figure: Figure) -> RendererAgg:
    """Draw ``figure`` with Agg at its size: the renderer measures what it drew."""
    width, height = figure.bbox.size
    renderer = RendererAgg(int(width), int(height), figure.dpi)  # type: ignore[no-untyped-call]
    figure.draw(renderer)
    return renderer


def overlapping(boxes: list[tuple[str, Bbox]]) -> list[tuple[str, str]]:
    return [
        (a, b)
        for (a, box_a), (b, box_b) in itertools.combinations(boxes, 2)
        if box_a.overlaps(box_b)
    ]


def texts_of(figure: Figure) -> list[Text]:
    """Every visible, non-empty text: the axes', the tick labels, the legends'."""
    found = [t for t in figure.findobj(Text) if t.get_visible() and t.get_text()]
    assert found
    return found


@pytest.fixture(scope="module")
def model() -> TaskConstraints:
    return task()


@pytest.fixture(scope="module")
def graph(model: TaskConstraints) -> tuple[Figure, RendererAgg]:
    """The graph of the 50 actions, drawn once for the module's tests."""
    figure = constraint_graph_figure(model)
    return figure, drawn(figure)


@pytest.fixture(scope="module")
def matrix(model: TaskConstraints) -> tuple[Figure, RendererAgg]:
    figure = relation_matrix_figure(model)
    return figure, drawn(figure)


def test_the_task_has_50_actions_in_5_subtasks(model: TaskConstraints) -> None:
    assert len(model.actions) == 50
    assert [len(s) for s in model.subtasks] == [10] * 5
    assert len(model.sttcs) == 50 * 49 // 2
    relations = {display_edge(c.a1, c.relation, c.a2)[1] for c in model.sttcs}
    assert relations == {"before", "meets", "overlaps", "starts", "during", "finishes"}


def test_both_pictures_of_50_actions_are_written(
    graph: tuple[Figure, RendererAgg], matrix: tuple[Figure, RendererAgg], tmp_path: Path
) -> None:
    for name, (figure, _) in (("graph.png", graph), ("matrix.png", matrix)):
        (tmp_path / name).write_bytes(png_bytes(figure))
        data = (tmp_path / name).read_bytes()
        assert data.startswith(b"\x89PNG")
        width, height = (int.from_bytes(data[k : k + 4], "big") for k in (16, 20))
        assert width >= 700, name
        assert height >= 700, name


def test_no_two_texts_of_the_graph_overlap_nor_a_label_an_action(
    graph: tuple[Figure, RendererAgg],
) -> None:
    figure, renderer = graph
    texts = texts_of(figure)
    extents = [(t.get_text(), t.get_window_extent(renderer)) for t in texts]
    assert overlapping(extents) == []
    # The relation labels sit beside the action boxes, not on them.
    (ax,) = figure.axes
    actions = [p.get_window_extent(renderer) for p in ax.patches if p.get_gid() == "action"]
    assert len(actions) == 50
    labels = [t.get_bbox_patch() for t in ax.texts if t.get_gid() == "relation"]
    assert len(labels) > 50
    for label in labels:
        assert label is not None
        box = label.get_window_extent(renderer)
        assert not any(box.overlaps(a) for a in actions)
    assert not any(a.overlaps(b) for a, b in itertools.combinations(actions, 2))


def test_no_two_texts_of_the_matrix_overlap_and_the_symbols_fit_their_cells(
    matrix: tuple[Figure, RendererAgg],
) -> None:
    figure, renderer = matrix
    extents = [(t.get_text(), t.get_window_extent(renderer)) for t in texts_of(figure)]
    assert len(extents) > 100  # the names of the rows and columns, the legend's
    assert overlapping(extents) == []
    (ax,) = figure.axes
    cell = ax.transData.transform((1, 1)) - ax.transData.transform((0, 0))
    symbols = [c for c in ax.collections if str(c.get_gid()).startswith("cells ")]
    for collection in symbols:
        (path,) = collection.get_paths()
        extent = path.transformed(collection.get_transform()).get_extents()
        assert extent.width < abs(cell[0]) * 0.8
        assert extent.height < abs(cell[1]) * 0.8


def test_the_graph_draws_each_subtask_in_its_box_with_a_row_per_hand(
    model: TaskConstraints,
) -> None:
    layout = graph_layout(model)
    hand = {a: next(iter(d.hands)) for a, d in model.durations.items()}
    for i, members in enumerate(model.subtasks):
        cluster = layout.clusters[i]
        for a in members:
            box = layout.nodes[a]
            assert cluster.left < box.left
            assert box.x + box.w / 2 < cluster.left + cluster.w
            assert cluster.bottom < box.bottom < box.top < cluster.top
        for lane in ("left", "right"):
            row = sorted((a for a in members if hand[a] == lane), key=lambda a: layout.nodes[a].x)
            assert len({layout.nodes[a].y for a in row}) == 1
            starts = [start_of(model, a) for a in row]
            assert starts == sorted(starts)  # time runs left to right
        lefts = {layout.nodes[a].y for a in members if hand[a] == "left"}
        rights = {layout.nodes[a].y for a in members if hand[a] == "right"}
        assert min(lefts) > max(rights)
    # top-down in the order of the precedences, the figure as large as the layout
    tops = [layout.clusters[i].top for i in layout.order]
    assert tops == sorted(tops, reverse=True)
    assert layout.order == in_time(model)


def test_the_graph_leaves_the_sttcs_between_subtasks_to_a_few_precedences(
    model: TaskConstraints, graph: tuple[Figure, RendererAgg]
) -> None:
    layout = graph_layout(model)
    order = in_time(model)
    assert layout.precedences == tuple(sorted(itertools.pairwise(order)))  # the rest implied
    subtask = {a: i for i, s in enumerate(model.subtasks) for a in s}
    assert all(subtask[u] == subtask[v] for u, _, v, _ in layout.edges)
    tying = [e for e in layout.edges if e[1] != "before"]
    within = [
        c
        for c in model.sttcs
        if subtask[c.a1] == subtask[c.a2] and c.relation not in {"before", "after"}
    ]
    assert len(tying) == len(within)  # every tying STTC is drawn
    (ax,) = graph[0].axes
    arrows = [p for p in ax.patches if isinstance(p, FancyArrowPatch)]
    assert sum(p.get_gid() == "precedence" for p in arrows) == 4
    assert sum(p.get_gid() == "sttc" for p in arrows) == len(layout.edges)
    assert sorted(t.get_text() for t in ax.texts if t.get_gid() == "relation") == sorted(
        r for _, r, _, _ in tying
    )


def test_the_graph_grows_with_the_task(graph: tuple[Figure, RendererAgg]) -> None:
    small, large = constraint_graph_figure(task(1)), graph[0]
    (w1, h1), (w2, h2) = small.get_size_inches(), large.get_size_inches()
    assert h2 > 3 * h1
    assert w2 >= w1
    assert w2 < 14  # stacked: as wide as a subtask, readable on a page


def test_a_before_that_a_chain_implies_is_not_drawn() -> None:
    # a meets b meets c; d and g within b, d before g
    sttcs = (
        STTC("a", "meets", "b", 0.9),
        STTC("b", "meets", "c", 0.9),
        STTC("b", "contains", "d", 0.9),
        STTC("g", "during", "b", 0.9),
        STTC("a", "before", "c", 0.9),  # a meets b meets c
        STTC("d", "after", "a", 0.9),  # a meets b, which starts before d
        STTC("c", "after", "d", 0.9),  # d ends before b, which meets c
        STTC("a", "before", "g", 0.9),
        STTC("g", "before", "c", 0.9),
        STTC("d", "before", "g", 0.9),  # nothing else orders the two
    )
    chain = TaskConstraints(
        actions=("a", "b", "c", "d", "g"),
        relations=(),
        sttcs=sttcs,
        dropped=(),
        subtasks=(("a", "b", "c", "d", "g"),),
        subtask_precedences=(),
        ssttcs=(),
    )
    drawn_edges = {(u, r, v) for u, r, v, _ in graph_layout(chain).edges}
    assert drawn_edges == {
        ("a", "meets", "b"),
        ("b", "meets", "c"),
        ("d", "during", "b"),
        ("g", "during", "b"),
        ("d", "before", "g"),
    }
    (ax,) = constraint_graph_figure(chain).axes
    dashed = [p for p in ax.patches if p.get_gid() == "sttc" and p.get_linestyle() == "--"]
    assert len(dashed) == 1


def test_the_matrix_holds_every_sttc_both_ways(
    model: TaskConstraints, matrix: tuple[Figure, RendererAgg]
) -> None:
    (ax,) = matrix[0].axes
    rows = [t.get_text() for t in ax.get_yticklabels()]
    columns = [t.get_text() for t in ax.get_xticklabels()]
    assert rows == columns
    assert sorted(rows) == sorted(model.actions)
    # One collection of symbols per relation, placed at the centres of its cells.
    at: dict[tuple[str, str], str] = {}
    for collection in ax.collections:
        gid = collection.get_gid() or ""
        if gid.startswith("cells "):
            for x, y in np.asarray(collection.get_offsets()):
                at[rows[int(y)], columns[int(x)]] = gid.removeprefix("cells ")
    assert len(at) == 2 * len(model.sttcs)
    for c in model.sttcs:
        assert at[c.a1, c.a2] == c.relation
        assert at[c.a2, c.a1] == converse(c.relation)
    assert set(at.values()) == {r for c in model.sttcs for r in (c.relation, converse(c.relation))}
    assert len(set(at.values())) == 12  # all but equals
    # grouped by subtask, the subtasks in time, the actions of each by start
    subtask = {a: i for i, s in enumerate(model.subtasks) for a in s}
    order = in_time(model)
    assert [subtask[a] for a in rows] == [i for i in order for _ in model.subtasks[i]]
    for i in order:
        starts = [start_of(model, a) for a in rows if subtask[a] == i]
        assert starts == sorted(starts)
