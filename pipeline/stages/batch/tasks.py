"""The tasks of a dataset: its demonstrations grouped by task, each with a safe folder.

:func:`group_demos` groups the demonstration ids by the named group ``task`` of a
regular expression; :func:`folder_names` gives each task a folder name that no
untrusted name (``../../x``, control characters, an absolute path, the batch's own
files) can turn into a path outside ``OUT``.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Final

from pipeline.errors import UsageError

__all__ = ["folder_names", "group_demos"]

_NAME_LIMIT: Final = 80  # characters of a folder name: far below every file system's 255
_RESERVED: Final = ("index.html", "batch.json")  # the batch's own files in OUT


def group_demos(demo_ids: Sequence[str], pattern: re.Pattern[str]) -> dict[str, list[str]]:
    """Task name -> its demonstration ids (sorted), by ``pattern``'s group ``task``.

    >>> from pipeline.defaults import DEFAULT_GROUP_BY
    >>> group_demos(
    ...     ["s1/task_a/take_0", "s2/task_a/take_1", "s1/task_b/take_0"],
    ...     re.compile(DEFAULT_GROUP_BY),
    ... )
    {'task_a': ['s1/task_a/take_0', 's2/task_a/take_1'], 'task_b': ['s1/task_b/take_0']}

    Raises:
        UsageError: A demonstration id does not match, or matches with an empty task.
    """
    tasks: dict[str, list[str]] = {}
    unmatched = []
    for demo in sorted(set(demo_ids)):
        found = pattern.search(demo)
        if found is None or not found.group("task"):
            unmatched.append(demo)
        else:
            tasks.setdefault(found.group("task"), []).append(demo)
    if unmatched:
        msg = (
            f"{len(unmatched)} of {len(set(demo_ids))} demonstration ids do not match "
            f"--group-by {pattern.pattern!r} (with a non-empty group task), the first "
            f"{unmatched[0]!r}"
        )
        raise UsageError(msg)
    return dict(sorted(tasks.items()))


def folder_names(tasks: Sequence[str]) -> dict[str, str]:
    r"""Task name -> a folder name that is safe under any output folder, all distinct.

    Runs of characters other than letters, digits, ``.``, ``_`` and ``-`` become ``_``
    and leading dots go, so no name climbs out of its parent, hides, or carries a
    separator or control character; two names that would clash (also in a file system
    that ignores case) get ``-2``, ``-3``, ...

    >>> names = folder_names(["../../etc", "a/b", "A_b", "tab\there", "", "index.html"])
    >>> list(names.values())
    ['_.._etc', 'a_b', 'A_b-2', 'tab_here', 'task', 'index.html-2']
    """
    names: dict[str, str] = {}
    taken = {n.lower() for n in _RESERVED}
    for task in tasks:
        base = re.sub(r"[^A-Za-z0-9._-]+", "_", task).lstrip(".")[:_NAME_LIMIT] or "task"
        name, n = base, 1
        while name.lower() in taken:
            n += 1
            name = f"{base}-{n}"
        taken.add(name.lower())
        names[task] = name
    return names
