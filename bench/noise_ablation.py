"""What each change of the learner does under label noise: ``make noise-ablation``.

On every benchmark of ``sample_logs/`` (clean and noisy), with all its demonstrations,
the APKM method is run with the point degrees of the paper and with each of this
project's changes added in turn (the last, ``scaled``, is the package's own degrees),
and both methods with the paper's subtasks (the components of atomic STTCs alone) and
with this project's (pairs not ordered apart tie subtasks too), at tau 0.95 (the former
default) and 0.9 (the current one). Each variant is scored against the benchmark's
truth; the table sums its false negatives and false positives and counts the benchmarks
whose subtasks and precedences are right, over the clean benchmarks and over the noisy
ones with boundary noise up to 0.2 s, and at 0.3 s apart.

The paper's point degrees are written out here, apart from
:mod:`pipeline.model.relations.fuzzy`, since the package no longer computes them: components
whose mean lies inside the margin are dropped and their weight goes to ``equals``; the
others are integrated over the whole line.

Run from the repository's root after ``make accuracy`` has fitted every benchmark::

    .venv/bin/python bench/noise_ablation.py   # about a minute; the table on stdout
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.special import ndtr

from pipeline.io.apkm import read_apkm
from pipeline.io.truth import read_truth
from pipeline.model.apkm import APKM, PairModel
from pipeline.model.constraints.inference import assign_sttcs, find_subtasks, pair_degrees
from pipeline.model.constraints.task import PairDegrees, TaskConstraints
from pipeline.model.evaluation.scoring import score
from pipeline.model.evaluation.truth import Truth
from pipeline.model.mixture import Mixture
from pipeline.model.relations.allen import KEYPOINTS, RELATIONS, Relation, point_conditions
from pipeline.model.relations.fuzzy import point_degrees

EPS = 0.1
ROOT = Path(__file__).resolve().parent.parent

Degrees = Callable[[APKM], list[PairDegrees]]


def paper_point(m: Mixture, eps: float) -> dict[str, float]:
    """The paper's point degrees: margin components dropped, whole line."""
    kept = np.where(np.abs(m.means) > eps, m.weights, 0.0)
    before = float(np.sum(kept * ndtr((-eps - m.means) / m.stds)))
    after = float(np.sum(kept * ndtr((m.means - eps) / m.stds)))
    before, after = min(before, 1.0), min(after, 1.0)  # weights sum to 1 up to rounding
    return {"before": before, "equals": max(0.0, 1.0 - before - after), "after": after}


def ours_point(
    *, cut: bool, frames: bool, apkm: APKM
) -> Callable[[PairModel, str], dict[str, float]]:
    """This project's point degrees, with the support cut and the frames on or off."""
    resolution = apkm.parameters.resolution if frames else 0.0

    def degrees(pair: PairModel, k: str) -> dict[str, float]:
        support = pair.support[k] if cut else None  # type: ignore[index]
        found = point_degrees(pair.mixtures[k], EPS, support, resolution)  # type: ignore[index]
        return {str(r): d for r, d in found.items()}

    return degrees


def allen(
    point: Callable[[PairModel, str], dict[str, float]], pair: PairModel
) -> dict[Relation, float]:
    """The min-conjunction over the four keypoints, every relation on the pair itself."""
    points = {k: point(pair, k) for k in KEYPOINTS}
    return {r: min(points[k][point_conditions(r)[k]] for k in KEYPOINTS) for r in RELATIONS}


def variant(name: str) -> Degrees:
    """The degrees of every pair under the named variant of the APKM method."""

    def degrees(apkm: APKM) -> list[PairDegrees]:
        def paper(pair: PairModel, k: str) -> dict[str, float]:
            return paper_point(pair.mixtures[k], EPS)  # type: ignore[index]

        cut, frames = name in {"cut", "frames"}, name == "frames"
        point = paper if name == "paper" else ours_point(cut=cut, frames=frames, apkm=apkm)
        return [
            PairDegrees(a1, a2, allen(point, apkm.pairs[a1, a2])) for a1, a2 in sorted(apkm.pairs)
        ]

    return degrees


@dataclass
class Tally:
    """Sums over a group of benchmarks."""

    fn: int = 0
    fp: int = 0
    right: int = 0
    sets: int = 0

    def __str__(self) -> str:
        """FN, FP and right structures, in columns."""
        return f"{self.fn:4d} {self.fp:4d} {self.right:3d}/{self.sets}"


def evaluate(
    degrees: list[PairDegrees], actions: tuple[str, ...], truth: Truth, tau: float, links: bool
) -> tuple[int, int, bool]:
    """FN, FP and whether subtasks and precedences are right, at ``tau``."""
    sttcs, dropped = assign_sttcs(degrees, tau)
    partition = find_subtasks(actions, sttcs, degrees if links else (), tau)
    model = TaskConstraints(
        actions, tuple(degrees), sttcs, dropped, partition.subtasks, partition.precedences, ()
    )
    result = score(model, truth)
    return result.fn, result.fp, result.correct_scenario


SMALL_NOISE = 0.2  # s: the targets hold up to this boundary noise


def main() -> None:
    """Print the table (see the module docstring)."""
    sets = [ROOT / "sample_logs" / b for b in ("pouring", "muesli", "motor_disassembly")]
    sets += sorted((ROOT / "sample_logs" / "noisy").iterdir())
    rows: dict[str, dict[str, Tally]] = {}
    for folder in sets:
        rel = folder.relative_to(ROOT / "sample_logs")
        apkm_path = ROOT / "build" / rel / "apkm.json"
        if not apkm_path.exists():
            sys.exit(f"{apkm_path}: missing; run `make accuracy` first")
        apkm, _ = read_apkm(apkm_path)
        truth = read_truth(folder / "truth.json")
        sigma = truth.boundary_noise
        group = (
            "clean" if not sigma else "noisy <= 0.2 s" if sigma <= SMALL_NOISE else "noisy 0.3 s"
        )
        actions = tuple(sorted(apkm.actions))
        methods: dict[str, list[PairDegrees]] = {
            f"apkm, {v}": variant(v)(apkm) for v in ("paper", "integrated", "cut", "frames")
        }
        # The package's own degrees: "frames" with the patterns no relation has left out.
        methods["apkm, scaled (package)"] = list(pair_degrees(apkm, EPS, "apkm"))
        methods["symbolic"] = list(pair_degrees(apkm, EPS, "symbolic"))
        for label, degrees in methods.items():
            for tau in (0.95, 0.9):
                for links in (False, True):
                    key = f"{label:22s} tau {tau:<4} {'+ links' if links else 'atomic '}"
                    fn, fp, right = evaluate(degrees, actions, truth, tau, links)
                    tally = rows.setdefault(key, {}).setdefault(group, Tally())
                    tally.fn += fn
                    tally.fp += fp
                    tally.right += right
                    tally.sets += 1
        sys.stderr.write(f"{rel}: done\n")
    groups = ("clean", "noisy <= 0.2 s", "noisy 0.3 s")
    out = [
        (
            f"load average {os.getloadavg()[0]:.2f}; per group: FN, FP, and the benchmarks "
            "whose subtasks and precedences are right"
        ),
        f"{'variant':44s} " + " ".join(f"{g:>16s}" for g in groups),
    ]
    out += [f"{k:44s} " + " ".join(f"{t[g]!s:>16s}" for g in groups) for k, t in rows.items()]
    sys.stdout.write("\n".join(out) + "\n")


if __name__ == "__main__":
    main()
