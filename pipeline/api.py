"""The Python API: learn a task model in a notebook or in robot code.

>>> import pipeline
>>> keypoints = pipeline.load_keypoints("sample_logs/pouring/mcap")
>>> model = pipeline.learn(keypoints)
>>> model.relation("hold cup", "pour milk")
('contains', 1.0)

The command-line stages run the same functions (:func:`pipeline.stages.fit.fit_table`,
:func:`pipeline.model.constraints.inference.infer_constraints`); :meth:`TaskModel.save` writes the
same ``apkm.json`` and ``constraints.json`` as ``ttm-pipe fit`` and ``ttm-pipe infer``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import pandas as pd
import pyarrow as pa

from pipeline.defaults import (
    DEFAULT_EPSILON,
    DEFAULT_FOLDS,
    DEFAULT_GROUP_BY,
    DEFAULT_IGNORE,
    DEFAULT_MIN_STD,
    DEFAULT_TAU,
)
from pipeline.errors import InputError
from pipeline.io.apkm import read_apkm, write_apkm
from pipeline.io.constraints import read_constraints, write_constraints
from pipeline.io.inputs import input_ref
from pipeline.io.keypoints import keypoint_frame, keypoint_schema, read_keypoints, table_violations
from pipeline.model.apkm import APKM
from pipeline.model.constraints.inference import infer_constraints
from pipeline.model.constraints.task import SSTTC, Method, TaskConstraints
from pipeline.model.evaluation.validation import DEFAULT_FRACTIONS, Validation
from pipeline.model.planning.plan import Plan
from pipeline.model.relations.allen import Relation, converse
from pipeline.stages.batch import BatchOptions, BatchResult
from pipeline.stages.batch import batch as batch_stage
from pipeline.stages.extract import read_recordings
from pipeline.stages.fit import FitOptions, fit_table
from pipeline.stages.infer import InferOptions
from pipeline.stages.plan import PlanOptions, plan_model
from pipeline.stages.validate import ValidateOptions, validate_table

__all__ = ["TaskModel", "batch", "learn", "load_keypoints", "validate"]

_IN_MEMORY = "<DataFrame>"


def load_keypoints(source: pd.DataFrame | Path | str) -> pd.DataFrame:
    """Return a checked keypoint table from a file, a folder of recordings or a DataFrame.

    A ``.parquet`` file is a keypoint table, as ``ttm-pipe extract`` writes it; any other
    path is recordings (a file or a folder: MCAP, ROS bags, CSV or KIT labels), read as
    ``ttm-pipe extract`` reads them with its defaults. A DataFrame needs the columns of
    ``schemas/keypoints.schema.json``; ``seq_idx``, ``action`` and ``source`` are filled
    in when missing, and the rows are sorted.

    Raises:
        InputError: The file, a recording or the DataFrame breaks the keypoint table's
            rules, or a path does not exist.
    """
    if not isinstance(source, pd.DataFrame):
        path = Path(source)
        if path.suffix == ".parquet" or not path.exists():
            return read_keypoints(path)
        return keypoint_frame(read_recordings([path], show_progress=False).table)
    frame = source.copy()
    required = ("demo_id", "hand", "verb", "object", "start_ns", "end_ns")
    if missing := [name for name in required if name not in frame]:
        raise InputError(_IN_MEMORY, f"not a keypoint table: no column {', '.join(missing)}")
    if "action" not in frame:
        frame["action"] = [
            f"{v} {o}" if o else v for v, o in zip(frame["verb"], frame["object"], strict=True)
        ]
    if "source" not in frame:
        frame["source"] = _IN_MEMORY
    frame = frame.sort_values(
        ["demo_id", "hand", "start_ns", "end_ns", "action", "source"], kind="stable"
    )
    labels = frame.index  # errors name the caller's rows, not those of the sorted copy
    frame = frame.reset_index(drop=True)
    if "seq_idx" not in frame:
        frame["seq_idx"] = frame.groupby(["demo_id", "hand"]).cumcount().astype("int32")
    names = keypoint_schema().names
    try:
        frame = pa.Table.from_pandas(
            frame[names], schema=keypoint_schema(), preserve_index=False
        ).to_pandas()
    except (KeyError, ValueError, pa.ArrowException) as err:
        raise InputError(_IN_MEMORY, f"not a keypoint table: {err}") from err
    if violations := table_violations(frame):
        row, rule, reason = violations[0]
        raise InputError(_IN_MEMORY, f"breaks rule {rule}: {reason}", f"row {labels[row]}")
    return frame


def _source(keypoints: pd.DataFrame | Path | str) -> Path | str:
    """How errors name the keypoints: the file, or the DataFrame."""
    return _IN_MEMORY if isinstance(keypoints, pd.DataFrame) else keypoints


@dataclass(frozen=True, slots=True)
class TaskModel:
    """A learned temporal task model: the APKM and the constraints inferred from it."""

    apkm: APKM
    constraints: TaskConstraints

    @property
    def actions(self) -> tuple[str, ...]:
        """The actions of the task, sorted."""
        return self.constraints.actions

    @property
    def subtasks(self) -> tuple[tuple[str, ...], ...]:
        """The subtasks: groups of actions tied by relations other than before/after."""
        return self.constraints.subtasks

    def relation(self, a1: str, a2: str) -> tuple[Relation, float] | None:
        """The STTC between ``a1`` and ``a2`` read from a1 to a2, with its degree."""
        for c in self.constraints.sttcs:
            if (c.a1, c.a2) == (a1, a2):
                return c.relation, c.degree
            if (c.a1, c.a2) == (a2, a1):
                return converse(c.relation), c.degree
        return None

    def degrees(self, a1: str, a2: str) -> dict[Relation, float]:
        """The degree of every Allen relation of (a1, a2), read from a1 to a2."""
        for p in self.constraints.relations:
            if (p.a1, p.a2) == (a1, a2):
                return dict(p.degrees)
            if (p.a1, p.a2) == (a2, a1):
                return {converse(r): d for r, d in p.degrees.items()}
        return {}

    def ssttcs(self, a1: str, a2: str) -> list[SSTTC]:
        """The SSTTCs of the pair, as stored (a1 < a2)."""
        pair = tuple(sorted((a1, a2)))
        return [s for s in self.constraints.ssttcs if (s.a1, s.a2) == pair]

    def plan(
        self, actions: Sequence[str] | None = None, options: PlanOptions | None = None
    ) -> Plan:
        """A timed bimanual plan of ``actions`` (default: all), as ``ttm-pipe plan`` makes.

        >>> import pipeline
        >>> model = pipeline.learn(pipeline.load_keypoints("sample_logs/pouring/mcap"))
        >>> plan = model.plan(["hold cup", "pour milk"])
        >>> round(plan.action("pour milk").start - plan.action("hold cup").start, 3)
        0.473

        Raises:
            UsageError: An action is not in the model, or an option is out of range.
            InfeasibleError: The constraints cannot hold together (naming them).
        """
        options = options or PlanOptions()
        if actions is not None:
            options = replace(options, actions=tuple(actions))
        return plan_model(self.constraints, options)

    def save(self, folder: Path | str) -> tuple[Path, Path]:
        """Write ``apkm.json`` (with its samples file) and ``constraints.json`` into ``folder``."""
        folder = Path(folder)
        apkm_path, constraints_path = folder / "apkm.json", folder / "constraints.json"
        write_apkm(self.apkm, apkm_path, {"path": _IN_MEMORY, "sha256": "0" * 64})
        write_constraints(
            self.constraints,
            constraints_path,
            input_ref(apkm_path, constraints_path),
        )
        return apkm_path, constraints_path

    @classmethod
    def load(cls, folder: Path | str) -> TaskModel:
        """Read a model written by :meth:`save` (or by ``ttm-pipe fit`` and ``infer``).

        The keypoint differences (``apkm.pairs[a1, a2].samples``) are read from the
        samples file beside ``apkm.json`` when first asked for; an error in that file
        (:class:`~pipeline.errors.InputError`) is raised then.
        """
        folder = Path(folder)
        apkm, _ = read_apkm(folder / "apkm.json")
        return cls(apkm, read_constraints(folder / "constraints.json"))


def learn(  # noqa: PLR0913 - keyword-only options of a user-facing call
    keypoints: pd.DataFrame | Path | str,
    *,
    epsilon: float = DEFAULT_EPSILON,
    tau: float = DEFAULT_TAU,
    method: Method = "apkm",
    ignore: tuple[str, ...] = DEFAULT_IGNORE,
    min_std: float = DEFAULT_MIN_STD,
    occurrences: bool = False,
) -> TaskModel:
    """Learn the task model of a keypoint table: fit the APKM, then infer the constraints.

    ``occurrences`` learns an action done more than once on a hand of a demonstration
    as its occurrences, ``hold bowl #1``, ``hold bowl #2``, ... (``ttm-pipe fit
    --occurrences``).

    Raises:
        InputError: The keypoints break the table's rules, or (``occurrences``) an
            occurrence's id is already the label of another action.
        UsageError: A parameter is out of range.
    """
    InferOptions(epsilon=epsilon, tau=tau, method=method).check()
    options = FitOptions(ignore=ignore, min_std=min_std, occurrences=occurrences)
    apkm = fit_table(load_keypoints(keypoints), options, source=_source(keypoints))
    return TaskModel(apkm, infer_constraints(apkm, epsilon=epsilon, tau=tau, method=method))


def validate(  # noqa: PLR0913 - keyword-only options of a user-facing call
    keypoints: pd.DataFrame | Path | str,
    *,
    folds: int = DEFAULT_FOLDS,
    group_by: str | None = None,
    fractions: Sequence[float] = DEFAULT_FRACTIONS,
    epsilon: float = DEFAULT_EPSILON,
    tau: float = DEFAULT_TAU,
    method: Method = "apkm",
    ignore: tuple[str, ...] = DEFAULT_IGNORE,
    min_std: float = DEFAULT_MIN_STD,
    occurrences: bool = False,
) -> Validation:
    """Cross-validate the task model of a keypoint table, as ``ttm-pipe validate`` does.

    Each fold's model is learned as :func:`learn` learns one, from the other folds, and
    checked on the fold's demonstrations; nothing is written.

    >>> import pipeline
    >>> keypoints = pipeline.load_keypoints("sample_logs/pouring/mcap")
    >>> v = pipeline.validate(keypoints, folds=5)
    >>> round(v.final.violations.rate, 4), round(v.final.calibration.share_2, 3)
    (0.0154, 0.889)

    Raises:
        InputError: The keypoints break the table's rules, have fewer demonstrations
            (or groups) than folds, or a demonstration ``group_by`` does not match.
        UsageError: A parameter is out of range.
    """
    options = ValidateOptions(
        folds=folds,
        group_by=group_by,
        fractions=tuple(fractions),
        method=method,
        epsilon=epsilon,
        tau=tau,
        ignore=ignore,
        min_std=min_std,
        occurrences=occurrences,
    )
    options.check()
    source = keypoints if isinstance(keypoints, Path | str) else _IN_MEMORY
    return validate_table(load_keypoints(keypoints), options, source)


def batch(  # noqa: PLR0913 - keyword-only options of a user-facing call
    sources: Sequence[Path | str],
    output_dir: Path | str,
    *,
    group_by: str = DEFAULT_GROUP_BY,
    epsilon: float = DEFAULT_EPSILON,
    tau: float = DEFAULT_TAU,
    method: Method = "apkm",
    ignore: tuple[str, ...] = DEFAULT_IGNORE,
    occurrences: bool = False,
    folds: int = DEFAULT_FOLDS,
    jobs: int | None = None,
) -> BatchResult:
    """Learn one model per task of a dataset into ``output_dir``, as ``ttm-pipe batch``.

    On the KIT Bimanual Actions dataset (not bundled: it is a download of its own, and
    the call writes a folder), so this example is not run:

    >>> result = pipeline.batch(["bimacs_ground_truth/"], "models")  # doctest: +SKIP
    >>> [(t.task, t.sttcs, t.violation_rate) for t in result.tasks]  # doctest: +SKIP
    [('task_1_k_cooking', 112, 0.012...), ...]

    ``make batch`` runs it on three tasks made in the KIT layout from bundled specs.

    A task that fails is in ``result.failed`` with its error; the others are learned.

    Raises:
        InputError: A recording cannot be read.
        UsageError: ``group_by`` is invalid, or a demonstration id does not match it.
        OutputError: A file cannot be written.
    """
    options = BatchOptions(
        group_by=group_by,
        fit=FitOptions(ignore=ignore, occurrences=occurrences),
        infer=InferOptions(epsilon=epsilon, tau=tau, method=method),
        folds=folds,
    )
    return batch_stage(sources, output_dir, options, jobs=jobs, show_progress=True)
