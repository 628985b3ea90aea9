"""Cross-validation folds of demonstrations, by demonstration or by group.

A group (all demonstrations of one subject, say) is never on both sides of a split, so
a model is checked on people it has not seen.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

__all__ = ["assign_folds", "groups_of", "training_subset"]


def groups_of(demos: Iterable[str], pattern: str | None) -> dict[str, str]:
    """The group of each demonstration: by ``pattern``, else the demonstration itself.

    ``pattern`` is searched in each id; its group named ``group`` gives the group, else
    its first group, else the whole match.

    >>> groups_of(["s1_a", "s1_b", "s2_a"], "^(s[0-9]+)_")
    {'s1_a': 's1', 's1_b': 's1', 's2_a': 's2'}
    >>> groups_of(["x"], None)
    {'x': 'x'}

    Raises:
        ValueError: ``pattern`` is no regular expression, or a demonstration does not
            match it (the message names the first, in sorted order).
    """
    ordered = sorted(set(demos))
    if pattern is None:
        return {d: d for d in ordered}
    try:
        compiled = re.compile(pattern)
    except re.error as err:
        msg = f"not a regular expression: {err}"
        raise ValueError(msg) from err
    which: int | str = "group" if "group" in compiled.groupindex else (1 if compiled.groups else 0)
    found = {}
    for demo in ordered:
        match = compiled.search(demo)
        group = match.group(which) if match is not None else None
        if group is None:  # no match, or the group took no part in it
            msg = f"demonstration {demo!r} does not match it"
            raise ValueError(msg)
        found[demo] = group
    return found


def assign_folds(groups: Mapping[str, str], folds: int) -> tuple[tuple[str, ...], ...]:
    """Split the demonstrations into ``folds`` folds of whole groups, as even as can be.

    Groups go, largest first (ties by name), to the fold with the fewest
    demonstrations so far (ties: the first fold); with one demonstration per group that
    deals the sorted demonstrations out in turn. Deterministic: the same groups give the
    same folds.

    Args:
        groups: demonstration -> its group (:func:`groups_of`).
        folds: At least 2, at most the number of groups.

    Returns:
        Per fold, its demonstrations, sorted.

    >>> assign_folds({d: d for d in "abcde"}, 2)
    (('a', 'c', 'e'), ('b', 'd'))
    >>> assign_folds({"a": "x", "b": "x", "c": "y", "d": "z"}, 2)
    (('a', 'b'), ('c', 'd'))

    Raises:
        ValueError: ``folds`` is below 2 or above the number of groups.
    """
    members: dict[str, list[str]] = {}
    for demo, group in groups.items():
        members.setdefault(group, []).append(demo)
    if not 2 <= folds <= len(members):  # noqa: PLR2004 - a held-out fold and a training one
        msg = f"{folds} folds need 2 to {len(members)} (the groups there are)"
        raise ValueError(msg)
    split: list[list[str]] = [[] for _ in range(folds)]
    for group in sorted(members, key=lambda g: (-len(members[g]), g)):
        smallest = min(range(folds), key=lambda f: len(split[f]))
        split[smallest] += members[group]
    return tuple(tuple(sorted(f)) for f in split)


def training_subset(training: Sequence[str], fraction: float, fold: int) -> tuple[str, ...]:
    """The first ``ceil(fraction * n)`` of a fold's training demonstrations, drawn once.

    The order is a permutation drawn from the stream seeded by the fold's number, so
    the subsets of one fold are nested (a larger share adds demonstrations) and the same
    from run to run.

    >>> training_subset(["a", "b", "c", "d"], 1.0, 0)
    ('a', 'b', 'c', 'd')
    >>> set(training_subset("abcd", 0.5, 0)) <= set(training_subset("abcd", 0.75, 0))
    True

    Raises:
        ValueError: ``fraction`` is not in (0, 1].
    """
    if not 0.0 < fraction <= 1.0:
        msg = f"a share of the training demonstrations must be in (0, 1], got {fraction}"
        raise ValueError(msg)
    ordered = sorted(training)
    n = max(1, math.ceil(fraction * len(ordered) - 1e-9))  # 0.5 of 10 is 5, not 6
    order = np.random.default_rng([fold]).permutation(len(ordered))[:n]
    return tuple(sorted(ordered[i] for i in order))
