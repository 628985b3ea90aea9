"""Path consistency on networks of Allen relations: the one implementation.

A network holds, for every ordered pair of actions, the mask of the relations still
possible between them (:data:`~pipeline.model.relations.allen.ALL` when unconstrained). Narrowing
one pair and propagating Allen's composition through every triangle it is part of
(Mackworth's PC-2, from that edge alone) keeps the network path-consistent; a pair
whose mask empties shows that the constraints cannot all hold. PC is not complete for
the full interval algebra, so a mask may keep relations no solution has, but for
networks of single relations it decides consistency, and a single relation left is
always entailed.

Three users: the greedy STTC assignment
(:class:`~pipeline.model.constraints.inference.GreedyAssigner`), which tries each candidate and
undoes those that fail; :func:`path_consistent`; and the closure of a truth's STTCs
that scoring compares with (:func:`closure`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from functools import lru_cache
from typing import Any, Final

from pipeline.errors import InfeasibleError
from pipeline.model.relations.allen import ALL, Relation, compose_masks, converse_mask, mask

__all__ = ["Network", "closure", "path_consistent"]

# Masks met in propagation repeat a lot; compose_masks walks up to 13 x 13 table cells.
_compose = lru_cache(maxsize=1 << 16)(compose_masks)
_converse = lru_cache(maxsize=ALL + 1)(converse_mask)

_NO_SUPPORT: Final[frozenset[int]] = frozenset()


class Network:
    """Relation masks on ordered action pairs (unconstrained = ALL), kept path-consistent.

    Each narrowed edge also records its *support*: the tags of the constraints whose
    propagation narrowed it. An edge that becomes empty is explained by its support and
    that of the two edges it was composed from.

    Cells are kept in flat lists indexed by node numbers, and a constraint that fails
    is undone from a journal of the cells it changed: the greedy assignment tries
    every candidate, and copying the network for each try cost more than the
    propagation itself.
    """

    def __init__(self, nodes: Iterable[str]) -> None:
        self.nodes = tuple(sorted(set(nodes)))
        self.index = {a: i for i, a in enumerate(self.nodes)}
        size = len(self.nodes) ** 2
        self.masks = [ALL] * size
        self.support = [_NO_SUPPORT] * size

    def _set(self, i: int, j: int, m: int, support: frozenset[int], journal: list[Any]) -> None:
        n = len(self.nodes)
        for cell, value in ((i * n + j, m), (j * n + i, _converse(m))):
            journal.append((cell, self.masks[cell], self.support[cell]))
            self.masks[cell], self.support[cell] = value, support

    def undo(self, journal: list[Any]) -> None:
        """Put back the cells ``journal`` records, latest first."""
        for cell, m, support in reversed(journal):
            self.masks[cell], self.support[cell] = m, support

    def constrain(
        self, x: str, y: str, m: int, tag: int, journal: list[Any] | None = None
    ) -> frozenset[int] | None:
        """Intersect (x, y) with mask ``m`` and propagate (PC-2 from that edge alone).

        Incremental: the network is path-consistent before, so only triangles through a
        narrowed edge can narrow further. Returns ``None`` if the network stays
        path-consistent, the cells it changed appended to ``journal`` (for
        :meth:`undo`); else the tags that emptied an edge, and the network is left as
        it was before the call.
        """
        n, masks, support = len(self.nodes), self.masks, self.support
        i, j = self.index[x], self.index[y]
        new = masks[i * n + j] & m
        if new == 0:
            return support[i * n + j] | {tag}
        if new == masks[i * n + j]:
            return None
        changed: list[Any] = []
        self._set(i, j, new, support[i * n + j] | {tag}, changed)
        emptied = self._propagate(i, j, changed)
        if emptied is not None:
            self.undo(changed)
        elif journal is not None:
            journal.extend(changed)
        return emptied

    def _propagate(  # noqa: C901 - the two triangles written out, below
        self, i: int, j: int, journal: list[Any]
    ) -> frozenset[int] | None:
        """PC-2 from the narrowed edge (i, j); the support of an emptied edge, if any."""
        n, masks, support = len(self.nodes), self.masks, self.support
        queue, queued = deque([(i, j)]), {(i, j)}
        while queue:
            i, j = queue.popleft()
            queued.discard((i, j))
            # (i, j) was narrowed, so it is never ALL, and no triangle below changes it.
            ij, why_ij = masks[i * n + j], support[i * n + j]
            for k in range(n):
                if k in (i, j):
                    continue
                # The two triangles through (i, j): (i, k) via j, then (k, j) via i, the
                # second reading what the first changed. A composition with an
                # unconstrained edge is unconstrained: no change. Written out rather
                # than looped over: this is the innermost loop of every greedy choice.
                right = masks[j * n + k]
                if right != ALL:
                    old = masks[i * n + k]
                    new = old & _compose(ij, right)
                    if new != old:
                        why = support[i * n + k] | why_ij | support[j * n + k]
                        if new == 0:
                            return why
                        self._set(i, k, new, why, journal)
                        if (i, k) not in queued and (k, i) not in queued:
                            queue.append((i, k))
                            queued.add((i, k))
                left = masks[k * n + i]
                if left != ALL:
                    old = masks[k * n + j]
                    new = old & _compose(left, ij)
                    if new != old:
                        why = support[k * n + j] | support[k * n + i] | why_ij
                        if new == 0:
                            return why
                        self._set(k, j, new, why, journal)
                        if (k, j) not in queued and (j, k) not in queued:
                            queue.append((k, j))
                            queued.add((k, j))
        return None


def path_consistent(masks: Mapping[tuple[str, str], int]) -> bool:
    """Return whether a network of relation masks has a non-empty path-consistent closure.

    Args:
        masks: (x, y) -> 13-bit mask of the relations allowed from x to y; pairs not
            given are unconstrained; (x, y) and (y, x) may both be given.

    For networks whose masks are single relations or ALL this decides consistency.

    >>> before = mask(["before"])
    >>> path_consistent({("a", "b"): before, ("b", "c"): before})
    True
    >>> path_consistent({("a", "b"): before, ("b", "c"): before, ("c", "a"): before})
    False

    Raises:
        ValueError: a mask is outside ``0 .. ALL`` or a pair is (x, x).
    """
    network = Network(a for edge in masks for a in edge)
    for (x, y), m in masks.items():
        if x == y or not 0 <= m <= ALL:
            msg = f"need a pair of distinct actions and a mask in 0..{ALL}, got {(x, y)}: {m}"
            raise ValueError(msg)
        if network.constrain(x, y, m, 0) is not None:
            return False
    return True


def closure(
    actions: Sequence[str],
    constraints: Iterable[tuple[str, Relation, str]],
    *,
    name: str = "the STTCs",
) -> dict[tuple[str, str], int]:
    """Return the path-consistent masks of a network of single-relation constraints.

    Every pair of ``actions`` (and of the actions the constraints name) not constrained
    starts unconstrained; the result is the closure, the same whatever the order of the
    constraints. ``name`` says whose constraints they are, in the error.

    Returns:
        (a1, a2) with a1 < a2 -> mask of the relations a1 can have to a2.

    >>> from pipeline.model.relations.allen import relations_of
    >>> c = closure(["a", "b", "c"], [("a", "before", "b"), ("b", "before", "c")])
    >>> relations_of(c["a", "c"])
    ('before',)

    Raises:
        InfeasibleError: The constraints contradict each other; it names those whose
            propagation emptied a pair.
    """
    stated = list(constraints)
    network = Network([*actions, *(a for c in stated for a in (c[0], c[2]))])
    for tag, (a1, relation, a2) in enumerate(stated):
        conflict = network.constrain(a1, a2, mask([relation]), tag)
        if conflict is not None:
            names = tuple(" ".join(stated[t]) for t in sorted(conflict))
            msg = f"{name} contradict each other: {'; '.join(names)}"
            raise InfeasibleError(msg, names)
    nodes, n = network.nodes, len(network.nodes)
    return {
        (nodes[i], nodes[j]): network.masks[i * n + j] for i in range(n) for j in range(i + 1, n)
    }
