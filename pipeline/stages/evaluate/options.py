"""The parameters of the evaluate stage, and what they make of each learning step.

Each step of a learning scenario learns as ``ttm-pipe fit`` and ``ttm-pipe infer`` do
(:meth:`EvaluateOptions.fit_options`, :meth:`EvaluateOptions.learning_config`);
``evaluation.json`` records the parameters (:meth:`EvaluateOptions.parameters`), and a
run resumes a folder only at the same ones (:func:`pipeline.io.evaluation_folder.open_run`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pipeline.defaults import DEFAULT_IGNORE
from pipeline.errors import UsageError
from pipeline.limits import MAX_EVALUATE_SCENARIOS
from pipeline.model.constraints.inference import DEFAULT_TAU
from pipeline.model.constraints.task import Method
from pipeline.model.evaluation.learning import METHODS, LearningConfig
from pipeline.model.mixture import DEFAULT_MIN_STD
from pipeline.model.relations.fuzzy import DEFAULT_EPSILON
from pipeline.stages.checks import Check, learning_checks, raise_first
from pipeline.stages.fitting import FitOptions

__all__ = ["EvaluateOptions"]


@dataclass(frozen=True, slots=True)
class EvaluateOptions:
    """Parameters of the evaluate stage (all recorded in ``evaluation.json``).

    Attributes:
        scenarios: Number of scenarios S.
        demos: Demonstrations per scenario D; ``None``: :data:`DEFAULT_DEMOS`, or all
            of them if the dataset has fewer.
        methods: The methods scored at each step, of ``apkm`` and ``symbolic``.
        seed: Seed of the scenarios' draws (scenario s draws from (seed, s)).
        tau, epsilon: As ``ttm-pipe infer`` takes them.
        min_std, max_components, ignore: As ``ttm-pipe fit`` takes them
            (:meth:`fit_options`).
        cold: Fit every step's GMMs from cold starts (``ttm-pipe fit``'s fits) instead
            of starting from the previous step's: the reference for the warm starts.
        occurrences: Learn repeated actions as their occurrences, as ``ttm-pipe fit
            --occurrences`` does (the truth must then name them ``action #k``).
    """

    scenarios: int = 100
    demos: int | None = None
    methods: tuple[Method, ...] = METHODS
    seed: int = 0
    tau: float = DEFAULT_TAU
    epsilon: float = DEFAULT_EPSILON
    min_std: float = DEFAULT_MIN_STD
    max_components: int = 10
    ignore: tuple[str, ...] = DEFAULT_IGNORE
    cold: bool = False
    occurrences: bool = False

    def check(self) -> None:
        """Raise :class:`UsageError` for an option out of range."""
        scenarios = self.scenarios
        raise_first(
            [
                Check(scenarios < 1, "scenarios", f"must be at least 1, got {scenarios}"),
                Check(
                    scenarios > MAX_EVALUATE_SCENARIOS,
                    "scenarios",
                    f"may be at most {MAX_EVALUATE_SCENARIOS}, got {scenarios}",
                ),
                Check(
                    self.demos is not None and self.demos < 1,
                    "demos",
                    f"must be at least 1, got {self.demos}",
                ),
                *learning_checks(
                    seed=self.seed,
                    tau=self.tau,
                    epsilon=self.epsilon,
                    min_std=self.min_std,
                    max_components=self.max_components,
                ),
            ]
        )
        choices = ", ".join(METHODS)
        if unknown := [m for m in self.methods if m not in METHODS]:
            msg = f"methods names an unknown one, {unknown[0]!r}; choose from {choices}"
            raise UsageError(msg, option="methods")
        if not self.methods:
            msg = f"methods names no method; choose from {choices}"
            raise UsageError(msg, option="methods")

    def chosen_methods(self) -> tuple[Method, ...]:
        """The methods, each once, in :data:`~pipeline.model.evaluation.learning.METHODS` order."""
        return tuple(m for m in METHODS if m in self.methods)

    def fit_options(self) -> FitOptions:
        """The options of ``ttm-pipe fit`` that each step's fits share.

        The fit's seed and fitter are its defaults: the scenarios' seed is another, and
        the steps fit with the batched fitter, from warm starts unless :attr:`cold`.
        """
        return FitOptions(
            ignore=self.ignore,
            min_std=self.min_std,
            max_components=self.max_components,
            occurrences=self.occurrences,
        )

    def learning_config(self) -> LearningConfig:
        """How each step learns with these options."""
        return LearningConfig(
            mixture=self.fit_options().mixture_config(),
            epsilon=self.epsilon,
            tau=self.tau,
            methods=self.chosen_methods(),
            warm_start=not self.cold,
        )

    def parameters(self, demos: int) -> dict[str, Any]:
        """The parameters as ``evaluation.json`` records them, with ``demos`` per scenario."""
        parameters: dict[str, Any] = {
            "scenarios": self.scenarios,
            "demos": demos,
            "methods": list(self.chosen_methods()),
            "seed": self.seed,
            "tau": self.tau,
            "epsilon": self.epsilon,
            "min_std": self.min_std,
            "max_components": self.max_components,
            "ignore": sorted(set(self.ignore)),
            "cold": self.cold,
        }
        if self.occurrences:  # absent otherwise: folders of earlier runs still resume
            parameters["occurrences"] = True
        return parameters
