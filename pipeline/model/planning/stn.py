"""Simple temporal networks: conjunctions of bounds on differences of time points.

The synthetic task planner (:mod:`pipeline.model.synthesis.executions`) turns a task spec into one:
durations, Allen constraints and the one-action-per-hand rule all become bounds
``lo <= t_j - t_i <= hi``. Such a network is consistent iff its distance graph has no
negative cycle (Dechter, Meiri & Pearl 1991); the all-pairs shortest paths then give the
tightest bounds on every difference, which tell which point relations are forced.

The network is kept as its shortest-path matrix and updated incrementally (one
constraint costs O(n^2), the whole network O(n^3) once): the planner adds constraints one
at a time while it searches the orders of each hand. networkx's Floyd-Warshall would
recompute from scratch each time, so the update is written here with numpy.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Final

import networkx as nx
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linprog

from pipeline.errors import InfeasibleError
from pipeline.model.relations.allen import Keypoints, PointRelation

__all__ = ["INF", "Bound", "PointIndex", "Target", "TemporalNetwork", "best_timing", "point_bound"]

INF: Final = float("inf")

_TOL = 1e-9  # seconds: rounding of float bounds, far below any label resolution
# Relative slack on an objective's optimum while later objectives are optimised. The
# optimum stays feasible however small it is (HiGHS accepts rows within its 1e-7
# tolerance); the smaller, the less a later objective can trade away an earlier one.
_OPTIMUM_SLACK = 1e-9

Target = tuple[int, int, float, float]
"""``(i, j, value, weight)``: a wish that ``t[j] - t[i]`` be ``value``, at ``weight`` per s."""


@dataclass(frozen=True, slots=True)
class Bound:
    """``lo <= t[j] - t[i] <= hi`` (seconds), with a name to report conflicts by."""

    i: int
    j: int
    lo: float
    hi: float
    label: str


class PointIndex:
    """Numbers the time points of a task's network.

    Point 0 is the origin, then each action's start and end, then the start and end of
    each named span (the synthetic planner's subtasks; the plan has none).
    """

    def __init__(self, actions: Sequence[str], spans: Sequence[str] = ()) -> None:
        """Number ``actions`` and ``spans``, in order."""
        self.origin = 0
        self._start = {a: 1 + 2 * k for k, a in enumerate(actions)}
        offset = 1 + 2 * len(actions)
        self._span = {s: (offset + 2 * k, offset + 2 * k + 1) for k, s in enumerate(spans)}
        self.size = offset + 2 * len(spans)

    def start(self, action: str) -> int:
        """Point of the action's start."""
        return self._start[action]

    def end(self, action: str) -> int:
        """Point of the action's end."""
        return self._start[action] + 1

    def span(self, name: str) -> tuple[int, int]:
        """Points of the start and end of a span."""
        return self._span[name]

    def keypoints(self, a1: str, a2: str, key: Keypoints) -> tuple[int, int]:
        """Points (of a1, of a2) whose difference ``key`` names (ss, se, es, ee)."""
        first = self.start(a1) if key[0] == "s" else self.end(a1)
        second = self.start(a2) if key[1] == "s" else self.end(a2)
        return first, second


def point_bound(  # noqa: PLR0913, PLR0917 - a condition on two points, its two ranges
    x: int,
    y: int,
    condition: PointRelation,
    apart: tuple[float, float],
    equal: tuple[float, float],
    label: str,
) -> Bound:
    """The bound that keeps ``t[x] - t[y]`` in the region of a point relation.

    ``before``: ``t[y] - t[x]`` in ``apart``; ``after``: ``t[x] - t[y]`` in ``apart``;
    ``equals``: ``t[x] - t[y]`` in ``equal``.
    """
    if condition == "before":
        return Bound(x, y, *apart, label)
    if condition == "after":
        return Bound(y, x, *apart, label)
    return Bound(y, x, *equal, label)


class TemporalNetwork:
    """A consistent simple temporal network over ``n`` time points.

    ``distance[i, j]`` is the least upper bound on ``t[j] - t[i]`` implied by the bounds
    added so far (``inf`` when unbounded); ``-distance[j, i]`` is the greatest lower one.
    Adding a bound that would make the network inconsistent raises
    :class:`~pipeline.errors.InfeasibleError` naming the bounds of a negative cycle,
    and leaves the network as it was.
    """

    def __init__(self, n: int, bounds: Sequence[Bound] = ()) -> None:
        self.n = n
        self.bounds: list[Bound] = []
        self.distance: NDArray[np.float64] = np.full((n, n), np.inf)
        np.fill_diagonal(self.distance, 0.0)
        for bound in bounds:
            self.add(bound)

    def copy(self) -> TemporalNetwork:
        """Return an independent copy."""
        other = TemporalNetwork.__new__(TemporalNetwork)
        other.n = self.n
        other.bounds = list(self.bounds)
        other.distance = self.distance.copy()
        return other

    def add(self, bound: Bound) -> None:
        """Add ``bound``, tightening every implied bound.

        Raises:
            InfeasibleError: The bound contradicts the network.
        """
        if bound.lo > bound.hi + _TOL:
            msg = f"{bound.label}: lower bound {bound.lo} exceeds upper bound {bound.hi}"
            raise InfeasibleError(msg, (bound.label,))
        d = self.distance
        # Upper bound t_j - t_i <= hi is the edge i -> j of weight hi; the lower bound is
        # the edge j -> i of weight -lo. Each new edge can only shorten paths through it.
        edges = [(bound.i, bound.j, bound.hi), (bound.j, bound.i, -bound.lo)]
        new = d
        for u, v, w in edges:
            if not np.isfinite(w) or w >= new[u, v]:
                continue
            if new[v, u] + w < -_TOL:
                self._raise_conflict(bound, u, v)
            new = np.minimum(new, new[:, [u]] + w + new[[v], :])
        self.distance = new
        self.bounds.append(bound)

    def bounds_of(self, i: int, j: int) -> tuple[float, float]:
        """Return the tightest (lo, hi) with ``lo <= t[j] - t[i] <= hi``."""
        return float(-self.distance[j, i]), float(self.distance[i, j])

    def _raise_conflict(self, bound: Bound, u: int, v: int) -> None:
        # The new edge u -> v closes a negative cycle with a shortest path v -> u of the
        # network so far (if the bound's other edge had been applied first, it would have
        # made that path no shorter than lo - hi >= 0). Dijkstra finds the path on the
        # edge weights reduced by the potential distance[., u] (>= 0 up to rounding,
        # clipped). Not nx.find_negative_cycle, which can fail next to zero-weight cycles
        # (networkx #5916), as equality bounds make, nor Bellman-Ford, which can take the
        # rounding error of a zero-weight cycle for a negative cycle.
        d = self.distance
        graph: nx.DiGraph[int] = nx.DiGraph()
        for b in self.bounds:
            for x, y, w in ((b.i, b.j, b.hi), (b.j, b.i, -b.lo)):
                if np.isfinite(w) and np.isfinite(d[y, u]):
                    reduced = max(0.0, w + d[y, u] - d[x, u])
                    if not graph.has_edge(x, y) or reduced < graph[x][y]["weight"]:
                        graph.add_edge(x, y, weight=reduced, label=b.label)
        path = nx.dijkstra_path(graph, v, u)
        labels = sorted({bound.label} | {graph[x][y]["label"] for x, y in pairwise(path)})
        msg = "constraints conflict: " + "; ".join(labels)
        raise InfeasibleError(msg, tuple(labels))


def best_timing(
    network: TemporalNetwork,
    targets: Sequence[Target],
    *,
    bands: Sequence[float] | None = None,
    earliest: bool = False,
) -> tuple[NDArray[np.float64], float]:
    """Times (s) of all points meeting ``targets`` best within ``network``, and the cost.

    A linear program (HiGHS): the variables are the n point times and one slack per
    target; it minimises the weighted slacks subject to every bound of the network and
    ``|t_j - t_i - value| <= slack``. Point 0, the origin, is fixed at 0. HiGHS returns
    a vertex of the optimal set, the same one for the same input.

    Further objectives come before or after it, each optimised while the earlier ones
    keep their optimum (a lexicographic LP, one solve per objective):

    * ``bands`` (one half-width per target, s): first the weighted deviations beyond
      the bands are minimised, so that every target that can be within its band is;
    * ``earliest``: last, among the optimal timings the one with the least sum of
      times, so that points no target ties come as early as the bounds allow.

    Returns:
        The times of the n points and the weighted slacks' sum.
    """
    n, k = network.n, len(targets)
    e = k if bands is not None else 0
    m = n + k + e  # times, slacks, excesses beyond the bands
    a_ub, b_ub = _constraints(network, targets, bands, m)
    weights = np.array([w for *_, w in targets], dtype=np.float64)
    slack_cost = np.concatenate([np.zeros(n), weights, np.zeros(e)])
    objectives = [slack_cost]
    if bands is not None:
        objectives.insert(0, np.concatenate([np.zeros(n + k), weights]))
    if earliest:
        objectives.append(np.concatenate([np.ones(n), np.zeros(k + e)]))
    bounds = [(0.0, 0.0)] + [(None, None)] * (n - 1) + [(0.0, None)] * (k + e)
    x = np.zeros(m)
    for objective in objectives:
        x = _solve(objective, a_ub, b_ub, bounds)
        # Later objectives keep this one at its optimum, up to HiGHS's tolerance.
        limit = float(objective @ x)
        a_ub = np.vstack([a_ub, objective])
        b_ub = np.append(b_ub, limit + _OPTIMUM_SLACK * max(1.0, abs(limit)))
    return x[:n], float(slack_cost @ x)


def _constraints(
    network: TemporalNetwork,
    targets: Sequence[Target],
    bands: Sequence[float] | None,
    m: int,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``A_ub`` and ``b_ub`` of :func:`best_timing` over ``m`` variables."""
    n, k = network.n, len(targets)
    rows: list[NDArray[np.float64]] = []
    rhs: list[float] = []

    def add_row(i: int, j: int, sign: float, limit: float, slack: int | None = None) -> None:
        """Add the row ``sign * (t_j - t_i) - x[slack] <= limit``."""
        r = np.zeros(m)
        r[j] += sign
        r[i] -= sign
        if slack is not None:
            r[slack] = -1.0
        rows.append(r)
        rhs.append(limit)

    for b in network.bounds:
        if np.isfinite(b.hi):
            add_row(b.i, b.j, 1.0, b.hi)
        if np.isfinite(b.lo):
            add_row(b.i, b.j, -1.0, -b.lo)
    for u, (i, j, value, _) in enumerate(targets):
        add_row(i, j, 1.0, value, n + u)
        add_row(i, j, -1.0, -value, n + u)
        if bands is not None:
            add_row(i, j, 1.0, value + bands[u], n + k + u)
            add_row(i, j, -1.0, -value + bands[u], n + k + u)
    return np.array(rows).reshape(-1, m), np.array(rhs)


def _solve(
    cost: NDArray[np.float64],
    a_ub: NDArray[np.float64],
    b_ub: NDArray[np.float64],
    bounds: Sequence[tuple[float | None, float | None]],
) -> NDArray[np.float64]:
    result = linprog(cost, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs")
    if result.status != 0 or result.x is None:  # pragma: no cover - the bounds are consistent
        msg = f"timing LP failed: {result.message}"
        raise RuntimeError(msg)
    return np.asarray(result.x, dtype=np.float64)
