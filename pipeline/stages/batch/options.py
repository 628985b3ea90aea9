"""The options of a batch: how demonstrations are grouped, and each stage's parameters.

:class:`BatchOptions` holds the grouping of the demonstrations into tasks and the
parameters of the stages the batch runs on each task; the cross-validation of a task
is derived from them (:meth:`BatchOptions.validate_options`), and so are the
parameters a task's fingerprint covers.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass, field
from typing import Any

from pipeline.defaults import DEFAULT_GROUP_BY
from pipeline.errors import UsageError
from pipeline.io.jsonartefact import plain
from pipeline.model.evaluation.validation import DEFAULT_FOLDS
from pipeline.stages.extract import ExtractOptions
from pipeline.stages.fit import FitOptions
from pipeline.stages.fitting import fit_parameters
from pipeline.stages.infer import InferOptions
from pipeline.stages.validate import ValidateOptions

__all__ = ["BatchOptions"]


@dataclass(frozen=True, slots=True)
class BatchOptions:
    """Parameters of a batch run.

    Attributes:
        group_by: Regular expression searched in each demonstration id; its group
            ``task`` names the demonstration's task.
        extract: How the recordings are read.
        fit: The fit of each task's APKM.
        infer: The inference of each task's constraints.
        folds: Folds of each task's cross-validation (fewer for a task with fewer
            demonstrations).
        validate_by: Regular expression giving each demonstration's group in the
            cross-validation (``ttm-pipe validate --group-by``); ``None``: by
            demonstration.
    """

    group_by: str = DEFAULT_GROUP_BY
    extract: ExtractOptions = field(default_factory=ExtractOptions)
    fit: FitOptions = field(default_factory=FitOptions)
    infer: InferOptions = field(default_factory=InferOptions)
    folds: int = DEFAULT_FOLDS
    validate_by: str | None = None

    def validate_options(self, demos: int) -> ValidateOptions:
        """The cross-validation of a task of ``demos`` demonstrations.

        At most one fold per demonstration, and no learning curve: the index gives the
        held-out figures of the models learned from all the other folds (``ttm-pipe
        validate`` on a task's keypoints draws the curve).
        """
        fit, infer = self.fit, self.infer
        return ValidateOptions(
            folds=min(self.folds, demos),
            group_by=self.validate_by,
            fractions=(1.0,),
            method=infer.method,
            epsilon=infer.epsilon,
            tau=infer.tau,
            **fit_parameters(fit),
        )

    def pattern(self) -> re.Pattern[str]:
        """The compiled ``group_by``.

        Raises:
            UsageError: It is no regular expression, or has no group ``task``.
        """
        try:
            pattern = re.compile(self.group_by)
        except re.error as err:
            msg = f"group_by {self.group_by!r} is no regular expression: {err}"
            raise UsageError(msg, option="group_by") from None
        if "task" not in pattern.groupindex:
            msg = f"group_by {self.group_by!r} has no group named task: (?P<task>...)"
            raise UsageError(msg, option="group_by")
        return pattern

    def fingerprint_parameters(self) -> dict[str, Any]:
        """The parameters a task's outputs depend on (not how the recordings were found)."""
        return {
            "fit": plain(asdict(self.fit)),
            "infer": plain(asdict(self.infer)),
            "folds": self.folds,
            "validate_by": self.validate_by,
        }
