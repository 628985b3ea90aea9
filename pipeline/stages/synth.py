"""The synth stage: a task spec in, demonstrations and their ground truth out.

``synth`` enumerates the spec's valid executions, samples the demonstrations, computes
the truth, and writes into the output folder: ``<format>/`` with the recordings (one
per demonstration for bags and MCAP files), ``spec.toml`` (a copy of the spec) and
``truth.json``. Each is written to a temporary name and renamed, so writing another
format into the same folder keeps the others.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final, get_args

from pipeline.defaults import DEFAULT_EPSILON, RecordingFormat
from pipeline.errors import InfeasibleError, InputError, SpecError, UsageError
from pipeline.io import writers
from pipeline.io.atomic import atomic_directory, atomic_output
from pipeline.io.digest import sha256_of
from pipeline.io.messages import DEFAULT_TOPIC
from pipeline.io.taskspec import read_task_spec
from pipeline.io.truth import write_truth
from pipeline.limits import MAX_SYNTH_DEMOS
from pipeline.model.actions import Observation
from pipeline.model.evaluation.truth import COMMON, Truth
from pipeline.model.synthesis.executions import (
    Demonstration,
    enumerate_executions,
    sample_demonstrations,
)
from pipeline.model.synthesis.truth import task_truth
from pipeline.model.timebase import NS_PER_S
from pipeline.stages.progress import progress_bar

__all__ = ["FORMATS", "RecordingFormat", "SynthOptions", "SynthResult", "synth"]

FORMATS: Final[tuple[RecordingFormat, ...]] = get_args(RecordingFormat)

EPOCH_S: Final = 1_793_000_000  # 2026-10-26: where the recordings' clocks start
DEMO_SPACING_S: Final = 600  # one demonstration every ten minutes


@dataclass(frozen=True, slots=True)
class SynthOptions:
    """Parameters of the synth stage.

    Attributes:
        demos: Number of demonstrations; ``None``: the spec's default.
        seed: Seed of every random draw.
        format: Recording format to write.
        topic: Annotation topic of ROS and MCAP recordings.
        truth_samples: Demonstrations sampled (apart) to find the ambiguous pairs.
        epsilon: Equality margin (s) of the crisp classifier for ambiguous pairs.
        threshold: Least share of the commonest relation for an ambiguous pair.
    """

    demos: int | None = None
    seed: int = 0
    format: RecordingFormat = "mcap"
    topic: str = DEFAULT_TOPIC
    truth_samples: int = 500
    epsilon: float = DEFAULT_EPSILON
    threshold: float = COMMON


@dataclass(frozen=True, slots=True)
class SynthResult:
    """What a synth run wrote."""

    recordings: Path
    truth: Path
    demos: int
    executions: int
    truth_model: Truth


def _at_epoch(demo: Demonstration, index: int) -> list[Observation]:
    base = (EPOCH_S + DEMO_SPACING_S * index) * NS_PER_S
    return [
        Observation(o.demo_id, o.hand, o.verb, o.object, base + o.start_ns, base + o.end_ns)
        for o in demo.observations
    ]


def _per_demo(
    write: Callable[[Path, list[Observation]], None], suffix: str
) -> Callable[[Path, Sequence[Demonstration], Callable[[], None]], None]:
    def write_all(folder: Path, demos: Sequence[Demonstration], tick: Callable[[], None]) -> None:
        for i, demo in enumerate(demos):
            write(folder / f"{demo.demo_id}{suffix}", _at_epoch(demo, i))
            tick()

    return write_all


def _csv(folder: Path, demos: Sequence[Demonstration], tick: Callable[[], None]) -> None:
    writers.write_csv(
        folder / "labels.csv", [o for i, d in enumerate(demos) for o in _at_epoch(d, i)]
    )
    for _ in demos:
        tick()


def _bimacs(fps: float) -> Callable[[Path, Sequence[Demonstration], Callable[[], None]], None]:
    def write_all(folder: Path, demos: Sequence[Demonstration], tick: Callable[[], None]) -> None:
        # KIT labels count frames from the start of each video: no epoch offset.
        for demo in demos:
            writers.write_bimacs(folder / f"{demo.demo_id}.json", demo.observations, fps=int(fps))
            tick()

    return write_all


def _writer(
    fmt: RecordingFormat, topic: str, fps: float
) -> Callable[[Path, Sequence[Demonstration], Callable[[], None]], None]:
    table = {
        "mcap": _per_demo(lambda p, o: writers.write_mcap_ros2(p, o, topic=topic), ".mcap"),
        "mcap-json": _per_demo(lambda p, o: writers.write_mcap_json(p, o, topic=topic), ".mcap"),
        "ros2": _per_demo(lambda p, o: writers.write_ros2_bag(p, o, topic=topic), ""),
        "ros2-mcap": _per_demo(
            lambda p, o: writers.write_ros2_bag(p, o, storage="mcap", topic=topic), ""
        ),
        "ros1": _per_demo(lambda p, o: writers.write_ros1_bag(p, o, topic=topic), ".bag"),
        "csv": _csv,
        "bimacs": _bimacs(fps),
    }
    return table[fmt]


# The times (s since the epoch) each format's clock carries: ROS 2 times and the JSON form
# of a segment have signed 32-bit seconds, ROS 1 times unsigned ones; CSV and KIT labels
# reach as far as the keypoint table's int64 nanoseconds.
_INT64_S: Final = (2**63 - 1) // NS_PER_S
_CLOCK: Final[dict[RecordingFormat, tuple[int, int]]] = {
    "mcap": (-(2**31), 2**31 - 1),
    "mcap-json": (-(2**31), 2**31 - 1),
    "ros2": (-(2**31), 2**31 - 1),
    "ros2-mcap": (-(2**31), 2**31 - 1),
    "ros1": (0, 2**32 - 1),
    "csv": (-_INT64_S, _INT64_S),
    "bimacs": (-_INT64_S, _INT64_S),
}


def _check_clock(demos: Sequence[Demonstration], fmt: RecordingFormat, spec_path: Path) -> None:
    """Refuse demonstrations whose times the format cannot carry (huge durations).

    The writers would fail deep inside their libraries (a struct.error) otherwise.

    Raises:
        InputError: A time lies outside the format's clock.
    """
    first, last = _CLOCK[fmt]
    starts, ends = [], []  # ns, one of each per demonstration
    for i, demo in enumerate(demos):
        # KIT labels count from the start of each video, the others from the epoch.
        base = 0 if fmt == "bimacs" else (EPOCH_S + DEMO_SPACING_S * i) * NS_PER_S
        starts += [base + min((o.start_ns for o in demo.observations), default=0)]
        ends += [base + max((o.end_ns for o in demo.observations), default=0)]
    earliest, latest = min(starts) // NS_PER_S, max(ends) // NS_PER_S
    if earliest < first or latest > last:
        msg = (
            f"its demonstrations span {earliest} .. {latest} s since the epoch, beyond the "
            f"clock of {fmt} recordings ({first} .. {last} s): shorten the durations or "
            "write fewer demonstrations"
        )
        raise InputError(spec_path, msg)


def synth(
    spec_path: Path | str,
    output: Path | str,
    options: SynthOptions | None = None,
    *,
    show_progress: bool = True,
) -> SynthResult:
    """Generate demonstrations of the task in ``spec_path`` and their truth into ``output``.

    Raises:
        InputError: The spec is invalid, contradictory, or its subtasks are not
            learnable as declared; nothing is written then.
        UsageError: An option is out of range.
        OutputError: The output cannot be written.
    """
    options = options or SynthOptions()
    spec_path, output = Path(spec_path), Path(output)
    if options.format not in FORMATS:
        msg = f"unknown format {options.format!r}; choose one of {', '.join(FORMATS)}"
        raise UsageError(msg)
    spec = read_task_spec(spec_path)
    demos = spec.demos if options.demos is None else options.demos
    if demos < 1 or options.truth_samples < 1:
        msg = "--demos and the truth sample must be at least 1"
        raise UsageError(msg)
    if max(demos, options.truth_samples) > MAX_SYNTH_DEMOS:
        msg = f"synth writes at most {MAX_SYNTH_DEMOS} demonstrations, got {demos}"
        raise UsageError(msg)
    if options.format == "bimacs" and not float(spec.fps).is_integer():
        msg = f"KIT labels need a whole frame rate; the spec has {spec.fps} fps ({spec_path})"
        raise UsageError(msg)
    try:
        executions = enumerate_executions(spec)
        sample = sample_demonstrations(
            spec, options.truth_samples, options.seed, executions, stream=1
        )
        truth = task_truth(
            spec, executions, sample, epsilon=options.epsilon, threshold=options.threshold
        )
    except (InfeasibleError, SpecError) as err:
        raise InputError(spec_path, str(err)) from err
    demonstrations = sample_demonstrations(spec, demos, options.seed, executions)
    _check_clock(demonstrations, options.format, spec_path)
    recordings = output / options.format
    write = _writer(options.format, options.topic, spec.fps)
    with progress_bar() as progress, atomic_directory(recordings) as tmp:
        task = progress.add_task(f"synth {spec.name}", total=demos, visible=show_progress)
        write(tmp, demonstrations, lambda: progress.advance(task))
    with atomic_output(output / "spec.toml") as tmp_spec:
        tmp_spec.write_bytes(spec_path.read_bytes())
    truth_path = output / "truth.json"
    source = {"spec": spec_path.name, "spec_sha256": sha256_of(spec_path), "seed": options.seed}
    write_truth(truth, truth_path, source)
    return SynthResult(recordings, truth_path, demos, len(executions), truth)
