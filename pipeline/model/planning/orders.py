"""The orders of each hand's actions that keep a temporal network consistent.

Two planners need them: the exhaustive one of ``ttm-pipe synth``
(:mod:`pipeline.model.synthesis.executions`) enumerates every order, the timed bimanual
one (:mod:`pipeline.model.planning.synchronise`) takes the first that meets its targets best.
One action per hand at a time makes an order a chain of bounds: doing an action next
puts its end before the start of everything the hand has left.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from itertools import islice
from typing import Final, Protocol

import networkx as nx

from pipeline.defaults import OrderKey
from pipeline.errors import InfeasibleError, SpecError
from pipeline.model.actions import HANDS, Hand
from pipeline.model.constraints.task import TaskConstraints
from pipeline.model.planning.stn import INF, Bound, PointIndex, TemporalNetwork

__all__ = [
    "MAX_SUBTASK_ORDERS",
    "HandOrderSearch",
    "Points",
    "SortKey",
    "hand_orders",
    "sort_keys",
]

SortKey = Callable[[str], tuple[float, float, str]]
"""Orders a hand's actions: (rank of the action's subtask, mean start, id)."""

MAX_SUBTASK_ORDERS: Final = 720  # orders ``best`` tries: all of 6 free subtasks
_SEARCH_BUDGET: Final = 100_000  # trial networks of the order search before it gives up


class Points(Protocol):
    """Numbers the start and end point of each action in a temporal network."""

    def start(self, action: str) -> int:
        """Point of the action's start."""
        ...

    def end(self, action: str) -> int:
        """Point of the action's end."""
        ...


class HandOrderSearch:
    """Depth-first search of the orders of one hand's actions, pruned by consistency.

    Orders come in the lexicographic order of the ``remaining`` list they start from.
    ``conflict`` keeps the first conflict met, to explain a search that finds nothing;
    after ``budget`` trial networks the search gives up with a :class:`SpecError`.
    """

    def __init__(self, index: Points, budget: int | None = None) -> None:
        self.index = index
        self.conflict: InfeasibleError | None = None
        self.budget = budget
        self.tried = 0

    def orders(
        self, network: TemporalNetwork, hand: str, remaining: list[str], placed: tuple[str, ...]
    ) -> Iterator[tuple[tuple[str, ...], TemporalNetwork]]:
        """Yield each order of ``remaining`` after ``placed`` that keeps ``network`` consistent."""
        if not remaining:
            yield placed, network
            return
        for action in remaining:
            self.tried += 1
            if self.budget is not None and self.tried > self.budget:
                msg = f"no order of the {hand} hand's actions found in {self.budget} tries"
                raise SpecError(msg)
            rest = [a for a in remaining if a != action]
            trial = network.copy()
            try:
                # Doing `action` next puts it before everything the hand has left to do.
                for later in rest:
                    label = f"the {hand} hand does {action} before {later}"
                    trial.add(
                        Bound(self.index.end(action), self.index.start(later), 0.0, INF, label)
                    )
            except InfeasibleError as err:
                self.conflict = self.conflict or err
                continue
            yield from self.orders(trial, hand, rest, (*placed, action))


def _starts(model: TaskConstraints) -> dict[str, float]:
    """Each action's mean observed start (0 for a model that did not record it)."""
    return {a: d.start if d.start is not None else 0.0 for a, d in model.durations.items()}


def _observed_subtasks(model: TaskConstraints, selection: Sequence[str]) -> list[tuple[str, ...]]:
    """The model's subtasks, restricted to ``selection``, by their actions' mean start."""
    starts, chosen = _starts(model), set(selection)
    subtasks = [tuple(a for a in s if a in chosen) for s in model.subtasks]
    subtasks = [s for s in subtasks if s]
    return sorted(subtasks, key=lambda s: (sum(starts[a] for a in s) / len(s), s))


def _sort_key(model: TaskConstraints, subtasks: Sequence[tuple[str, ...]]) -> SortKey:
    """Actions by the position of their subtask in ``subtasks``, then mean start, then id."""
    starts = _starts(model)
    rank = {a: float(k) for k, s in enumerate(subtasks) for a in s}
    return lambda a: (rank.get(a, 0.0), starts.get(a, 0.0), a)


def sort_keys(model: TaskConstraints, selection: Sequence[str], order: OrderKey) -> list[SortKey]:
    """The keys to order the hands by, the preferred first (see :data:`OrderKey`)."""
    if order == "id":
        return [lambda a: (0.0, 0.0, a)]
    observed = _observed_subtasks(model, selection)
    keys = [_sort_key(model, observed)]
    if order == "best":
        # The model's subtask precedences restrict the orders worth trying.
        position = {s: k for k, s in enumerate(observed)}
        of = {a: s for s in observed for a in s}
        graph: nx.DiGraph[tuple[str, ...]] = nx.DiGraph()
        graph.add_nodes_from(observed)
        chosen = set(selection)
        restricted = [next((a for a in s if a in chosen), None) for s in model.subtasks]
        for i, j in model.subtask_precedences:
            first, then = restricted[i], restricted[j]
            if first is not None and then is not None:
                graph.add_edge(of[first], of[then])
        if not nx.is_directed_acyclic_graph(graph):  # pragma: no cover - inference orders them
            return keys
        orders = islice(nx.all_topological_sorts(graph), MAX_SUBTASK_ORDERS)
        ranked = sorted(orders, key=lambda o: [position[s] for s in o])
        keys.extend(_sort_key(model, o) for o in ranked if list(o) != observed)
    return keys


def hand_orders(
    hands: Mapping[str, Hand], index: PointIndex, network: TemporalNetwork, key: SortKey
) -> tuple[dict[Hand, tuple[str, ...]], TemporalNetwork]:
    """The first order of each hand (by ``key``) that the network allows."""
    mine = {h: sorted((a for a in hands if hands[a] == h), key=key) for h in HANDS}
    search = HandOrderSearch(index, budget=_SEARCH_BUDGET)
    try:
        for left, after_left in search.orders(network, "left", mine["left"], ()):
            for right, after_both in search.orders(after_left, "right", mine["right"], ()):
                return {"left": left, "right": right}, after_both
    except SpecError as err:
        msg = f"no plan: {err}; select fewer actions or order them by constraints"
        raise InfeasibleError(msg) from None
    reason = str(search.conflict) if search.conflict else "no order of the hands fits"
    conflicts = search.conflict.conflicts if search.conflict else ()
    msg = f"no plan: {reason}"
    raise InfeasibleError(msg, conflicts)
