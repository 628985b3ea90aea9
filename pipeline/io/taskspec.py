"""Reading task specs (TOML, ``schemas/task_spec.schema.json``)."""

from __future__ import annotations

import tomllib
from pathlib import Path

from pipeline.errors import InputError, SpecError
from pipeline.io.files import read_whole
from pipeline.io.jsonartefact import check_document
from pipeline.model.synthesis.spec_builder import task_spec
from pipeline.model.synthesis.taskspec import TaskSpec

__all__ = ["TASK_SPEC_CONTRACT", "read_task_spec"]

TASK_SPEC_CONTRACT = "task_spec.schema.json"


def read_task_spec(path: Path) -> TaskSpec:
    """Read, validate and build the task spec in ``path``.

    Raises:
        InputError: The file is missing, not TOML, breaks the schema (naming the key),
            or names things that do not exist.
    """
    text = read_whole(path)
    try:
        data = tomllib.loads(text.decode("utf-8"))
    except UnicodeDecodeError as err:
        raise InputError(path, f"cannot read: {err}") from err
    except tomllib.TOMLDecodeError as err:
        raise InputError(path, f"not TOML: {err}") from err
    except ValueError as err:  # an integer of more than 4300 digits (Python's limit)
        raise InputError(path, f"not TOML: {err}") from err
    # TOML has nan and inf, and the schema's minimum lets nan through; no spec value
    # means anything non-finite, and the planner cannot sample it.
    check_document(data, path, TASK_SPEC_CONTRACT, "the task spec schema")
    try:
        return task_spec(data)
    except SpecError as err:
        raise InputError(path, str(err)) from err
