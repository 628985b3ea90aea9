"""The learned constraint graph, laid out by subtask so that it reads at 50 actions.

Each STTC is drawn as an arrow ``u -> v`` read "u <relation> v" with one of the seven
base relations (before, meets, overlaps, starts, during, finishes, equals): an inverse
relation is drawn as its converse on the turned pair, so that "b after a" appears as
``a -> b`` labelled before.

**Layout** (deterministic; sizes in inches, one data unit is one inch of the figure):

* Every subtask is a box of its own, the boxes stacked top-down in a topological order
  of the subtask precedences (ties by index). Inside a box, the actions of each hand
  sit in a row of their own (the lane; the hands given, else the hand seen doing the
  action most), in the order of their mean starts: an action is never left of one
  that starts before it, so time runs left to right across the lanes.
* Actions are boxes sized to their names, so names cannot overlap; the relation labels
  of the arrows are placed along their arrows where they hit no name and no other
  label.
* Within a subtask, the arrows that tie it (every relation but before) are solid and
  labelled; before-arrows are dashed and unlabelled, and left out where a chain of the
  subtask's other arrows already puts the one end before the other start.
* Between subtasks, every STTC orders the two apart (else they would be one subtask):
  they are left to the precedences, thick arrows down the left margin, implied ones
  (S1 before S3 when S1 before S2 before S3) left out. :mod:`pipeline.plots.matrix`
  shows every STTC.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from typing import Final

import matplotlib as mpl

mpl.use("Agg")  # files only: no display is needed or wanted

import networkx as nx
from matplotlib.axes import Axes
from matplotlib.colors import to_hex, to_rgb
from matplotlib.figure import Figure
from matplotlib.font_manager import FontProperties
from matplotlib.lines import Line2D
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch
from matplotlib.path import Path
from matplotlib.textpath import TextToPath

from pipeline.model.constraints.task import TaskConstraints
from pipeline.model.relations.allen import Relation, converse, point_conditions

__all__ = [
    "BASE",
    "RELATION_COLOURS",
    "Box",
    "GraphLayout",
    "constraint_graph_figure",
    "display_edge",
    "graph_layout",
    "lanes_of",
    "palette",
    "place_labels",
    "stack_order",
    "start_key",
    "subtasks_of",
    "text_width",
]

BASE: Final[frozenset[Relation]] = frozenset(
    {"before", "meets", "overlaps", "starts", "during", "finishes", "equals"}
)
# Converse pairs share a hue, the base relation darker; the ordering ones stay pale:
# they are most of the STTCs and tie nothing.
RELATION_COLOURS: Final[dict[Relation, str]] = {
    "before": "#dce6f2", "after": "#f2e6d8",
    "meets": "#74c476", "met_by": "#c7e9c0",
    "overlaps": "#fd8d3c", "overlapped_by": "#fdd0a2",
    "starts": "#9e9ac8", "started_by": "#dadaeb",
    "during": "#fb6a4a", "contains": "#fcbba1",
    "finishes": "#e6c229", "finished_by": "#f7e9a8",
    "equals": "#b0b0b0",
}  # fmt: skip

NAME_PT: Final = 8.0  # font size of action names
LABEL_PT: Final = 7.0  # of relation labels
_NODE_H: Final = 0.3
_NODE_PAD: Final = 0.1  # either side of a name inside its box
_SLOT_GAP: Final = 0.7  # between neighbours of a lane: room for a relation label
_LANE_GAP: Final = 0.8  # between lane centres: room for labels of arrows across
_PAD: Final = 0.15  # inside a subtask box
_TITLE_H: Final = 0.3  # the subtask's name at the top of its box
_STACK_GAP: Final = 0.45  # between subtask boxes
_TRACK: Final = 0.18  # between the precedence arrows in the left margin
_BOW: Final = 0.2  # how far an arrow to a lane's next but one bends out of the lane
_BOW_STEP: Final = 0.08  # and further for each action it passes
_HEAD_H: Final = 0.35  # the figure's title
_LEGEND_LINE: Final = 0.2
_TITLE_PT: Final = NAME_PT + 1  # a subtask's name, in bold
_BOLD: Final = 1.12  # how much wider bold text is than text_width's regular
_MAX_SIDE: Final = 100.0  # inches; beyond that (hundreds of actions) the figure shrinks
_LANE_ORDER: Final = ("left", "right")
_LANE: Final = "lane"  # the rows of actions no hand is known of
_APART: Final[frozenset[Relation]] = frozenset({"before", "after", "meets", "met_by"})
# How a displayed edge u -r-> v orders the two starts: +1 u starts first, -1 v does.
_STARTS_FIRST: Final[dict[Relation, int]] = {
    "before": 1, "meets": 1, "overlaps": 1, "during": -1, "finishes": -1,
}  # fmt: skip
_GAP: Final = 0.03  # between an arrow's ends and the boxes it joins
_TEXT: Final = TextToPath()
_MEASURED_SLACK: Final = 1.06  # Agg's hinted text is a few % wider than its outline


@dataclass(frozen=True, slots=True)
class Box:
    """An axis-aligned rectangle: centre ``(x, y)``, width and height (inches)."""

    x: float
    y: float
    w: float
    h: float

    @property
    def left(self) -> float:
        """The left edge."""
        return self.x - self.w / 2

    @property
    def top(self) -> float:
        """The top edge."""
        return self.y + self.h / 2

    @property
    def bottom(self) -> float:
        """The bottom edge."""
        return self.y - self.h / 2

    def overlaps(self, other: Box) -> bool:
        """Whether the two share more than an edge.

        >>> Box(0, 0, 2, 2).overlaps(Box(1.4, 0, 1, 1))
        True
        >>> Box(0, 0, 2, 2).overlaps(Box(2, 0, 2, 2))
        False
        """
        return (
            abs(self.x - other.x) * 2 < self.w + other.w
            and abs(self.y - other.y) * 2 < self.h + other.h
        )


@dataclass(frozen=True, slots=True)
class _Edge:
    """An arrow between two actions of one subtask: ``u relation v``, bent by ``rad``."""

    u: str
    relation: Relation
    v: str
    rad: float = 0.0


@dataclass(frozen=True, slots=True)
class GraphLayout:
    """Where everything of the constraint graph goes (inches, y upwards).

    Attributes:
        nodes: action -> its box.
        subtasks: The subtasks as drawn (the model's, then a singleton for each action
            in none), by index.
        clusters: index -> the box of that subtask.
        titles: index -> the name of that subtask, its size and the subtasks before it.
        order: The subtask indices top-down.
        lanes: action -> its hand (its row in the subtask's box).
        edges: The arrows within subtasks, ``(u, relation, v, rad)`` with a base relation.
        precedences: The precedences drawn, ``(i, j)``: implied ones left out.
        tracks: precedence -> its distance from the boxes' left edge in the margin.
        width, height: The figure's size.
    """

    nodes: Mapping[str, Box]
    subtasks: tuple[tuple[str, ...], ...]
    clusters: Mapping[int, Box]
    titles: Mapping[int, str]
    order: tuple[int, ...]
    lanes: Mapping[str, str]
    edges: tuple[tuple[str, Relation, str, float], ...]
    precedences: tuple[tuple[int, int], ...]
    tracks: Mapping[tuple[int, int], float]
    width: float
    height: float


def display_edge(a1: str, relation: Relation, a2: str) -> tuple[str, Relation, str]:
    """Return the STTC as ``(u, r, v)`` with ``r`` a base relation.

    >>> display_edge("b", "after", "a"), display_edge("a", "during", "b")
    (('a', 'before', 'b'), ('a', 'during', 'b'))
    """
    return (a1, relation, a2) if relation in BASE else (a2, converse(relation), a1)


@cache
def text_width(text: str, points: float) -> float:
    """The width in inches of ``text`` at ``points``, as Agg draws it (about).

    >>> round(text_width("hold cup", 8.0), 2)
    0.51
    """
    width, _, _ = _TEXT.get_text_width_height_descent(
        text, FontProperties(size=points), ismath=False
    )
    return width / 72 * _MEASURED_SLACK


def subtasks_of(model: TaskConstraints) -> tuple[tuple[str, ...], ...]:
    """The model's subtasks, plus one of its own for any action in none.

    An action a (hand-edited) file lists twice is drawn once, where it comes first.

    >>> from pipeline.model.constraints.task import TaskConstraints
    >>> subtasks_of(
    ...     TaskConstraints(("a", "b", "c"), (), (), (), (("a", "b", "a"), ("b",)), (), ())
    ... )
    (('a', 'b'), (), ('c',))
    """
    seen: set[str] = set()
    subtasks = []
    for members in model.subtasks:
        subtasks.append(tuple(a for a in dict.fromkeys(members) if a not in seen))
        seen.update(members)
    return (*subtasks, *((a,) for a in model.actions if a not in seen))


def stack_order(model: TaskConstraints) -> tuple[int, ...]:
    """The subtask indices in a topological order of the precedences, ties by index.

    Precedences that form a cycle (none in a model inference wrote) are kept together.
    """
    subtasks = subtasks_of(model)
    order: nx.DiGraph[int] = nx.DiGraph()
    order.add_nodes_from(range(len(subtasks)))
    order.add_edges_from((i, j) for i, j in model.subtask_precedences if i != j)
    condensed = nx.condensation(order)
    first = {scc: min(condensed.nodes[scc]["members"]) for scc in condensed}
    return tuple(
        i
        for scc in nx.lexicographical_topological_sort(condensed, key=lambda s: first[s])
        for i in sorted(condensed.nodes[scc]["members"])
    )


def lanes_of(model: TaskConstraints, hands: Mapping[str, str] | None = None) -> dict[str, str]:
    """Each action's row: its hand as given, else the hand seen doing it most.

    Actions no hand is known of (models fitted before hands were recorded, or seen as
    often on either hand, where people swapped hands) take rows ``lane 1``, ``lane 2``,
    ...: the first, in order of start, that holds no action it overlaps in time, so
    that two actions done together are never in one row.
    """
    lanes: dict[str, str] = {}
    unknown = []
    for a in model.actions:
        seen = model.durations[a].hands if a in model.durations else {}
        most = sorted(seen, key=lambda h: (-seen[h], h))
        if hands is not None and a in hands:
            lanes[a] = hands[a]
        elif most and (len(most) == 1 or seen[most[0]] > seen[most[1]]):
            lanes[a] = most[0]
        else:
            unknown.append(a)
    together = {frozenset((c.a1, c.a2)) for c in model.sttcs if c.relation not in _APART}
    key = start_key(model)
    rows: list[list[str]] = []
    for a in sorted(unknown, key=lambda a: key[a]):
        free = (k for k, row in enumerate(rows) if all({a, b} not in together for b in row))
        k = next(free, len(rows))
        if k == len(rows):
            rows.append([])
        rows[k].append(a)
        lanes[a] = f"{_LANE} {k + 1}"
    return lanes


def _lane_rank(lane: str) -> tuple[int, int, str]:
    """Left, right, other hands by name, then the rows of unknown hands by number."""
    if lane in _LANE_ORDER:
        return (_LANE_ORDER.index(lane), 0, lane)
    number = lane.removeprefix(f"{_LANE} ")
    if lane.startswith(f"{_LANE} ") and number.isdigit():
        return (len(_LANE_ORDER) + 1, int(number), lane)
    return (len(_LANE_ORDER), 0, lane)


def _earliness(model: TaskConstraints) -> dict[str, int]:
    """Score each action by how many STTCs put its start before another's."""
    earliness = dict.fromkeys(model.actions, 0)
    for c in model.sttcs:
        u, r, v = display_edge(c.a1, c.relation, c.a2)
        sign = _STARTS_FIRST.get(r, 0)
        earliness[u] = earliness.get(u, 0) + sign
        earliness[v] = earliness.get(v, 0) - sign
    return earliness


def start_key(model: TaskConstraints) -> dict[str, tuple[bool, float, int, str]]:
    """A sort key of the actions by mean start (where known), then by the STTCs."""
    earliness = _earliness(model)
    keys = {}
    for a in model.actions:
        start = model.durations[a].start if a in model.durations else None
        keys[a] = (start is None, start or 0.0, -earliness.get(a, 0), a)
    return keys


_Point = tuple[str, str]  # (action, "s" or "e")


def _point_edges(u: str, relation: Relation, v: str) -> list[tuple[_Point, _Point]]:
    """The order the relation puts on the start and end points: (earlier, later) pairs."""
    edges: list[tuple[_Point, _Point]] = []
    for keypoints, point in point_conditions(relation).items():
        p, q = (u, keypoints[0]), (v, keypoints[1])
        if point in {"before", "equals"}:
            edges.append((p, q))
        if point in {"after", "equals"}:
            edges.append((q, p))
    return edges


def _needed_befores(
    members: Sequence[str], within: Sequence[tuple[str, Relation, str]]
) -> set[tuple[str, str]]:
    """The before-arrows ``(u, v)`` that no chain of the others implies.

    One at a time (an order with equal points may have cycles, where dropping two that
    imply each other would lose the order), on the points of the subtask's STTCs.
    """
    points: nx.DiGraph[_Point] = nx.DiGraph()
    points.add_edges_from(((a, "s"), (a, "e")) for a in members)
    own: dict[tuple[str, str], list[tuple[_Point, _Point]]] = {}
    for u, r, v in within:
        own[u, v] = _point_edges(u, r, v)
        points.add_edges_from(own[u, v])
    needed = set()
    for u, r, v in within:
        if r != "before":
            continue
        points.remove_edges_from(own[u, v])
        if not nx.has_path(points, (u, "e"), (v, "s")):
            points.add_edges_from(own[u, v])
            needed.add((u, v))
    return needed


def _cluster_edges(
    model: TaskConstraints, members: Sequence[str]
) -> list[tuple[str, Relation, str]]:
    inside = set(members)
    within = [
        display_edge(c.a1, c.relation, c.a2)
        for c in model.sttcs
        if c.a1 in inside and c.a2 in inside
    ]
    needed = _needed_befores(members, within)
    return [(u, r, v) for u, r, v in within if r != "before" or (u, v) in needed]


def _bend(u: Box, v: Box, slots: int, up: bool) -> float:
    """The arc3 ``rad`` that bends an arrow along a lane past ``slots - 1`` actions.

    Matplotlib puts the control point at ``rad * (dy, -dx)`` from the chord's middle;
    the curve's middle is half-way there.
    """
    depth = 2 * (_BOW + _BOW_STEP * (slots - 2))
    dx = v.x - u.x
    return (-depth if up else depth) / dx


@dataclass(frozen=True, slots=True)
class _Cluster:
    nodes: dict[str, Box]  # relative to the box's top-left corner
    edges: list[_Edge]
    width: float
    height: float
    lane_y: dict[str, float]


def _cluster(
    members: Sequence[str],
    edges: Sequence[tuple[str, Relation, str]],
    lanes: Mapping[str, str],
    key: Mapping[str, tuple[bool, float, int, str]],
    title: str,
) -> _Cluster:
    """Lay out one subtask: a row per hand, its actions by start, nothing left of earlier."""
    width = _PAD * 2 + _BOLD * text_width(title, _TITLE_PT)
    if not members:
        return _Cluster({}, [], width, _TITLE_H + _PAD, {})
    rows = sorted({lanes[a] for a in members}, key=_lane_rank)
    ordered = sorted(members, key=lambda a: key[a])
    label_w = max(text_width(r, NAME_PT) for r in rows) + _PAD
    cursor = dict.fromkeys(rows, _PAD + label_w)
    left: dict[str, float] = {}
    slot: dict[str, int] = {}
    count = dict.fromkeys(rows, 0)
    last = 0.0
    for a in ordered:
        lane = lanes[a]
        left[a] = last = max(last, cursor[lane])
        cursor[lane] = left[a] + text_width(a, NAME_PT) + 2 * _NODE_PAD + _SLOT_GAP
        slot[a], count[lane] = count[lane], count[lane] + 1
    # Arrows along a lane that pass other actions bend out of it: the top lane's up,
    # the others' down; the box makes room for the deepest bend.
    bends: dict[tuple[str, str], tuple[int, bool]] = {}
    deepest = {True: 0.0, False: 0.0}  # up, down
    for u, _, v in edges:
        span = abs(slot[u] - slot[v])
        if lanes[u] == lanes[v] and span > 1:
            up = lanes[u] == rows[0]
            bends[u, v] = (span, up)
            deepest[up] = max(deepest[up], _BOW + _BOW_STEP * (span - 2))
    top_lane = -(_TITLE_H + deepest[True] + _NODE_H / 2 + (_PAD if deepest[True] else 0.0))
    lane_y = {lane: top_lane - k * _LANE_GAP for k, lane in enumerate(rows)}
    nodes = {
        a: Box(left[a] + w / 2, lane_y[lanes[a]], w, _NODE_H)
        for a in ordered
        for w in [text_width(a, NAME_PT) + 2 * _NODE_PAD]
    }
    placed = [
        _Edge(u, r, v, _bend(nodes[u], nodes[v], *bends[u, v]) if (u, v) in bends else 0.0)
        for u, r, v in edges
    ]
    width = max(width, max(cursor.values()) - _SLOT_GAP + _PAD)
    bottom = lane_y[rows[-1]] - _NODE_H / 2 - deepest[False] - _PAD
    bottom -= _PAD if deepest[False] else 0.0
    return _Cluster(nodes, placed, width, -bottom, lane_y)


def _reduced(
    order: Sequence[int], precedences: Sequence[tuple[int, int]]
) -> list[tuple[int, int]]:
    """The precedences no chain of others implies (all of them if they form a cycle)."""
    graph: nx.DiGraph[int] = nx.DiGraph()
    graph.add_nodes_from(order)
    graph.add_edges_from((i, j) for i, j in precedences if i != j)
    if not nx.is_directed_acyclic_graph(graph):
        return sorted(graph.edges)
    return sorted(nx.transitive_reduction(graph).edges)


def _tracks(
    order: Sequence[int], arrows: Sequence[tuple[int, int]]
) -> dict[tuple[int, int], float]:
    """Each precedence arrow's distance left of the boxes.

    Arrows that share rows of the stack take different tracks, the shortest nearest
    (first fit).
    """
    row = {i: k for k, i in enumerate(order)}
    spans = sorted(arrows, key=lambda e: (abs(row[e[1]] - row[e[0]]), row[e[0]], row[e[1]]))
    taken: list[list[tuple[int, int]]] = []
    tracks = {}
    for i, j in spans:
        lo, hi = sorted((row[i], row[j]))
        k = next(
            (k for k, used in enumerate(taken) if all(hi < a or lo > b for a, b in used)),
            len(taken),
        )
        if k == len(taken):
            taken.append([])
        taken[k].append((lo, hi))
        tracks[i, j] = _TRACK * (k + 1)
    return tracks


def graph_layout(model: TaskConstraints, hands: Mapping[str, str] | None = None) -> GraphLayout:
    """Lay out the constraint graph (see the module docstring)."""
    subtasks = subtasks_of(model)
    order = stack_order(model)
    lanes = lanes_of(model, hands)
    key = start_key(model)
    arrows = _reduced(order, model.subtask_precedences)
    tracks = _tracks(order, arrows)
    margin = max(tracks.values(), default=0.0) + _PAD
    nodes: dict[str, Box] = {}
    clusters: dict[int, Box] = {}
    titles: dict[int, str] = {}
    edges: list[tuple[str, Relation, str, float]] = []
    top = -_HEAD_H
    width = 0.0
    for i in order:
        after = [f"S{p + 1}" for p, q in arrows if q == i]
        titles[i] = f"S{i + 1}  ({_count(len(subtasks[i]), 'action')}" + (
            f", after {' and '.join(after)})" if after else ")"
        )
        edges_i = _cluster_edges(model, subtasks[i])
        cluster = _cluster(subtasks[i], edges_i, lanes, key, titles[i])
        clusters[i] = Box(
            margin + cluster.width / 2, top - cluster.height / 2, cluster.width, cluster.height
        )
        for a, b in cluster.nodes.items():
            nodes[a] = Box(margin + b.x, top + b.y, b.w, b.h)
        edges += [(e.u, e.relation, e.v, e.rad) for e in cluster.edges]
        top -= cluster.height + _STACK_GAP
        width = max(width, margin + cluster.width + _PAD)
    legend = _LEGEND_LINE * len(_legend_entries()) + _PAD
    height = -top - _STACK_GAP + _PAD + legend
    # Shift up so that y runs from 0 (bottom) to height (top).
    shifted = {a: Box(b.x, b.y + height, b.w, b.h) for a, b in nodes.items()}
    boxes = {i: Box(b.x, b.y + height, b.w, b.h) for i, b in clusters.items()}
    return GraphLayout(
        nodes=shifted,
        subtasks=subtasks,
        clusters=boxes,
        titles=titles,
        order=order,
        lanes=lanes,
        edges=tuple(edges),
        precedences=tuple(arrows),
        tracks=tracks,
        width=max(width, 6.0),
        height=height,
    )


def _count(n: int, noun: str) -> str:
    """``n noun`` or ``n nouns``.

    >>> _count(1, "subtask"), _count(3, "subtask")
    ('1 subtask', '3 subtasks')
    """
    return f"{n} {noun}{'' if n == 1 else 's'}"


def palette(n: int) -> list[str]:
    """The colours of ``n`` subtasks, by index (matplotlib's tab10, repeated)."""
    colours = [to_hex(c) for c in mpl.colormaps["tab10"].colors]  # type: ignore[attr-defined]
    return [colours[i % len(colours)] for i in range(n)]


def _tint(colour: str, share: float) -> str:
    """``colour`` mixed with white, ``share`` of it kept."""
    r, g, b = (1 - share * (1 - c) for c in to_rgb(colour))
    return to_hex((r, g, b))


def _control(p0: Box, p2: Box, rad: float) -> tuple[float, float]:
    """The control point of matplotlib's arc3 curve between the two centres."""
    return (p0.x + p2.x) / 2 + rad * (p2.y - p0.y), (p0.y + p2.y) / 2 - rad * (p2.x - p0.x)


def _bezier(p0: Box, p2: Box, rad: float, t: float) -> tuple[float, float]:
    """The point at ``t`` of matplotlib's arc3 curve between the two centres."""
    cx, cy = _control(p0, p2, rad)
    s = 1 - t
    return (
        s * s * p0.x + 2 * s * t * cx + t * t * p2.x,
        s * s * p0.y + 2 * s * t * cy + t * t * p2.y,
    )


def _inside(box: Box, point: tuple[float, float], margin: float) -> bool:
    return (
        abs(point[0] - box.x) * 2 <= box.w + margin and abs(point[1] - box.y) * 2 <= box.h + margin
    )


def _leaves(
    box: Box, curve: Callable[[float], tuple[float, float]], lo: float, hi: float
) -> float:
    """The ``t`` between ``lo`` (inside ``box``) and ``hi`` (outside) where ``curve`` leaves it."""
    for _ in range(30):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if _inside(box, curve(mid), _GAP) else (lo, mid)
    return (lo + hi) / 2


def arrow_path(u: Box, v: Box, rad: float) -> Path:
    """The arc3 curve from the centre of ``u`` to that of ``v``, cut where it leaves the boxes.

    Matplotlib can cut an arrow at two patches itself, but bisects on the drawn path in
    Python at every draw: about 40 ms an arrow, seconds for a task.
    """

    def curve(t: float) -> tuple[float, float]:
        return _bezier(u, v, rad, t)

    t0 = _leaves(u, curve, 0.0, 1.0)
    t1 = 1 - _leaves(v, lambda t: curve(1 - t), 0.0, 1.0)
    if rad == 0.0:
        return Path([curve(t0), curve(t1)])
    # The part [t0, t1] of a quadratic Bezier is one, its control point the blossom
    # b(t0, t1) of the whole curve's points.
    cx, cy = _control(u, v, rad)
    w0, w1, w2 = (1 - t0) * (1 - t1), (1 - t0) * t1 + t0 * (1 - t1), t0 * t1
    control = (w0 * u.x + w1 * cx + w2 * v.x, w0 * u.y + w1 * cy + w2 * v.y)
    return Path([curve(t0), control, curve(t1)], [Path.MOVETO, Path.CURVE3, Path.CURVE3])


_SPOTS: Final = (0.5, 0.4, 0.6, 0.3, 0.7, 0.2, 0.8)
_NUDGES: Final = (0.0, 0.14, -0.14, 0.26, -0.26)


def _fixed_texts(layout: GraphLayout) -> dict[tuple[int, str], Box]:
    """Where the names of the subtasks and of their rows go: (index, text) -> box."""
    boxes = {}
    for i in layout.order:
        cluster, members = layout.clusters[i], layout.subtasks[i]
        title = layout.titles[i]
        width = _BOLD * text_width(title, _TITLE_PT)
        y = cluster.top - _TITLE_H / 2 - 0.02
        boxes[i, title] = Box(cluster.left + _PAD + width / 2, y, width, _TITLE_H * 0.7)
        for lane in sorted({layout.lanes[a] for a in members}, key=_lane_rank):
            y = next(layout.nodes[a].y for a in members if layout.lanes[a] == lane)
            width = text_width(lane, NAME_PT)
            boxes[i, lane] = Box(cluster.left + _PAD + width / 2, y, width, _NODE_H * 0.7)
    return boxes


def place_labels(
    layout: GraphLayout, label_h: float = 0.16
) -> list[tuple[tuple[str, Relation, str, float], Box]]:
    """Where each tying arrow's label goes.

    The first spot along the arrow (from its middle out, then a little above or below)
    that hits no action, no name of a subtask or a row, and no label placed before; the
    middle where every spot does.
    """
    taken = [*layout.nodes.values(), *_fixed_texts(layout).values()]
    placed = []
    for edge in layout.edges:
        u, r, v, rad = edge
        if r == "before":
            continue
        w = text_width(r, LABEL_PT) + 0.06
        spots = [
            Box(x, y + dy, w, label_h)
            for dy in _NUDGES
            for t in _SPOTS
            for x, y in [_bezier(layout.nodes[u], layout.nodes[v], rad, t)]
        ]
        spot = next((s for s in spots if not any(s.overlaps(b) for b in taken)), spots[0])
        taken.append(spot)
        placed.append((edge, spot))
    return placed


def _legend_entries() -> list[Line2D]:
    return [
        Line2D([], [], color="black", linewidth=1.2, label="ties a subtask: read u relation v"),
        Line2D(
            [],
            [],
            color="0.45",
            linestyle="--",
            linewidth=0.9,
            label="before (left out where a chain of the drawn ones implies it)",
        ),
        Line2D(
            [],
            [],
            color="0.3",
            linewidth=3.0,
            label="subtask precedence: every action of one before every action of the other",
        ),
    ]


def _draw_precedences(ax: Axes, layout: GraphLayout) -> None:
    """Thick arrows down the left margin, out of a box's lower left, into one's upper left."""
    for i, j in layout.precedences:
        src, dst = layout.clusters[i], layout.clusters[j]
        x = src.left - layout.tracks[i, j]
        y0 = src.bottom + min(0.25, src.h / 3)
        y1 = dst.top - min(0.2, dst.h / 3)
        arrow = FancyArrowPatch(
            path=Path([(src.left, y0), (x, y0), (x, y1), (dst.left, y1)]),
            arrowstyle="-|>",
            mutation_scale=14,
            linewidth=2.5,
            color="0.3",
            joinstyle="round",
            capstyle="round",
            zorder=1,
            gid="precedence",
        )
        ax.add_patch(arrow)


def _draw_clusters(ax: Axes, layout: GraphLayout, colours: Sequence[str]) -> None:
    for i in layout.order:
        box, colour = layout.clusters[i], colours[i]
        ax.add_patch(
            FancyBboxPatch(
                (box.left, box.bottom),
                box.w,
                box.h,
                boxstyle="round,pad=0,rounding_size=0.08",
                facecolor=_tint(colour, 0.08),
                edgecolor=colour,
                linewidth=1.2,
                zorder=0,
                gid="subtask",
            )
        )
    for (i, text), spot in _fixed_texts(layout).items():
        title = text == layout.titles[i]
        ax.text(
            spot.left,
            spot.y,
            text,
            ha="left",
            va="center",
            fontsize=_TITLE_PT if title else NAME_PT,
            fontweight="bold" if title else "normal",
            fontstyle="normal" if title else "italic",
            color=colours[i] if title else "0.4",
            gid="subtask-title" if title else "lane",
        )


def _draw_nodes(ax: Axes, layout: GraphLayout, colour_of: Mapping[str, str]) -> None:
    for a, box in layout.nodes.items():
        ax.add_patch(
            FancyBboxPatch(
                (box.left, box.bottom),
                box.w,
                box.h,
                boxstyle="round,pad=0,rounding_size=0.06",
                facecolor=_tint(colour_of[a], 0.3),
                edgecolor=colour_of[a],
                linewidth=1.0,
                zorder=3,
                gid="action",
            )
        )
        ax.text(box.x, box.y, a, ha="center", va="center", fontsize=NAME_PT, zorder=4, gid="name")


def constraint_graph_figure(
    model: TaskConstraints, title: str = "", hands: Mapping[str, str] | None = None
) -> Figure:
    """Draw the actions of ``model`` by subtask and hand, and its STTCs.

    Args:
        model: The learned constraints.
        title: The figure's title (default: counts of actions, subtasks and STTCs).
        hands: action -> the hand to draw it in (e.g. a plan's); by default the hand
            seen doing it most.
    """
    layout = graph_layout(model, hands)
    scale = min(1.0, _MAX_SIDE / max(layout.width, layout.height))
    figure = Figure(figsize=(layout.width * scale, layout.height * scale))
    ax = figure.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.set_axis_off()
    ax.set_xlim(0, layout.width)
    ax.set_ylim(0, layout.height)
    drawn = len(layout.edges)
    ax.text(
        _PAD,
        layout.height - _HEAD_H / 2,
        title
        or (
            f"{_count(len(model.actions), 'action')} in "
            f"{_count(len(layout.subtasks), 'subtask')}, {_count(len(model.sttcs), 'STTC')} "
            f"({drawn} drawn; the relation matrix has them all)"
        ),
        ha="left",
        va="center",
        fontsize=10,
        gid="title",
    )
    if not model.actions:
        ax.text(0.5, 0.5, "no actions", ha="center", va="center", transform=ax.transAxes)
        return figure
    colours = palette(len(layout.subtasks))
    colour_of = {a: colours[i] for i, s in enumerate(layout.subtasks) for a in s}
    _draw_clusters(ax, layout, colours)
    _draw_precedences(ax, layout)
    _draw_nodes(ax, layout, colour_of)
    for u, r, v, rad in layout.edges:
        before = r == "before"
        ax.add_patch(
            FancyArrowPatch(
                path=arrow_path(layout.nodes[u], layout.nodes[v], rad),
                arrowstyle="-|>",
                mutation_scale=9,
                linestyle="--" if before else "-",
                linewidth=0.9 if before else 1.2,
                color="0.45" if before else "black",
                zorder=2,
                gid="sttc",
            )
        )
    for (_, r, _, _), spot in place_labels(layout):
        ax.text(
            spot.x,
            spot.y,
            r,
            ha="center",
            va="center",
            fontsize=LABEL_PT,
            zorder=5,
            gid="relation",
            bbox={
                "boxstyle": "round,pad=0.12",
                "facecolor": RELATION_COLOURS[r],
                "edgecolor": "none",
            },
        )
    ax.legend(
        handles=_legend_entries(),
        loc="lower left",
        fontsize=LABEL_PT,
        frameon=False,
        borderaxespad=0.3,
        handlelength=3,
    )
    return figure
