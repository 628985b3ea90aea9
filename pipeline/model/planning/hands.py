"""Which hand does each planned action: the first step of :func:`~.plan.plan_task`.

"One action at a time" per hand is a disjunction, which the plan's linear program
cannot express, so hands are settled before any timing: two actions the network does
not let follow one another must overlap, so they go on different hands.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from itertools import combinations, pairwise

import networkx as nx

from pipeline.errors import InfeasibleError
from pipeline.model.actions import HANDS, Hand
from pipeline.model.constraints.task import TaskConstraints
from pipeline.model.planning.orders import SortKey
from pipeline.model.planning.stn import INF, Bound, PointIndex, TemporalNetwork

__all__ = ["assign_hands"]


def assign_hands(  # noqa: PLR0913 - the plan's parts so far
    model: TaskConstraints,
    selection: Sequence[str],
    index: PointIndex,
    network: TemporalNetwork,
    asked: Mapping[str, Hand],
    *,
    key: SortKey,
) -> dict[str, Hand]:
    """The hand of each action: two actions that must overlap go on different hands.

    Two actions must overlap when the network allows neither to end before the other
    starts (an STTC such as during, or one implied by several constraints and the
    durations). These pairs make a graph that must be two-coloured; each connected
    component has two colourings, and takes the one that puts more of its observations
    on the hands that did them (the hands asked for win; a tie puts its first action
    by the order key on the left hand). Recordings where people swap hands count both
    ways, so the graph, not the counts, decides.
    """
    graph: nx.Graph[str] = nx.Graph()
    graph.add_nodes_from(selection)
    for a, b in combinations(selection, 2):
        forward = _precede(index, network, a, b)
        backward = _precede(index, network, b, a) if forward else None
        if forward and backward:
            names = tuple(sorted({*forward.conflicts, *backward.conflicts} - {"one hand"}))
            graph.add_edge(a, b, conflicts=names)
    hands: dict[str, Hand] = {}
    for component in sorted(nx.connected_components(graph), key=lambda c: min(map(key, c))):
        side = _two_colouring(graph, sorted(component, key=key))
        flipped = {a: 1 - s for a, s in side.items()}
        pinned = {a: HANDS.index(h) for a, h in asked.items() if a in component}
        options = [c for c in (side, flipped) if all(c[a] == s for a, s in pinned.items())]
        if not options:
            raise _pin_conflict(graph, side, pinned, asked)

        def agreement(colouring: dict[str, int]) -> int:
            stats = model.durations
            return sum(stats[a].hands.get(HANDS[s], 0) for a, s in colouring.items())

        best = max(options, key=agreement)  # max keeps the first on a tie: side
        hands.update({a: HANDS[s] for a, s in best.items()})
    return hands


def _pin_conflict(
    graph: nx.Graph[str],
    side: Mapping[str, int],
    pinned: Mapping[str, int],
    asked: Mapping[str, Hand],
) -> InfeasibleError:
    """The error for hands asked for that no colouring of the component obeys."""
    for a, b in combinations(sorted(pinned), 2):
        if (side[a] == side[b]) != (pinned[a] == pinned[b]):
            path = nx.shortest_path(graph, a, b)
            conflicts = sorted({c for u, v in pairwise(path) for c in graph[u][v]["conflicts"]})
            pins = [f"{x} on the {asked[x]} hand" for x in (a, b)]
            overlap = "must overlap" if len(path) == 2 else "must each overlap the next"  # noqa: PLR2004
            msg = (
                f"no plan: the hands asked for ({'; '.join(pins)}) contradict: "
                f"{' and '.join(path)} {overlap} (constraints: {'; '.join(conflicts)})"
            )
            return InfeasibleError(msg, (*pins, *conflicts))
    msg = "no plan: the hands asked for contradict the constraints"  # pragma: no cover
    return InfeasibleError(msg)  # pragma: no cover


def _two_colouring(graph: nx.Graph[str], component: Sequence[str]) -> dict[str, int]:
    """Sides 0/1 with every edge across, the first action on 0, by breadth-first search.

    Raises:
        InfeasibleError: An odd cycle: three or more actions that would have to happen
            at once on two hands; names the STTCs on the cycle.
    """
    root = component[0]
    side, parent = {root: 0}, {root: root}
    queue = [root]
    for u in queue:
        for v in sorted(graph[u]):
            if v not in side:
                side[v], parent[v] = 1 - side[u], u
                queue.append(v)
            elif side[v] == side[u]:
                path_u, path_v = _to_root(parent, u), _to_root(parent, v)
                common = next(a for a in path_u if a in path_v)
                cycle = path_u[: path_u.index(common) + 1]
                cycle += reversed(path_v[: path_v.index(common)])
                edges = list(pairwise([*cycle, u]))
                conflicts = sorted({c for a, b in edges for c in graph[a][b]["conflicts"]})
                msg = (
                    "no plan: two hands cannot do these actions, each of which must overlap "
                    f"the next: {', '.join(cycle)} (constraints: {'; '.join(conflicts)})"
                )
                raise InfeasibleError(msg, tuple(conflicts))
    return side


def _to_root(parent: Mapping[str, str], a: str) -> list[str]:
    path = [a]
    while parent[path[-1]] != path[-1]:
        path.append(parent[path[-1]])
    return path


def _precede(
    index: PointIndex, network: TemporalNetwork, a: str, b: str
) -> InfeasibleError | None:
    """Why ``a`` cannot end before ``b`` starts (``None`` if it can)."""
    trial = network.copy()
    label = "one hand"
    try:
        trial.add(Bound(index.end(a), index.start(b), 0.0, INF, label))
    except InfeasibleError as err:
        return err
    return None
