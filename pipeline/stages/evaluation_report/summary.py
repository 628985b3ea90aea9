"""The evaluation report's figures (numbers): the final figures and the noise sweep.

- :func:`final_figures`: per method, at the steps of :func:`summary_steps`, precision
  and recall (mean and std over the scenarios), correct scenarios and false positives;
  ``summary.csv`` holds them for every dataset;
- :func:`noise_sweep`: each evaluation of a task evaluated at two or more
  annotation-noise levels (:func:`noise_level`, its truth's boundary sigma) at its last
  step; ``noise_sweep.csv`` holds them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final, cast

import pandas as pd

from pipeline.io.digest import sha256_of
from pipeline.io.evaluation import RUN_FILE
from pipeline.io.evaluation_folder import EvaluationRun
from pipeline.io.inputs import locate_recorded
from pipeline.io.truth import read_truth
from pipeline.plots.evaluation import curve_statistics

__all__ = [
    "COMPARISON_COLUMNS",
    "NOISE_COLUMNS",
    "SCORE_COLUMNS",
    "SIGNIFICANCE",
    "SUMMARY_COLUMNS",
    "SUMMARY_STEPS",
    "NoiseLevel",
    "final_figures",
    "method_comparison",
    "noise_level",
    "noise_sweep",
    "sign_test",
    "steps_behind",
    "summary_steps",
]

SUMMARY_STEPS: Final = (1, 5, 10, 20, 50)
"""The steps the final figures show besides the last (those a scenario reaches)."""

SCORE_COLUMNS: Final = (
    "method",
    "step",
    "scenarios",
    "precision_mean",
    "precision_std",
    "recall_mean",
    "recall_std",
    "correct",
)
"""A method's figures at a step, over the scenarios (correct: correct scenarios)."""
SUMMARY_COLUMNS: Final = ("dataset", *SCORE_COLUMNS, "fp", "entailed_fp")
"""The columns of ``summary.csv``."""
NOISE_COLUMNS: Final = (
    "task",
    "boundary",
    "method",
    "demos",
    "scenarios",
    "precision_mean",
    "precision_std",
    "recall_mean",
    "recall_std",
    "correct_share",
    "behind_recall",
    "behind_correct",
    "significantly_behind_recall",
    "significantly_behind_correct",
)
"""The columns of ``noise_sweep.csv``."""

SIGNIFICANCE: Final = 0.05
"""The level of the paired sign test that tells a step behind significantly."""


@dataclass(frozen=True, slots=True)
class NoiseLevel:
    """The annotation noise an evaluation's truth was made with.

    Attributes:
        task: The truth's task.
        boundary: The truth's ``parameters.noise.boundary``: the std (s) of the moves of
            the labels' boundaries; 0.0 for a truth that records no noise.
    """

    task: str
    boundary: float


def summary_steps(last: int) -> tuple[int, ...]:
    """The steps of the final figures for scenarios of ``last`` demonstrations.

    >>> summary_steps(100), summary_steps(8), summary_steps(1)
    ((1, 5, 10, 20, 50, 100), (1, 5, 8), (1,))
    """
    return (*(s for s in SUMMARY_STEPS if s < last), last)


def final_figures(scores: pd.DataFrame) -> pd.DataFrame:
    """Per method, at the steps of :func:`summary_steps`: the figures over the scenarios.

    Columns: method, step, scenarios, precision_mean, precision_std, recall_mean,
    recall_std (population std, as :func:`~pipeline.plots.evaluation.curve_statistics`),
    correct (correct learning scenarios), fp (false positives summed over the
    scenarios, entailed ones included) and entailed_fp (those of them the truth
    entails).

    >>> t = pd.DataFrame(
    ...     {
    ...         "scenario": [0, 1, 0, 1],
    ...         "step": [1, 1, 2, 2],
    ...         "method": ["apkm"] * 4,
    ...         "precision": [0.5, 1.0, 1.0, 1.0],
    ...         "recall": [1.0] * 4,
    ...         "correct_scenario": [False, True, True, True],
    ...         "fp": [2, 0, 1, 0],
    ...         "entailed_fp": [1, 0, 1, 0],
    ...     }
    ... )
    >>> f = final_figures(t)
    >>> [f[c].tolist() for c in ("step", "precision_mean", "correct", "fp", "entailed_fp")]
    [[1, 2], [0.75, 1.0], [1, 2], [2, 1], [1, 1]]
    """
    steps = summary_steps(int(scores["step"].max()))
    stats = curve_statistics(scores)
    fps = scores.groupby(["method", "step"], sort=True)[["fp", "entailed_fp"]].sum()
    merged = stats.merge(fps.reset_index(), on=["method", "step"])
    merged = merged[merged["step"].isin(steps)].reset_index(drop=True)
    merged[["fp", "entailed_fp"]] = merged[["fp", "entailed_fp"]].astype(int)
    return merged[list(SUMMARY_COLUMNS[1:])]


def noise_level(run: EvaluationRun) -> NoiseLevel | None:
    """The noise level of an evaluation: its truth's task and boundary sigma.

    The truth is the file ``evaluation.json`` records, its path taken from the
    evaluation's folder, else (earlier versions) from the working folder. A truth
    missing at both, or
    changed since the evaluation (its sha256 differs), gives no noise level: it need
    not be the one evaluated against.

    Raises:
        InputError: The truth is unreadable, or its ``parameters.noise.boundary`` is not
            a number.
    """
    recorded = run.run["truth"]
    path = locate_recorded(str(recorded["path"]), run.folder / RUN_FILE)
    if path is None or not path.is_file() or sha256_of(path) != recorded["sha256"]:
        return None
    truth = read_truth(path)
    return NoiseLevel(truth.task, truth.boundary_noise)


def sign_test(worse: int, better: int) -> float:
    """One-sided p-value that a method is worse, from paired scenarios: the sign test.

    ``worse`` and ``better`` count the scenarios in which it scored below and above the
    other method (ties tell nothing and are left out). For correct scenarios this is
    McNemar's exact test.

    >>> sign_test(1, 0), sign_test(5, 0), round(sign_test(6, 1), 4), sign_test(0, 0)
    (0.5, 0.03125, 0.0625, 1.0)
    """
    if worse + better == 0:
        return 1.0
    from scipy.stats import binomtest  # noqa: PLC0415 - scipy.stats' import is slow

    return float(binomtest(worse, worse + better, 0.5, alternative="greater").pvalue)


COMPARISON_COLUMNS: Final = (
    "dataset",
    "measure",
    "method",
    "other",
    "steps",
    "ahead",
    "level",
    "behind",
    "significantly_ahead",
    "significantly_behind",
)
"""The columns of ``comparison.csv``: one method against the other, step by step."""

_MEASURES: Final = {"precision": "precision", "recall": "recall", "correct": "correct_scenario"}
"""Each measure compared, and its column of the score table."""


_BEHIND_COLUMNS: Final = (
    "behind_recall",
    "behind_correct",
    "significantly_behind_recall",
    "significantly_behind_correct",
)


def method_comparison(scores: pd.DataFrame) -> pd.DataFrame:
    """The first of the two methods evaluated against the second, at every step.

    Per measure (precision, recall, correct scenarios): at how many steps the method's
    mean over the scenarios (for correct scenarios, their share) is above the other's,
    level with it (within 1e-12) or below it (``ahead``, ``level``, ``behind``); and at
    how many of the steps ahead or behind significantly so, by the paired sign test
    over the scenarios (:func:`sign_test`, p below :data:`SIGNIFICANCE`). Each step is
    tested on its own: with many steps, a few would come out significant by chance
    alone. Columns :data:`COMPARISON_COLUMNS` but ``dataset``; no rows unless exactly
    two methods were evaluated.

    >>> t = pd.DataFrame(
    ...     {
    ...         "scenario": [0, 1, 0, 1] * 2,
    ...         "step": [1, 1, 1, 1, 2, 2, 2, 2],
    ...         "method": ["a", "a", "b", "b"] * 2,
    ...         "precision": [1.0] * 8,
    ...         "recall": [0.5, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0],
    ...         "correct_scenario": [True, True, True, True, False, True, True, True],
    ...     }
    ... )
    >>> c = method_comparison(t)
    >>> c[["measure", "ahead", "level", "behind", "significantly_behind"]].values.tolist()
    [['precision', 0, 2, 0, 0], ['recall', 0, 1, 1, 0], ['correct', 0, 1, 1, 0]]
    """
    methods = sorted(set(scores["method"]))
    columns = list(COMPARISON_COLUMNS[1:])
    if len(methods) != 2:  # noqa: PLR2004 - one method against the other
        return pd.DataFrame(columns=columns)
    first, second = methods
    paired = scores.pivot_table(
        index=["step", "scenario"], columns="method", values=list(_MEASURES.values())
    )
    steps = paired.groupby(level="step")
    rows = []
    for measure, column in _MEASURES.items():
        counts = dict.fromkeys(columns[4:], 0)
        for _, step in steps:
            values = cast("pd.DataFrame", step[column])  # scenarios x methods
            mine, theirs = values[first].mean(), values[second].mean()
            if abs(mine - theirs) <= 1e-12:  # noqa: PLR2004 - rounding, not a difference
                counts["level"] += 1
                continue
            worse = int((values[first] < values[second]).sum())
            better = int((values[first] > values[second]).sum())
            side = "ahead" if mine > theirs else "behind"
            counts[side] += 1
            p = sign_test(better, worse) if side == "ahead" else sign_test(worse, better)
            counts[f"significantly_{side}"] += p < SIGNIFICANCE
        rows.append(
            {"measure": measure, "method": first, "other": second, "steps": len(steps), **counts}
        )
    return pd.DataFrame(rows, columns=columns)


def steps_behind(scores: pd.DataFrame, compared: pd.DataFrame | None = None) -> pd.DataFrame:
    """Per method: at how many steps it is behind the other in recall and correct scenarios.

    Read off ``compared``, the :func:`method_comparison` of ``scores`` (computed when
    not given) (``behind_recall``, ``behind_correct``, and
    ``significantly_behind_recall``, ``significantly_behind_correct``); zeros for a
    method evaluated alone.

    >>> t = pd.DataFrame(
    ...     {
    ...         "scenario": [0, 1, 0, 1] * 2,
    ...         "step": [1, 1, 1, 1, 2, 2, 2, 2],
    ...         "method": ["a", "a", "b", "b"] * 2,
    ...         "precision": [1.0] * 8,
    ...         "recall": [0.5, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0],
    ...         "correct_scenario": [True, True, True, True, False, True, True, True],
    ...     }
    ... )
    >>> steps_behind(t).set_index("method").loc["a"].tolist()  # 2 scenarios: never significant
    [1, 1, 0, 0]
    """
    if compared is None:
        compared = method_comparison(scores)
    measures = {r["measure"]: r for r in compared.to_dict("records")}
    rows = []
    for method in sorted(set(scores["method"])):
        row: dict[str, object] = {"method": method}
        for kind in ("recall", "correct"):
            behind = significantly = 0
            if (r := measures.get(kind)) is not None:
                mine = r["method"] == method  # the comparison's side, or the other's
                behind = int(r["behind"] if mine else r["ahead"])
                significant = r["significantly_behind"] if mine else r["significantly_ahead"]
                significantly = int(significant)
            row[f"behind_{kind}"], row[f"significantly_behind_{kind}"] = behind, significantly
        rows.append(row)
    return pd.DataFrame(rows, columns=["method", *_BEHIND_COLUMNS])


def _last_step(scores: pd.DataFrame, compared: pd.DataFrame | None) -> pd.DataFrame:
    """Per method, the figures of the last step (:func:`curve_statistics`).

    With the steps, over all steps, at which the method is behind another one, and
    significantly so (:func:`steps_behind`, from ``compared`` when given).
    """
    stats = curve_statistics(scores[scores["step"] == scores["step"].max()])
    stats = stats.merge(steps_behind(scores, compared), on="method", how="left")
    return stats.assign(correct_share=100.0 * stats["correct"] / stats["scenarios"])


def noise_sweep(
    runs: Sequence[EvaluationRun], comparisons: Sequence[pd.DataFrame] | None = None
) -> pd.DataFrame:
    """The noise sweeps of the tasks evaluated at two or more boundary sigmas.

    One row per such evaluation (:func:`noise_level`) and method, at the evaluation's
    last step, sorted by task and boundary (evaluations of one task and sigma in the
    order given), then method. Columns: task, boundary (s), method, demos (the last step),
    scenarios, precision_mean, precision_std, recall_mean, recall_std (over the
    scenarios, ddof 0, as :func:`~pipeline.plots.evaluation.curve_statistics`) and
    correct_share (percent of the scenarios that are correct learning scenarios), and
    behind_recall and behind_correct: at how many of all the steps the method's mean
    recall, or its number of correct scenarios, is below another method's, and
    significantly_behind_recall and significantly_behind_correct: at how many of those
    significantly (:func:`steps_behind`; ``comparisons``, each run's
    :func:`method_comparison` in order, spares computing them again). Empty when no task
    has two sigmas; one evaluation reads no truth.

    Raises:
        InputError: As :func:`noise_level`.
    """
    levels = [noise_level(r) for r in runs] if len(runs) > 1 else []
    sigmas: dict[str, set[float]] = {}
    for level in levels:
        if level is not None:
            sigmas.setdefault(level.task, set()).add(level.boundary)
    swept = sorted(
        ((level.task, level.boundary, i) for i, level in enumerate(levels) if level is not None),
        key=lambda item: (item[0], item[1]),
    )
    parts = [
        _last_step(runs[i].table, None if comparisons is None else comparisons[i]).assign(
            task=task, boundary=boundary
        )
        for task, boundary, i in swept
        if len(sigmas[task]) > 1
    ]
    if not parts:
        return pd.DataFrame(columns=list(NOISE_COLUMNS))
    rows = pd.concat(parts, ignore_index=True).rename(columns={"step": "demos"})
    return rows[list(NOISE_COLUMNS)]
