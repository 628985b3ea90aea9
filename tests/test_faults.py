"""Faults mid-run: every stage killed with SIGKILL while it works and writes, then rerun.

Each stage runs as the ``ttm-pipe`` command on small real inputs (the bundled
``sample_logs/pouring``): once uninterrupted, for the reference bytes of every output;
then, over a previous artefact at every output path, killed with SIGKILL

* at seeded random moments spread over its uninterrupted runtime,
* as soon as it has created its n-th temporary file (``.<name>.*.tmp``, the hidden
  names of :mod:`pipeline.io.atomic`), seen by polling the output folders, and
* just before its k-th rename, the moment an output is committed, from inside.

After each kill every output holds the previous artefact or the new one, whole and byte
for byte, an output written last (``plan.json``, ``report.html``, ``truth.json``) is new
only with all the others, and no other visible file appears. After the last kill a
rerun over what the kills left gives the uninterrupted run's bytes; the temporary files
left behind are listed and must carry :mod:`pipeline.io.atomic`'s hidden names.
``evaluate`` (and ``evaluate --sweep``) is killed the same ways and each time resumed in
the same folder by the same command; the last run gives the uninterrupted run's bytes.

The commands run in children forked from a server process (:func:`serve`) that has
imported ``pipeline.cli`` once: a child runs :func:`pipeline.cli.main` with its own
arguments, working folder and stderr, as the console script does, and is spared the
2 s of imports that would otherwise dominate each of the seventy runs here (about a
minute in all on two cores). One reference is also made with the console script itself
and must give the same bytes.

``FAULTS_KILLS=N`` (default 6) kills each stage N times, ``FAULTS_SEED`` picks other
moments. The counts (faults injected, outputs lost, temporary files left) go to
``build/faults/summary.json``.

What a kill leaves besides the outputs is the temporary file (or folder) it was
writing, hidden and named after its output; nothing removes it, since a temporary file
of a writer still running looks the same, and no stage reads hidden entries.
"""

from __future__ import annotations

import json
import os
import random
import re
import select
import shutil
import signal
import subprocess
import sys
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

import pytest

ROOT = Path(__file__).resolve().parents[1]
POURING = ROOT / "sample_logs" / "pouring"
TRUTH = POURING / "truth.json"
SPEC = ROOT / "sample_logs" / "specs" / "pouring.toml"
SUMMARY = ROOT / "build" / "faults" / "summary.json"
THIS = Path(__file__).resolve().relative_to(ROOT).as_posix()
KILLS = int(os.environ.get("FAULTS_KILLS", "6"))
SEED = int(os.environ.get("FAULTS_SEED", "0"))
REPLY_TIMEOUT = 300.0
"""Seconds a command may take before the test gives up on it (a hang is a failure)."""

# What atomic_output and atomic_directory name their temporary files and folders:
# mkstemp/mkdtemp's eight random characters between the destination's name and suffix.
TEMPORARY = re.compile(r"^\.(?P<name>.+)\.[a-z0-9_]{8}\.(?:tmp|old)$")

pytestmark = [
    pytest.mark.faults,
    pytest.mark.skipif(
        not hasattr(signal, "SIGKILL") or not hasattr(os, "fork"), reason="needs SIGKILL and fork"
    ),
]

Files = dict[str, bytes]
"""Every visible file under an output folder: path relative to it, and its bytes."""
Value = bytes | tuple[tuple[str, bytes], ...] | None
"""What an output holds: a file's bytes, a folder's files, or nothing."""


# The fork server: runs in its own process, which imports the CLI once.


def serve() -> None:
    """Read one JSON request a line from stdin; answer each with one JSON line.

    A request runs ``args`` as ``ttm-pipe`` in a forked child and answers
    ``{"status": ..., "seconds": ...}``: the exit status (negative: killed by that
    signal) and the wall time from fork to exit. ``kill`` chooses the fault:
    ``{"after": s}`` kills the child s seconds after the fork, ``{"temporary": n}``
    as soon as polling ``watch`` has seen n new temporary files, ``{"rename": k}``
    makes the child kill itself just before its k-th ``os.replace``/``os.rename``.
    ``count`` names a file for the number of renames of an unkilled run.
    """
    from pipeline.cli import main  # noqa: PLC0415 - what every child is spared

    for line in iter(sys.stdin.readline, ""):
        request = json.loads(line)
        kill = request.get("kill") or {}
        watch = [Path(d) for d in request.get("watch", ())]
        before = _temporaries(watch)
        began = time.perf_counter()
        pid = os.fork()
        if pid == 0:
            _child(main, request)
        status = _wait(pid, kill, watch, before, began)
        reply = {"status": status, "seconds": time.perf_counter() - began}
        sys.stdout.write(json.dumps(reply) + "\n")
        sys.stdout.flush()


def _temporaries(folders: list[Path]) -> set[str]:
    found = set()
    for folder in folders:
        try:
            entries = list(os.scandir(folder))
        except OSError:  # not made yet
            continue
        found |= {e.path for e in entries if TEMPORARY.match(e.name)}
    return found


def _wait(
    pid: int, kill: dict[str, Any], watch: list[Path], before: set[str], began: float
) -> int:
    """Wait for the child; kill it when ``kill`` says. Return its exit status."""
    deadline = began + kill["after"] if "after" in kill else None
    wanted = kill.get("temporary")
    seen: set[str] = set()
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return os.waitstatus_to_exitcode(status)
        if wanted is not None:
            # a busy loop: a small artefact's temporary file lives for a millisecond
            seen |= _temporaries(watch) - before
            if len(seen) >= wanted:
                break
            os.sched_yield()  # to the child, should it share this core
        elif deadline is not None:
            if time.perf_counter() >= deadline:
                break
            time.sleep(min(0.002, max(0.0, deadline - time.perf_counter())))
        else:
            _, status = os.waitpid(pid, 0)
            return os.waitstatus_to_exitcode(status)
    os.kill(pid, signal.SIGKILL)
    _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status)


def _child(main: Callable[[], None], request: dict[str, Any]) -> NoReturn:
    """Run one command in this forked child, then leave without the parent's cleanup."""
    code = 1
    renames = [0]
    try:
        fd = os.open(request["log"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        os.close(fd)
        os.chdir(request["cwd"])
        _hook_renames(renames, (request.get("kill") or {}).get("rename"))
        sys.argv = ["ttm-pipe", *request["args"]]
        try:
            main()
            code = 0
        except SystemExit as stop:
            code = stop.code if isinstance(stop.code, int) else int(stop.code is not None)
        if request.get("count"):
            Path(request["count"]).write_text(str(renames[0]))
    except BaseException:  # noqa: BLE001 - an uncaught exception, as the console script's
        traceback.print_exc()
        code = 1
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def _hook_renames(calls: list[int], kill_at: int | None) -> None:
    """Count the renames of this process; SIGKILL it just before rename ``kill_at``."""

    def hooked(real: Callable[..., None]) -> Callable[..., None]:
        def rename(*args: Any, **kwargs: Any) -> None:
            calls[0] += 1
            if calls[0] == kill_at:
                os.kill(os.getpid(), signal.SIGKILL)
            real(*args, **kwargs)

        return rename

    os.replace = hooked(os.replace)
    os.rename = hooked(os.rename)


# The test side: a client of the server, the outputs and their checks, the tally.


@dataclass(frozen=True, slots=True)
class Run:
    """How a command ended: exit status (negative: killed), seconds, renames counted."""

    status: int
    seconds: float
    renames: int | None

    @property
    def killed(self) -> bool:
        return self.status == -signal.SIGKILL


class Server:
    """A client of :func:`serve`, which runs in its own process group."""

    def __init__(self, logs: Path) -> None:
        self.logs = logs
        self._runs = 0
        env = _environment()
        env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "tests"), env.get("PYTHONPATH", "")])
        with (logs / "server.log").open("wb") as log:
            self.process = subprocess.Popen(
                [sys.executable, "-c", "from test_faults import serve; serve()"],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=log,
                text=True,
                env=env,
                start_new_session=True,
            )

    def run(
        self,
        args: list[str | Path],
        *,
        kill: dict[str, float | int] | None = None,
        watch: tuple[Path, ...] = (),
        count: bool = False,
    ) -> Run:
        """Run ``ttm-pipe args``, killed as ``kill`` says; fail on any other failure."""
        assert self.process.stdin is not None
        assert self.process.stdout is not None
        self._runs += 1
        log = self.logs / f"run_{self._runs:04d}.log"
        counted = self.logs / f"run_{self._runs:04d}.renames"
        command = " ".join(str(a) for a in args)
        request = {
            "args": [str(a) for a in args],
            "cwd": str(self.logs),
            "log": str(log),
            "kill": kill,
            "watch": [str(w) for w in watch],
            "count": str(counted) if count else None,
        }
        self.process.stdin.write(json.dumps(request) + "\n")
        self.process.stdin.flush()
        ready, _, _ = select.select([self.process.stdout], [], [], REPLY_TIMEOUT)
        if not ready:
            self.close()
            pytest.fail(f"ttm-pipe {command} did not end within {REPLY_TIMEOUT} s")
        reply = json.loads(self.process.stdout.readline())
        if reply["status"] not in {0, -signal.SIGKILL}:
            pytest.fail(f"ttm-pipe {command}: exit status {reply['status']}\n{log.read_text()}")
        renames = int(counted.read_text()) if count else None
        return Run(reply["status"], reply["seconds"], renames)

    def close(self) -> None:
        """End the server (and, should it hang, its process group)."""
        if self.process.stdin is not None and not self.process.stdin.closed:
            self.process.stdin.close()
        try:
            self.process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait()
        if self.process.stdout is not None:
            self.process.stdout.close()


def _environment() -> dict[str, str]:
    """This environment without what would make rich colour the logs."""
    return {k: v for k, v in os.environ.items() if k not in {"FORCE_COLOR", "TTY_COMPATIBLE"}}


@dataclass(slots=True)
class Tally:
    """What the faults of one stage did: a row of the summary."""

    kills: int = 0
    faults: int = 0
    finished_first: int = 0
    resumes: int = 0
    outputs_checked: int = 0
    outputs_lost: int = 0
    reruns: int = 0
    leftovers: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    def row(self) -> dict[str, Any]:
        """The tally as the summary shows it."""
        names = {TEMPORARY.sub(r".\g<name>.*", Path(p).name) for p in self.leftovers}
        return {
            "kills": self.kills,
            "faults_injected": self.faults,
            "finished_before_the_kill": self.finished_first,
            "resumed_after_a_kill": self.resumes,
            "outputs_checked": self.outputs_checked,
            "outputs_lost": self.outputs_lost,
            "reruns": self.reruns,
            "leftovers": len(self.leftovers),
            "leftover_names": sorted(names),
            "problems": self.problems,
        }


TALLIES: dict[str, Tally] = {}
TOTALS = (
    "kills",
    "faults_injected",
    "outputs_checked",
    "outputs_lost",
    "resumed_after_a_kill",
    "reruns",
    "leftovers",
)


@pytest.fixture(scope="module", autouse=True)
def summary() -> Iterator[None]:
    """Write what the faults of every stage did to build/faults/summary.json, at the end."""
    began = time.perf_counter()
    yield
    stages = {name: tally.row() for name, tally in sorted(TALLIES.items())}
    doc = {
        "command": f"FAULTS_KILLS={KILLS} FAULTS_SEED={SEED} .venv/bin/pytest {THIS}",
        "kills_per_stage": KILLS,
        "seed": SEED,
        "seconds": round(time.perf_counter() - began, 1),
        **{key: sum(row[key] for row in stages.values()) for key in TOTALS},
        "stages": stages,
    }
    SUMMARY.parent.mkdir(parents=True, exist_ok=True)
    SUMMARY.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    started = Server(tmp_path_factory.mktemp("logs"))
    yield started
    started.close()


@dataclass(frozen=True, slots=True)
class Inputs:
    """The stages' inputs: the pouring recordings' keypoints, APKM and constraints."""

    keypoints: Path
    apkm: Path
    constraints: Path


@pytest.fixture(scope="module")
def inputs(server: Server, tmp_path_factory: pytest.TempPathFactory) -> Inputs:
    """Extract, fit and infer the pouring recordings.

    The keypoint table is made twice, by the console script and by the server, and
    must come out the same: a forked child runs a command as the script does.
    """
    folder = tmp_path_factory.mktemp("inputs")
    made = Inputs(folder / "keypoints.parquet", folder / "apkm.json", folder / "constraints.json")
    script = Path(sys.executable).with_name("ttm-pipe")
    extract: list[str | Path] = [script, "extract", POURING / "mcap", "-o", made.keypoints]
    subprocess.run(extract, check=True, capture_output=True, env=_environment())
    forked = folder / "forked.parquet"
    server.run(["extract", POURING / "mcap", "-o", forked])
    assert forked.read_bytes() == made.keypoints.read_bytes()
    server.run(["fit", made.keypoints, "-o", made.apkm])
    server.run(["infer", made.apkm, "-o", made.constraints])
    return made


def visible_files(area: Path) -> Files:
    """Every file under ``area``, but hidden ones and those in hidden folders."""
    files = {}
    for path in sorted(area.rglob("*")):
        relative = path.relative_to(area)
        if path.is_file() and not any(part.startswith(".") for part in relative.parts):
            files[relative.as_posix()] = path.read_bytes()
    return files


def hidden_entries(area: Path) -> list[str]:
    """The hidden files and folders under ``area`` (not what is inside hidden folders)."""
    found = []
    for root, folders, files in os.walk(area):
        found += [
            (Path(root) / name).relative_to(area).as_posix()
            for name in [*folders, *files]
            if name.startswith(".")
        ]
        folders[:] = [f for f in folders if not f.startswith(".")]
    return sorted(found)


def covers(prefix: str, name: str) -> bool:
    """Whether ``name`` is ``prefix`` or lies under it (``""`` covers every name)."""
    return prefix in {"", name} or name.startswith(prefix.rstrip("/") + "/")


@dataclass(frozen=True, slots=True)
class Outputs:
    """The outputs of a command in their own folder, and what they may hold.

    Attributes:
        area: The folder the command's outputs (and nothing else) go into.
        units: Each output: a file, or a folder replaced as a whole.
        reference: What each holds after an uninterrupted run.
        previous: What each holds before the command runs (``None``: nothing).
        order: ``(marker, prefix)``: once ``marker`` is new, every output ``prefix``
            covers is new too (the command writes ``marker`` after them).
    """

    area: Path
    units: tuple[str, ...]
    reference: dict[str, Value]
    previous: dict[str, Value]
    order: tuple[tuple[str, str], ...]

    def value(self, files: Files, unit: str) -> Value:
        """What ``unit`` holds, given the visible files."""
        if (self.area / unit).is_dir():
            return tuple((k[len(unit) + 1 :], v) for k, v in files.items() if covers(unit, k))
        return files.get(unit)

    def check(self) -> tuple[list[str], list[str]]:
        """Return the outputs lost (neither the previous nor the new one) and other faults."""
        files = visible_files(self.area)
        found = {unit: self.value(files, unit) for unit in self.units}
        lost = [
            f"{unit} holds {_describe(found[unit])}, neither the previous artefact nor the new"
            for unit in self.units
            if found[unit] not in (self.previous[unit], self.reference[unit])
        ]
        lost += [
            f"{name}: a visible file that is no output"
            for name in files
            if not any(covers(unit, name) for unit in self.units)
        ]
        wrong = [
            f"{marker} is new but {unit} is not"
            for marker, prefix in self.order
            if found[marker] == self.reference[marker] != self.previous[marker]
            for unit in self.units
            if covers(prefix, unit) and found[unit] != self.reference[unit]
        ]
        wrong += [
            f"{name}: a hidden entry not named as pipeline.io.atomic names temporary files"
            for name in hidden_entries(self.area)
            if not TEMPORARY.match(Path(name).name)
        ]
        return lost, wrong

    def restore_previous(self) -> None:
        """Put the previous artefacts back; leave the temporary files where they are."""
        for unit in self.units:
            path = self.area / unit
            if path.is_dir():
                shutil.rmtree(path)
            else:
                path.unlink(missing_ok=True)
            _put(path, self.previous[unit])

    def reference_files(self) -> Files:
        """The visible files of an uninterrupted run."""
        files: Files = {}
        for unit, value in self.reference.items():
            if isinstance(value, bytes):
                files[unit] = value
            elif value is not None:
                files |= {f"{unit}/{name}": data for name, data in value}
        return dict(sorted(files.items()))


def _describe(value: Value) -> str:
    if value is None:
        return "nothing"
    if isinstance(value, bytes):
        return f"{len(value)} other bytes"
    return f"a folder of {len(value)} other files"


def _put(path: Path, value: Value) -> None:
    if value is None:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(value, bytes):
        path.write_bytes(value)
        return
    path.mkdir()
    for name, data in value:
        (path / name).parent.mkdir(parents=True, exist_ok=True)
        (path / name).write_bytes(data)


def reference_outputs(
    server: Server,
    args: list[str | Path],
    area: Path,
    folders: tuple[str, ...],
    order: tuple[tuple[str, str], ...],
) -> tuple[Outputs, Run]:
    """Run the command uninterrupted into a new ``area``; return its outputs and run.

    Each output's previous artefact is other bytes of its kind (a file or a folder).
    """
    area.mkdir(parents=True)
    run = server.run(args, count=True)
    assert hidden_entries(area) == []
    files = visible_files(area)
    units = sorted({*folders, *(f for f in files if not any(covers(d, f) for d in folders))})
    probe = Outputs(area, tuple(units), {}, {}, ())
    reference = {unit: probe.value(files, unit) for unit in units}
    previous: dict[str, Value] = {}
    for unit, value in reference.items():
        marker = f"previous {unit}\n".encode()
        previous[unit] = marker if isinstance(value, bytes) else (("previous.txt", marker),)
    return Outputs(area, tuple(units), reference, previous, order), run


@dataclass(frozen=True, slots=True)
class Fault:
    """One kill: the request's ``kill``, and what it is in words."""

    kill: dict[str, float | int]
    what: str


def record(tally: Tally, outputs: Outputs, run: Run, fault: Fault) -> None:
    """Count a kill and check what it left."""
    tally.kills += 1
    tally.faults += run.killed
    tally.finished_first += not run.killed
    lost, wrong = outputs.check()
    tally.outputs_checked += len(outputs.units)
    tally.outputs_lost += len(lost)
    tally.problems += [f"{fault.what}: {w}" for w in [*lost, *wrong]]


def faults(name: str, seconds: float, renames: int) -> list[Fault]:
    """The seeded kills of a command whose uninterrupted run took ``seconds``.

    Of :data:`KILLS`: a sixth when the n-th temporary file appears (the first, then
    seeded n), a third just before the k-th rename (each k once, at most as many as
    there are renames), the rest at moments spread evenly over the runtime, one at a
    random point of each slice.
    """
    rng = random.Random(f"faults/{name}/{SEED}")  # noqa: S311 - not cryptography
    on_temporary = max(1, KILLS // 6)
    on_rename = min(renames, max(1, KILLS // 3))
    timed = max(1, KILLS - on_temporary - on_rename)
    moments = [seconds * (i + rng.random()) / timed for i in range(timed)]
    chosen = [Fault({"after": t}, f"kill after {t:.3f} s") for t in moments]
    temporaries = [1] + [rng.randint(1, max(1, renames)) for _ in range(on_temporary - 1)]
    chosen += [Fault({"temporary": n}, f"kill at temporary file {n}") for n in temporaries]
    chosen += [
        Fault({"rename": k}, f"kill before rename {k} of {renames}")
        for k in sorted(rng.sample(range(1, renames + 1), on_rename))
    ]
    return chosen


def folders_of(area: Path) -> tuple[Path, ...]:
    """``area`` and its folders: where temporary files appear."""
    inside = (p for p in sorted(area.rglob("*")) if p.is_dir() and not p.name.startswith("."))
    return (area, *inside)


# The stages but evaluate: killed over a previous artefact, then rerun.


@dataclass(frozen=True, slots=True)
class Stage:
    """A command and where its outputs go.

    Attributes:
        name: The stage.
        args: The command, given the inputs and the folder for its outputs.
        folders: Outputs that are folders, replaced as a whole.
        order: As :attr:`Outputs.order`.
        reader: A command that reads the outputs as the next stage does, given the
            output folder and a folder for its own outputs: the temporary files that
            kills leave must not change what it makes of them.
    """

    name: str
    args: Callable[[Inputs, Path], list[str | Path]]
    folders: tuple[str, ...] = ()
    order: tuple[tuple[str, str], ...] = ()
    reader: Callable[[Path, Path], list[str | Path]] | None = None


STAGES = (
    Stage(
        "extract", lambda _, out: ["extract", POURING / "mcap", "-o", out / "keypoints.parquet"]
    ),
    Stage(
        "fit",
        lambda i, out: ["fit", i.keypoints, "-o", out / "apkm.json"],
        # apkm.json names its samples file by digest: written after it.
        order=(("apkm.json", ""),),
    ),
    Stage("infer", lambda i, out: ["infer", i.apkm, "-o", out / "constraints.json"]),
    Stage(
        "report",
        lambda i, out: [
            *("report", i.constraints, "--truth", TRUTH, "-o", out / "report"),
            *("--pair", "lift cup,hold cup", "--demos", "1"),
        ],
        order=(("report/report.html", "report/"),),
    ),
    Stage(
        "plan",
        lambda i, out: [
            *("plan", i.constraints, "-o", out / "plan.json"),
            *("--mcap", out / "plan.mcap", "--timeline", out / "plan.png"),
        ],
        order=(("plan.json", ""),),
    ),
    Stage(
        "synth",
        lambda _, out: ["synth", SPEC, "-o", out / "synth", "--demos", "3"],
        folders=("synth/mcap",),
        order=(("synth/truth.json", "synth/"),),
        # the whole folder, whose truth.json extract rejects as no recording
        reader=lambda area, out: [
            *("extract", area / "synth", "-o", out / "keypoints.parquet", "--skip-invalid")
        ],
    ),
)


@pytest.mark.parametrize("stage", STAGES, ids=[s.name for s in STAGES])
def test_a_killed_stage_leaves_the_previous_artefact_and_a_rerun_the_uninterrupted_bytes(
    stage: Stage, server: Server, inputs: Inputs, tmp_path: Path
) -> None:
    area = tmp_path / "out"
    args = stage.args(inputs, area)
    outputs, reference = reference_outputs(server, args, area, stage.folders, stage.order)
    assert reference.renames is not None
    read = tmp_path / "read"
    if stage.reader is not None:
        server.run(stage.reader(area, read))
        expected = visible_files(read)
    tally = TALLIES[stage.name] = Tally()
    watch = folders_of(area)
    for fault in faults(stage.name, reference.seconds, reference.renames):
        outputs.restore_previous()
        record(tally, outputs, server.run(args, kill=fault.kill, watch=watch), fault)
    server.run(args)  # over what the last kill left, and the temporary files of all
    tally.reruns += 1
    tally.leftovers = hidden_entries(area)
    assert tally.problems == []
    assert tally.faults >= 1
    assert visible_files(area) == outputs.reference_files(), "the rerun gives other bytes"
    if stage.reader is not None:
        shutil.rmtree(read)
        server.run(stage.reader(area, read))
        assert visible_files(read) == expected, "the temporary files were read as outputs"


# evaluate and evaluate --sweep: killed, then resumed in the same folder.


@dataclass(frozen=True, slots=True)
class Evaluation:
    """An evaluate command: its options beyond dataset, truth and folder."""

    name: str
    options: tuple[str, ...]
    points: tuple[str, ...] = ("",)
    """The evaluations' folders in the output folder, in the order they run."""


EVALUATIONS = (
    Evaluation("evaluate", ("--scenarios", "3", "--demos", "5")),
    Evaluation(
        "evaluate --sweep",
        ("--scenarios", "2", "--demos", "4", "--sweep", "tau=0.5,0.9"),
        points=("tau=0.5/", "tau=0.9/"),
    ),
)


def evaluation_order(evaluation: Evaluation) -> tuple[tuple[str, str], ...]:
    """What each evaluation writes after what (evaluate's module docstring).

    ``evaluation.json`` first, the scenarios' parts one by one (one job), then
    ``evaluation.parquet``, the figures and ``report.html``; a sweep evaluates its
    points one after the other, then writes ``sweep.csv``, ``sweep.png``, ``sweep.svg``.
    """
    order: list[tuple[str, str]] = []
    for i, point in enumerate(evaluation.points):
        order += [
            (f"{point}scenarios/scenario_00000.parquet", f"{point}evaluation.json"),
            (f"{point}evaluation.parquet", f"{point}scenarios/"),
            (f"{point}report.html", point),
        ]
        if i > 0:
            order.append((f"{point}evaluation.json", evaluation.points[i - 1]))
    if len(evaluation.points) > 1:
        order.append(("sweep.svg", ""))
    return tuple(order)


@pytest.mark.parametrize("evaluation", EVALUATIONS, ids=[e.name for e in EVALUATIONS])
def test_a_killed_evaluation_resumes_to_the_bytes_of_an_uninterrupted_one(
    evaluation: Evaluation, server: Server, inputs: Inputs, tmp_path: Path
) -> None:
    area = tmp_path / "ev"
    args: list[str | Path] = [
        *("evaluate", inputs.keypoints, "--truth", TRUTH, "-o", area, "-j", "1"),
        *evaluation.options,
    ]
    order = evaluation_order(evaluation)
    reference, run = reference_outputs(server, args, area, (), order)
    assert run.renames is not None
    outputs = Outputs(
        area, reference.units, reference.reference, dict.fromkeys(reference.units), order
    )
    watch = folders_of(area)
    shutil.rmtree(area)
    tally = TALLIES[evaluation.name] = Tally()
    finished = True  # the first kill starts in an empty folder
    for fault in faults(evaluation.name, run.seconds, run.renames):
        if finished and area.exists():  # the next kill starts over
            shutil.rmtree(area)
        resumes = not finished
        attempt = server.run(args, kill=fault.kill, watch=watch)
        record(tally, outputs, attempt, fault)
        finished = not attempt.killed
        if finished:  # a run to the end, resumed or not, gives the uninterrupted bytes
            assert visible_files(area) == outputs.reference_files()
            tally.resumes += resumes
    tally.resumes += not finished  # and so does the last run
    server.run(args)  # resumes what the last kill left, or reruns a finished evaluation
    tally.reruns += 1
    tally.leftovers = hidden_entries(area)
    assert tally.problems == []
    assert tally.faults >= 1
    assert tally.resumes >= 1  # follows: a kill is followed by a resumed run to the end
    assert visible_files(area) == outputs.reference_files(), "the resumed run gives other bytes"
