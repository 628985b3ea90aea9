"""The orders of one hand's actions that keep a temporal network consistent.

Two planners need them: the exhaustive one of ``ttm-pipe synth``
(:mod:`pipeline.model.synthesis.executions`) enumerates every order, the timed bimanual
one (:mod:`pipeline.model.planning.plan`) takes the first that meets its targets best.
One action per hand at a time makes an order a chain of bounds: doing an action next
puts its end before the start of everything the hand has left.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Protocol

from pipeline.errors import InfeasibleError, SpecError
from pipeline.model.planning.stn import INF, Bound, TemporalNetwork

__all__ = ["HandOrderSearch", "Points"]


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
