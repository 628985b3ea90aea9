"""The infer stage: ``apkm.json`` in, ``constraints.json`` out."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pipeline.defaults import DEFAULT_EPSILON
from pipeline.io.apkm import read_apkm
from pipeline.io.constraints import write_constraints
from pipeline.io.inputs import input_ref
from pipeline.model.constraints.inference import DEFAULT_TAU, infer_constraints
from pipeline.model.constraints.task import Method, TaskConstraints
from pipeline.stages.checks import learning_checks, raise_first

__all__ = ["InferOptions", "InferResult", "infer"]


@dataclass(frozen=True, slots=True)
class InferOptions:
    """Parameters of the infer stage.

    Attributes:
        epsilon: Equality margin (s): keypoints closer than this count as simultaneous.
        tau: Least degree for a relation to become a candidate STTC.
        method: ``apkm`` (fuzzy relations of the GMMs) or ``symbolic`` (the baseline).
    """

    epsilon: float = DEFAULT_EPSILON
    tau: float = DEFAULT_TAU
    method: Method = "apkm"

    def check(self) -> None:
        """Raise :class:`UsageError` for an option out of range."""
        raise_first(learning_checks(epsilon=self.epsilon, tau=self.tau, method=self.method))


@dataclass(frozen=True, slots=True)
class InferResult:
    """What an infer run wrote."""

    output: Path
    model: TaskConstraints


def infer(
    apkm_path: Path | str, output: Path | str, options: InferOptions | None = None
) -> InferResult:
    """Infer the task constraints of the APKM in ``apkm_path`` and write them to ``output``.

    Raises:
        InputError: The APKM file is missing, corrupted or of another version.
        UsageError: An option is out of range.
        OutputError: The output cannot be written.
    """
    options = options or InferOptions()
    options.check()
    apkm_path, output = Path(apkm_path), Path(output)
    apkm, _ = read_apkm(apkm_path)
    model = infer_constraints(
        apkm, epsilon=options.epsilon, tau=options.tau, method=options.method
    )
    write_constraints(model, output, input_ref(apkm_path, output))
    return InferResult(output, model)
