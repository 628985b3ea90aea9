"""ttm-pipe: temporal task models from bimanual human demonstrations.

The package learns which actions of a task come before, during or after which others
(symbolic temporal task constraints) and by how many seconds (subsymbolic constraints)
from recorded demonstrations. See README.md for the command line and the Python API.

The names below are imported on first use (PEP 562), so that ``import pipeline``, which
every command and every submodule import runs, costs no numpy, pandas or scikit-learn.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from pipeline._version import __version__

if TYPE_CHECKING:
    from pipeline.api import TaskModel, batch, learn, load_keypoints, validate
    from pipeline.io.keypoints import read_keypoints
    from pipeline.stages.extract import ExtractOptions, ExtractResult, extract

__all__ = [
    "ExtractOptions",
    "ExtractResult",
    "TaskModel",
    "__version__",
    "batch",
    "extract",
    "learn",
    "load_keypoints",
    "read_keypoints",
    "validate",
]

# Where each public name lives: the module imported when the name is first asked for.
_HOMES = {
    "TaskModel": "pipeline.api",
    "batch": "pipeline.api",
    "learn": "pipeline.api",
    "load_keypoints": "pipeline.api",
    "validate": "pipeline.api",
    "read_keypoints": "pipeline.io.keypoints",
    "ExtractOptions": "pipeline.stages.extract",
    "ExtractResult": "pipeline.stages.extract",
    "extract": "pipeline.stages.extract",
}


def __getattr__(name: str) -> Any:  # noqa: ANN401 - whatever the public name is
    """Import a public name's module on first use and keep the name here."""
    home = _HOMES.get(name)
    if home is None:
        msg = f"module 'pipeline' has no attribute {name!r}"
        raise AttributeError(msg)
    value = getattr(importlib.import_module(home), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_HOMES])
