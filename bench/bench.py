"""The performance benchmark of ttm-pipe: ``make bench`` (fits, learning steps, quality, memory).

Run from the repository's root once the keypoint tables exist (``make bench`` builds
them first)::

    make bench                 # the whole benchmark: 10-20 minutes on 2 cores
    BENCH_QUICK=1 make bench   # shrunk to iterate on (20 steps, 3 corpus draws): 2 minutes
    BENCH_FULL=1 make bench    # (b)'s scikit-learn reference at every step: 30 minutes more

It prints a plain-text report on stdout (:mod:`report`), writes its figures to
``build/bench/bench.json`` and shows progress on stderr. Every timing is wall time in
this process with one BLAS/OpenMP thread (threadpoolctl), both fitters alike; the load
average is recorded as each section starts, since other work may share the cores. Only
the scikit-learn fits of the quality corpus, which are compared, not timed, run in
worker processes.

- (a) The APKM fit of motor_disassembly (:func:`~pipeline.model.apkm.fit_apkm`), batched
  and scikit-learn; the fitter calls are timed alone (:class:`instruments.TimedMap`),
  the keypoint differences apart.
- (b) Learning scenario 0 of motor_disassembly, a
  :class:`~pipeline.model.evaluation.learning.Learner` driven step by step (fit, infer and score of
  both methods after each demonstration, its parts timed where it calls them:
  :func:`instruments.instrumented`): warm-started batched fits against scikit-learn's
  cold ones, the latter measured at every 10th step and extrapolated unless
  ``BENCH_FULL`` is set; and what each reuse of the learner saves.
- (c) The batched fits against scikit-learn's (:mod:`quality`): on a corpus of
  benchmark draws and random sets, and on the warm-started fits of (b).
- (d) Peak memory.
- (e) Scale and determinism (:mod:`scale`): 10,000 synthetic motor disassembly
  demonstrations through extract, fit and infer, twice (``fit --jobs`` 1, then 2), each
  stage's time and peak memory, and whether the two runs give the same bytes.
- (f) to (h), whole commands, each its own process (:mod:`whole`): start-up, ``fit``
  against ``fit --fitter sklearn``, and the paper's motor evaluation against its
  ``--cold`` tables.
- (i) A task as wide as real ones (:mod:`wide`): 43 actions, 60 demonstrations, fit and
  infer whole process.

The report ends with the performance issue's targets, each against this run's figure.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import time
from collections import Counter, defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from functools import partial
from importlib.metadata import version
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray
from rich.progress import Progress
from threadpoolctl import threadpool_limits

from instruments import Stopwatch, TimedMap, instrumented
from pipeline.errors import PipelineError
from pipeline.io.atomic import atomic_output
from pipeline.io.keypoints import read_keypoints
from pipeline.io.truth import read_truth
from pipeline.model.apkm import fit_apkm
from pipeline.model.differences import keypoint_differences
from pipeline.model.evaluation.learning import (
    Learner,
    LearningConfig,
    Prepared,
    prepare,
    scenario_order,
)
from pipeline.model.evaluation.scoring import score, truth_closure
from pipeline.model.evaluation.truth import Truth, normalise
from pipeline.model.mixture import Mixture, MixtureConfig, fit_each
from pipeline.model.mixture.batched import fit_mixtures
from pipeline.model.timebase import NS_PER_S
from pipeline.stages.fit import DEFAULT_IGNORE
from pipeline.stages.parallel import default_jobs, parallel_map
from pipeline.stages.progress import progress_bar
from quality import (
    BARS,
    LABELLED,
    LABELLED_DRAWS,
    QUICK_LABELLED_DRAWS,
    Compared,
    fit_chunk,
    labelled,
    random_sets,
)
from report import render
from scale import DEMOS, QUICK_DEMOS, bench_scale
from whole import bench_evaluation, bench_fit_whole, bench_startup
from wide import bench_wide

FloatArray = NDArray[np.float64]
Pair = tuple[str, str]

COMMAND: Final = "make bench"
BUILD: Final = Path("build")
SAMPLE_LOGS: Final = Path("sample_logs")
OUTPUT: Final = BUILD / "bench" / "bench.json"
MOTOR: Final = "motor_disassembly"
DATASETS: Final = (MOTOR, "pouring", "muesli")
SEED: Final = 0  # of the scenario orders; (b) is scenario 0
STEPS: Final = 100  # demonstrations of (b)'s scenario
QUICK_STEPS: Final = 20
SAMPLE_EVERY: Final = 10  # (b)'s reference runs on every 10th step
CORPUS_DRAWS: Final = (1, 2, 3, 5, 8, 13, 21, 34, 55, 89, 144, 216)  # first n demonstrations
QUICK_DRAWS: Final = (1, 3, 8)
RANDOM_SETS: Final = 200
QUICK_RANDOM_SETS: Final = 40
RANDOM_SEED: Final = 20240517
FIT_REPEATS: Final = 3  # of (a)'s batched fit, a second each: the median is reported
TARGET_RATIO: Final = 30.0  # (a), issue 5
SKLEARN_CHUNK: Final = 200  # sets per worker task in (c)


@dataclass(frozen=True, slots=True)
class Settings:
    """What this run measures: ``BENCH_QUICK`` and ``BENCH_FULL`` (set, not ``0``: on)."""

    quick: bool
    full: bool

    @classmethod
    def from_environment(cls) -> Settings:
        """Read the two switches."""
        on = {name: os.environ.get(name, "0") not in {"", "0"} for name in ("QUICK", "FULL")}
        return cls(quick=on["QUICK"], full=on["FULL"])

    @property
    def command(self) -> str:
        """The command that reproduces this run."""
        switches = [f"BENCH_{n}=1" for n, on in (("QUICK", self.quick), ("FULL", self.full)) if on]
        return " ".join([*switches, COMMAND])

    @property
    def steps(self) -> int:
        """Demonstrations of (b)'s scenario."""
        return QUICK_STEPS if self.quick else STEPS

    @property
    def draws(self) -> tuple[int, ...]:
        """The corpus's numbers of demonstrations (capped at each dataset's)."""
        return QUICK_DRAWS if self.quick else CORPUS_DRAWS

    @property
    def random_sets(self) -> int:
        """The corpus's random sets."""
        return QUICK_RANDOM_SETS if self.quick else RANDOM_SETS

    def sampled(self) -> tuple[int, ...]:
        """The steps (b)'s reference is measured at."""
        every = 1 if self.full else SAMPLE_EVERY
        return tuple(range(every, self.steps + 1, every))


@dataclass(frozen=True)
class Dataset:
    """A benchmark's observations, as the fit stage reads them, cut per demonstration."""

    name: str
    demo: list[str]
    action: list[str]
    start: FloatArray
    end: FloatArray
    prepared: Prepared
    truth: Truth
    closure: dict[Pair, int]

    @classmethod
    def load(cls, name: str) -> Dataset:
        """Read ``build/<name>/keypoints.parquet`` and ``sample_logs/<name>/truth.json``.

        Raises:
            InputError: A file is missing or invalid.
        """
        table = read_keypoints(BUILD / name / "keypoints.parquet")
        ignored = set(DEFAULT_IGNORE)
        table = table[~(table["verb"].isin(ignored) | table["action"].isin(ignored))]
        # As fit_table: times from each demonstration's first start, in integer ns first.
        origin = table.groupby("demo_id")["start_ns"].transform("min")
        start = ((table["start_ns"] - origin).to_numpy(np.int64) / NS_PER_S).astype(np.float64)
        end = ((table["end_ns"] - origin).to_numpy(np.int64) / NS_PER_S).astype(np.float64)
        demo = table["demo_id"].astype(str).tolist()
        action = table["action"].astype(str).tolist()
        truth = read_truth(SAMPLE_LOGS / name / "truth.json")
        closure = truth_closure(
            truth.actions, [normalise(c.a1, c.relation, c.a2) for c in truth.sttcs]
        )
        prepared = prepare(demo, action, start, end)
        return cls(name, demo, action, start, end, prepared, truth, closure)

    def order(self, steps: int) -> tuple[int, ...]:
        """Scenario 0's first ``steps`` demonstrations (all, if it has fewer)."""
        available = len(self.prepared.demos)
        return scenario_order(available, min(steps, available), seed=SEED, scenario=0)


def merged(prepared: Prepared, indices: Iterable[int]) -> Prepared:
    """The demonstrations ``indices`` as one, each pair's blocks joined in that order.

    A :class:`Learner` that adds it holds the samples, in their order, of one that added
    the demonstrations one by one.

    >>> p = prepare(["d", "d", "e", "e"], ["a", "b"] * 2, np.array([0.0, 2, 0, 1]), np.ones(4) * 3)
    >>> merged(p, [1, 0]).blocks[0]["a", "b"][0].tolist()  # ss of demonstration e, then d
    [-1.0, -2.0]
    """
    joined: dict[Pair, list[FloatArray]] = {}
    actions: set[str] = set()
    for i in indices:
        actions |= prepared.actions[i]
        for pair, block in prepared.blocks[i].items():
            joined.setdefault(pair, []).append(block)
    blocks = {pair: np.concatenate(parts, axis=1) for pair, parts in sorted(joined.items())}
    return Prepared(("merged",), (blocks,), (frozenset(actions),))


# --- (a) -------------------------------------------------------------------------------


def bench_fit(motor: Dataset) -> dict[str, Any]:
    """(a): fit_apkm of the whole table with each fitter; the fit alone and end to end."""
    start = time.perf_counter()
    differences = keypoint_differences(motor.demo, motor.action, motor.start, motor.end)
    found: dict[str, Any] = {
        "dataset": motor.name,
        "demos": len(motor.prepared.demos),
        "pairs": len(differences),
        "sets": 4 * len(differences),
        "differences_s": time.perf_counter() - start,
        "target_ratio": TARGET_RATIO,
    }
    for name, fitter, repeats in (
        ("batched", fit_mixtures, FIT_REPEATS),
        ("sklearn", fit_each, 1),
    ):
        runs = []
        for _ in range(repeats):
            mapper = TimedMap()
            wall, cpu = time.perf_counter(), time.process_time()
            fit_apkm(motor.demo, motor.action, motor.start, motor.end, fitter=fitter, map=mapper)
            wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
            runs.append({"fit_s": mapper.seconds, "fit_apkm_s": wall, "cpu_s": cpu})
        runs.sort(key=lambda r: r["fit_s"])
        found[name] = {**runs[len(runs) // 2], "runs_fit_s": [r["fit_s"] for r in runs]}
    found["ratio"] = found["sklearn"]["fit_s"] / found["batched"]["fit_s"]
    found["ratio_fit_apkm"] = found["sklearn"]["fit_apkm_s"] / found["batched"]["fit_apkm_s"]
    return found


# --- (b) -------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class StepTimes:
    """Wall time of one learning step (s), by the calls the learner makes."""

    step: int
    fit: float
    degrees: float  # fuzzy Allen degrees of the grown pairs
    assign: float  # assign_sttcs of both methods (greedy, path-consistent)
    subtasks_scoring: float  # find_subtasks and score, both methods
    other: float  # symbolic counts, sample bookkeeping, the constraint objects

    @property
    def total(self) -> float:
        """The whole step."""
        return self.fit + self.degrees + self.assign + self.subtasks_scoring + self.other


@dataclass
class Run:
    """A learner's steps: times, scores, the fits of some steps, how sets were fitted."""

    steps: list[StepTimes] = field(default_factory=list)
    scores: dict[int, dict[str, dict[str, Any]]] = field(default_factory=dict)
    fits: dict[int, dict[Pair, list[Mixture]]] = field(default_factory=dict)
    samples: dict[int, dict[Pair, FloatArray]] = field(default_factory=dict)
    plans: Counter[str] = field(default_factory=Counter)

    def total(self, part: str = "total") -> float:
        """A part summed over the steps (s)."""
        return float(sum(getattr(s, part) for s in self.steps))

    def figures(self) -> dict[str, Any]:
        """The run as plain values."""
        parts = ("fit", "degrees", "assign", "subtasks_scoring", "other", "total")
        return {
            "total_s": self.total(),
            "parts_s": {p: self.total(p) for p in parts},
            "plans": dict(self.plans),
            "per_step_s": [{**asdict(s), "total": s.total} for s in self.steps],
            "final_scores": self.scores[max(self.scores)],
        }


def _step(
    learner: Learner, index: int, data: Dataset, watch: Stopwatch, step: int
) -> tuple[StepTimes, dict[str, dict[str, Any]]]:
    """Add demonstration ``index``, infer and score every method: the times and scores."""
    watch.lap()
    start = time.perf_counter()
    learner.add(index)
    added = time.perf_counter()
    models = {m: learner.constraints(m) for m in learner.config.methods}
    inferred = time.perf_counter()
    scores = {m: score(model, data.truth, closure=data.closure) for m, model in models.items()}
    scored = time.perf_counter()
    lap = watch.lap()
    add_rest = added - start - lap["fit"] - lap["degrees"]
    infer_rest = inferred - added - lap["assign"] - lap["subtasks"]
    subtasks_scoring = lap["subtasks"] + scored - inferred
    times = StepTimes(
        step, lap["fit"], lap["degrees"], lap["assign"], subtasks_scoring, add_rest + infer_rest
    )
    row: dict[str, dict[str, Any]] = {
        m: {"precision": s.precision, "recall": s.recall, "correct_scenario": s.correct_scenario}
        for m, s in scores.items()
    }
    return times, row


def _drive(
    data: Dataset, order: Sequence[int], config: LearningConfig, keep: set[int], progress: Progress
) -> Run:
    run, watch = Run(), Stopwatch()
    how = "warm" if config.warm_start else "cold"
    task = progress.add_task(f"(b) {data.name}: batched, {how}", total=len(order))
    with instrumented(watch, run.plans):
        learner = Learner(data.prepared, config)  # inside: it makes its (timed) assigners
        for step, index in enumerate(order, start=1):
            times, run.scores[step] = _step(learner, index, data, watch, step)
            run.steps.append(times)
            if step in keep:
                grown = data.prepared.blocks[index]
                run.fits[step] = {p: list(learner.mixtures(*p).values()) for p in grown}
            progress.advance(task)
    return run


def run_reference(
    data: Dataset, order: Sequence[int], steps: Sequence[int], progress: Progress
) -> Run:
    """The reference learner (scikit-learn, cold) at ``steps`` of ``order`` only.

    Step t is a fresh learner given the first t demonstrations as one (:func:`merged`,
    not timed): it fits every pair seen so far with scikit-learn, which is what the
    reference refits at step t where every pair grows at every step, as on the bundled
    benchmarks (``unchanged_sets`` in (b)). Its inference and scoring are the learner's.
    """
    run, watch = Run(), Stopwatch()
    config = LearningConfig(fitter=watch.wrap("fit", fit_each))
    task = progress.add_task(f"(b) {data.name}: scikit-learn", total=len(steps))
    for step in steps:
        joined = merged(data.prepared, order[:step])
        learner = Learner(joined, config)
        with instrumented(watch, run.plans):
            times, run.scores[step] = _step(learner, 0, data, watch, step)
        run.steps.append(times)
        grown = data.prepared.blocks[order[step - 1]]
        run.fits[step] = {p: list(learner.mixtures(*p).values()) for p in grown}
        run.samples[step] = {p: joined.blocks[0][p] for p in grown}
        progress.advance(task)
    return run


def unchanged_shares(prepared: Prepared, order: Sequence[int]) -> list[float]:
    """Per step, the share of the sets seen so far that get no new samples (not refitted).

    The learner refits the pairs the new demonstration holds, all four sets of each.

    >>> p = prepare(["d", "d", "e", "e", "e"], ["a", "b", "a", "b", "c"], np.zeros(5), np.ones(5))
    >>> [round(share, 3) for share in unchanged_shares(p, [1, 0])]  # e: 3 pairs, then d: 1
    [0.0, 0.667]
    """
    seen: set[Pair] = set()
    shares = []
    for index in order:
        grown = set(prepared.blocks[index])
        seen |= grown
        shares.append(1.0 - len(grown) / len(seen) if seen else 0.0)
    return shares


def differences_every_step(data: Dataset, order: Sequence[int], progress: Progress) -> float:
    """Seconds keypoint_differences takes if redone at each step for the demos seen so far."""
    demos, actions = np.asarray(data.demo), np.asarray(data.action)
    rows_of = [np.flatnonzero(demos == d) for d in data.prepared.demos]
    task = progress.add_task("(b) differences from scratch", total=len(order))
    seconds = 0.0
    for step in range(1, len(order) + 1):
        rows = np.sort(np.concatenate([rows_of[i] for i in order[:step]]))
        demo, action = demos[rows].tolist(), actions[rows].tolist()
        start = time.perf_counter()
        keypoint_differences(demo, action, data.start[rows], data.end[rows])
        seconds += time.perf_counter() - start
        progress.advance(task)
    return seconds


def bench_learning(
    datasets: Mapping[str, Dataset], settings: Settings, progress: Progress
) -> tuple[dict[str, Any], Run, Run]:
    """(b): ours, the reference, warm against cold, and what the learner reuses."""
    motor = datasets[MOTOR]
    order, sampled = motor.order(settings.steps), settings.sampled()
    ours = _drive(motor, order, LearningConfig(), set(sampled), progress)
    reference = run_reference(motor, order, sampled, progress)
    cold = _drive(motor, order, LearningConfig(warm_start=False), set(), progress)
    start = time.perf_counter()
    prepare(motor.demo, motor.action, motor.start, motor.end)
    prepare_s = time.perf_counter() - start
    extrapolated = reference.total() * settings.steps / len(sampled)
    ours_sampled = sum(s.total for s in ours.steps if s.step in sampled)
    shares = {}
    for name, data in datasets.items():
        per_step = unchanged_shares(data.prepared, data.order(settings.steps))
        shares[name] = {
            "steps": len(per_step),
            "mean": float(np.mean(per_step)),
            "max": max(per_step),
        }
    found = {
        "dataset": MOTOR,
        "seed": SEED,
        "scenario": 0,
        "steps": settings.steps,
        "sampled_steps": list(sampled),
        "full_command": f"BENCH_FULL=1 {COMMAND}",
        "ours": ours.figures(),
        "reference": {**reference.figures(), "extrapolated_total_s": extrapolated},
        "ratio": extrapolated / ours.total(),
        "ours_at_sampled_steps_s": ours_sampled,
        "ratio_at_sampled_steps": reference.total() / ours_sampled,
        "same_apkm_scores_at_sampled_steps": sum(
            ours.scores[t]["apkm"] == reference.scores[t]["apkm"] for t in sampled
        ),
        "cold": cold.figures(),
        "warm_vs_cold_ratio": cold.total() / ours.total(),
        "warm_vs_cold_fit_ratio": cold.total("fit") / ours.total("fit"),
        "unchanged_sets": shares,
        "prepare_s": prepare_s,
        "differences_every_step_s": differences_every_step(motor, order, progress),
    }
    return found, ours, reference


# --- (c) -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Draw:
    """The sample sets of all pairs of a dataset's first ``demos`` demonstrations."""

    source: str
    demos: int
    pairs: list[Pair]
    samples: list[FloatArray]  # per pair, (4, m) in KEYPOINTS order

    def sets(self) -> list[FloatArray]:
        """The four sets of each pair, one after the other."""
        return [x for s in self.samples for x in s]


def bench_quality(
    datasets: Mapping[str, Dataset],
    settings: Settings,
    ours: Run,
    reference: Run,
    progress: Progress,
) -> dict[str, Any]:
    """(c): the corpus fitted by both fitters, and (b)'s warm fits at its measured steps."""
    config = MixtureConfig()
    draws = []
    for name, data in datasets.items():
        for n in sorted({min(n, len(data.prepared.demos)) for n in settings.draws}):
            blocks = merged(data.prepared, range(n)).blocks[0]
            draws.append(Draw(name, n, sorted(blocks), [blocks[p] for p in sorted(blocks)]))
    clean = len(draws)  # the draws of the clean benchmarks come first
    for name in LABELLED:
        prepared = labelled(name, BUILD)
        labelled_draws = QUICK_LABELLED_DRAWS if settings.quick else LABELLED_DRAWS
        for n in sorted({min(n, len(prepared.demos)) for n in labelled_draws}):
            blocks = merged(prepared, range(n)).blocks[0]
            draws.append(Draw(name, n, sorted(blocks), [blocks[p] for p in sorted(blocks)]))
    loose = random_sets(np.random.default_rng(RANDOM_SEED), settings.random_sets)
    task = progress.add_task("(c) corpus: batched", total=len(draws) + 1)
    batched: list[Mixture] = []
    for sets in [*(d.sets() for d in draws), loose]:
        batched.extend(fit_mixtures(sets, config))
        progress.advance(task)
    every = [x for d in draws for x in d.sets()] + loose
    chunks = [every[i : i + SKLEARN_CHUNK] for i in range(0, len(every), SKLEARN_CHUNK)]
    task = progress.add_task("(c) corpus: scikit-learn", total=len(every))
    fitted = parallel_map(default_jobs())(
        partial(fit_chunk, config),
        chunks,
        on_result=lambda i, _: progress.advance(task, len(chunks[i])),
    )
    sklearn = [m for chunk, _ in fitted for m in chunk]
    by_source: dict[str, list[Compared]] = defaultdict(list)
    first = 0
    for d in draws:
        fours = range(first, first + 4 * len(d.pairs), 4)
        by_source[d.source].append(
            Compared.of_pairs(
                d.pairs,
                d.samples,
                [batched[i : i + 4] for i in fours],
                [sklearn[i : i + 4] for i in fours],
            )
        )
        first += 4 * len(d.pairs)
    by_source["random"].append(Compared.of_sets(loose, batched[first:], sklearn[first:]))
    warm = [
        Compared.of_pairs(
            list(fits),
            [reference.samples[t][p] for p in fits],
            [ours.fits[t][p] for p in fits],
            list(fits.values()),
        )
        for t, fits in sorted(reference.fits.items())
    ]
    return {
        "bars": BARS,
        "draws": {name: sorted({d.demos for d in draws if d.source == name}) for name in datasets},
        "random_sets": settings.random_sets,
        "corpus": Compared.joined(
            c for source, parts in by_source.items() if source not in LABELLED for c in parts
        ).figures(),
        "labelled": Compared.joined(
            c for source, parts in by_source.items() if source in LABELLED for c in parts
        ).figures(),
        "labelled_draws": sorted({d.demos for d in draws[clean:]}),
        "by_source": {s: Compared.joined(parts).figures() for s, parts in by_source.items()},
        "warm": {**Compared.joined(warm).figures(), "steps": sorted(reference.fits)},
        "sklearn_worker_peak_kib": max(peak for _, peak in fitted),
    }


# --- the run ---------------------------------------------------------------------------


def _git(git: str, *args: str) -> str:
    found = subprocess.run([git, *args], capture_output=True, text=True, check=True)  # noqa: S603 - git, our arguments
    return found.stdout.strip()


def _revision() -> str:
    """The commit measured, and whether pipeline/ differs from it."""
    git = shutil.which("git")
    if git is None:
        return "unknown"
    try:
        commit = _git(git, "rev-parse", "--short", "HEAD")
        dirty = _git(git, "status", "--porcelain", "--", "pipeline")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return f"{commit} with uncommitted changes in pipeline/" if dirty else commit


def machine() -> dict[str, Any]:
    """What the figures were measured on (the load average is added as sections start)."""
    return {
        "cores": os.cpu_count(),
        "cores_usable": default_jobs(),
        "load_average": {},
        "python": platform.python_version(),
        "numpy": version("numpy"),
        "scikit-learn": version("scikit-learn"),
        "ttm-pipe": version("ttm-pipe"),
        "revision": _revision(),
        "date": datetime.now(tz=UTC).isoformat(timespec="seconds"),
    }


def main() -> int:
    """Run every section, write ``build/bench/bench.json``, print the report."""
    began = time.perf_counter()
    settings = Settings.from_environment()
    figures: dict[str, Any] = {"command": settings.command, "settings": asdict(settings)}
    figures["machine"] = machine()
    load = figures["machine"]["load_average"]  # 1-minute, as each section starts
    try:
        datasets = {name: Dataset.load(name) for name in DATASETS}
    except PipelineError as err:
        sys.stderr.write(f"error: {err} (`{COMMAND}` builds the keypoint tables first)\n")
        return 2
    with threadpool_limits(1), progress_bar() as progress:  # type: ignore[no-untyped-call]
        load["(a)"] = os.getloadavg()[0]
        task = progress.add_task(f"(a) fit {MOTOR}", total=None)
        figures["a"] = bench_fit(datasets[MOTOR])
        progress.remove_task(task)
        load["(b)"] = os.getloadavg()[0]
        figures["b"], ours, reference = bench_learning(datasets, settings, progress)
        load["(c)"] = os.getloadavg()[0]
        figures["c"] = bench_quality(datasets, settings, ours, reference, progress)
        load["(e)"] = os.getloadavg()[0]
        demos = QUICK_DEMOS if settings.quick else DEMOS
        task = progress.add_task(f"(e) {demos} demonstrations, twice", total=None)
        figures["e"] = bench_scale(settings.quick)
        progress.remove_task(task)
        for key, name, measure in (
            ("f", "start-up", bench_startup),
            ("g", "fit, whole process", bench_fit_whole),
            ("h", "the motor evaluation", bench_evaluation),
            ("i", "the 43-action task", lambda _quick: bench_wide()),
        ):
            load[f"({key})"] = os.getloadavg()[0]
            task = progress.add_task(f"({key}) {name}", total=None)
            figures[key] = measure(settings.quick)
            progress.remove_task(task)
    load["end"] = os.getloadavg()[0]
    figures["d"] = {
        "self_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
        "children_kib": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss,
        "worker_kib": figures["c"]["sklearn_worker_peak_kib"],
    }
    figures["runtime_s"] = time.perf_counter() - began
    figures["output"] = str(OUTPUT)
    with atomic_output(OUTPUT) as tmp:
        tmp.write_text(json.dumps(figures, indent=1) + "\n", encoding="utf-8")
    sys.stdout.write("\n".join(render(figures)) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
