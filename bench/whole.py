"""Sections (f) to (h) of ``make bench``: whole commands, each in its own process.

What a user waits for is the whole process, start-up included, so these figures time
the ``ttm-pipe`` console script, against a reference run in the same section:

- (f) start-up: ``--version``, ``--help`` and the error for a missing file, against
  ``python -c "import typer"`` and against a typer app of one command that does
  nothing (:data:`FLOOR_APP`: what any typer command costs). The commands take turns,
  round after round, so that a change in the machine's load hits all of them alike;
  the median of each is its figure.
- (g) ``ttm-pipe fit`` of the first 100 demonstrations of the motor benchmark (20
  actions, 760 sample sets), batched against ``--fitter sklearn`` (the scikit-learn
  loop, the same BIC sweep), both with one process and one BLAS thread.
- (h) the paper's evaluation of the motor benchmark, 100 scenarios x 100
  demonstrations, both methods, ``-j 2``; then its first scenarios again with
  ``--cold`` (every step's GMMs fitted from scratch), whose tables the warm-started
  run must match within :data:`TABLE_BAR`.
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np
import pyarrow.parquet as pq

from pipeline.io.keypoints import read_keypoints, write_keypoints

__all__ = ["bench_evaluation", "bench_fit_whole", "bench_startup", "run", "ttm", "ttm_run"]

FOLDER: Final = Path("build/bench/whole")
MOTOR_TABLE: Final = Path("build/motor_disassembly/keypoints.parquet")
MOTOR_TRUTH: Final = Path("sample_logs/motor_disassembly/truth.json")
ROUNDS: Final = 9  # of (f): each command this often, the median its figure
QUICK_ROUNDS: Final = 3
FIT_DEMOS: Final = 100  # of (g)
SCENARIOS: Final = 100  # of (h)
QUICK_SCENARIOS: Final = 6
COLD_SCENARIOS: Final = 10  # of (h)'s --cold run: the first ones
QUICK_COLD_SCENARIOS: Final = 2
TABLE_BAR: Final = 0.01  # (h): mean precision and recall of every step within this
ONE_THREAD: Final = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

# The least a typer command costs: one command with a path argument and an option, as
# ours have; what typer itself does before any of our code runs.
FLOOR_APP: Final = """
from pathlib import Path
from typing import Annotated
import typer
app = typer.Typer()
@app.command()
def fit(path: Annotated[Path, typer.Argument()], output: Annotated[Path, typer.Option("-o")]):
    if not path.exists():
        typer.echo(f"error: {path}: no such file", err=True)
        raise typer.Exit(2)
@app.command()
def infer() -> None:
    pass
app()
"""


def ttm() -> list[str]:
    """The command line of this interpreter's ttm-pipe (the venv's console script)."""
    script = Path(sys.executable).with_name("ttm-pipe")
    if script.exists():
        return [str(script)]
    return [sys.executable, "-c", "from pipeline.cli import main; main()"]


# Linux keeps a process's peak memory across exec: a command started straight from this
# process (hundreds of MiB by (e)) would report this process's peak as its own. So a
# small launcher, started from here, forks and execs the command, times it and reads
# its peak with os.wait4; the command's own start-up is all the timing holds.
_LAUNCHER: Final = """
import json, os, sys, time
began = time.perf_counter()
pid = os.fork()
if pid == 0:
    os.execvp(sys.argv[2], sys.argv[2:])
_, status, usage = os.wait4(pid, 0)
seconds = time.perf_counter() - began
with open(sys.argv[1], "w") as out:
    json.dump({"seconds": seconds, "peak_kib": usage.ru_maxrss}, out)
sys.exit(os.waitstatus_to_exitcode(status))
"""


def run(
    command: Sequence[str | Path | int],
    *,
    expect: int = 0,
    env: dict[str, str] | None = None,
) -> dict[str, Any]:
    """Run ``command``; its wall time (s) and its own peak memory (KiB, ``ru_maxrss``).

    Raises:
        RuntimeError: The command's exit status is not ``expect``.
    """
    # stderr to a file, not a pipe: a command that wrote more than a pipe's buffer
    # while nobody reads it would block forever.
    with tempfile.TemporaryDirectory() as folder:
        figures, log = Path(folder) / "figures.json", Path(folder) / "stderr"
        args = [str(a) for a in command]
        launcher = [sys.executable, "-c", _LAUNCHER, str(figures), *args]
        environment = {**os.environ, **(env or {})}
        with log.open("wb") as stderr:
            done = subprocess.run(  # noqa: S603 - our own command lines
                launcher, stdout=subprocess.DEVNULL, stderr=stderr, env=environment, check=False
            )
        if done.returncode != expect:
            reason = log.read_text(errors="replace")
            msg = f"{' '.join(args)} exited {done.returncode}, not {expect}: {reason}"
            raise RuntimeError(msg)
        measured: dict[str, Any] = json.loads(figures.read_text())
    return measured


def ttm_run(*args: str | Path | int) -> dict[str, Any]:
    """Run ``ttm-pipe ARGS``; its wall time (s) and peak memory (KiB).

    Raises:
        RuntimeError: It failed.
    """
    return run([*ttm(), *args])


# --- (f) -------------------------------------------------------------------------------


def bench_startup(quick: bool) -> dict[str, Any]:
    """(f): median whole-process seconds of each command, and their ratios."""
    FOLDER.mkdir(parents=True, exist_ok=True)
    floor = FOLDER / "typer_floor.py"
    floor.write_text(FLOOR_APP, encoding="utf-8")
    missing, out = FOLDER / "missing.parquet", FOLDER / "never.json"
    python = sys.executable
    commands: dict[str, tuple[list[str | Path], int]] = {
        "import typer": ([python, "-c", "import typer"], 0),
        "typer app, missing file": ([python, floor, "fit", missing, "-o", out], 2),
        "--version": ([*ttm(), "--version"], 0),
        "--help": ([*ttm(), "--help"], 0),
        "fit --help": ([*ttm(), "fit", "--help"], 0),
        "fit, missing file": ([*ttm(), "fit", missing, "-o", out], 2),
    }
    seconds: dict[str, list[float]] = {name: [] for name in commands}
    run(commands["--version"][0])  # the first run after a change compiles the .pyc files
    for _ in range(QUICK_ROUNDS if quick else ROUNDS):
        for name, (command, status) in commands.items():
            seconds[name].append(run(command, expect=status)["seconds"])
    median = {name: statistics.median(s) for name, s in seconds.items()}
    reference, floor_s = median["import typer"], median["typer app, missing file"]
    ours = [name for name in commands if name.startswith(("-", "fit"))]
    return {
        "rounds": len(seconds["import typer"]),
        "median_s": median,
        "vs_import_typer": {name: median[name] / reference for name in ours},
        "vs_typer_app": {name: median[name] / floor_s for name in ours},
        "floor_vs_import_typer": floor_s / reference,
    }


# --- (g) -------------------------------------------------------------------------------


def first_demos(source: Path, demos: int, path: Path) -> int:
    """Write the first ``demos`` demonstrations (by id) of ``source``'s table to ``path``.

    Returns the number of actions they hold.
    """
    import pyarrow as pa  # noqa: PLC0415 - only this section filters a table
    import pyarrow.compute as pc  # noqa: PLC0415

    read_keypoints(source)  # checks it
    table = pq.read_table(source)
    kept = sorted({str(d) for d in table.column("demo_id").to_pylist()})[:demos]
    subset = table.filter(pc.is_in(table.column("demo_id"), value_set=pa.array(kept)))
    path.parent.mkdir(parents=True, exist_ok=True)
    write_keypoints(subset, path)
    return len(set(subset.column("action").to_pylist()))


# What any Python command that reads the table pays before fitting anything: the
# interpreter, typer, numpy and pyarrow imported, the table read. The scikit-learn
# loop's time over this is the ratio no fitter, however fast, could beat here. The
# table is read through ParquetFile, as fit reads it: pq.read_table goes through
# pyarrow.dataset, which imports pandas (0.27 s, more than the rest of the floor).
FLOOR_READ: Final = """
import sys
import typer, numpy, pyarrow.parquet as pq
pq.ParquetFile(sys.argv[1]).read()
"""


def compiled_fit_s(table: Path) -> float | None:
    """The APKM of ``table`` fitted in this process by the compiled kernels, once loaded (s).

    What a fitter compiled at install could do within ``fit``: the best of two runs
    after one that loads numba and the kernels (which a single ``fit`` would pay, and
    which is why it fits in numpy). ``None`` without numba.
    """
    import time  # noqa: PLC0415 - only this section times code in process

    from pipeline.io.keypoints import read_observations  # noqa: PLC0415
    from pipeline.model.apkm import fit_apkm  # noqa: PLC0415
    from pipeline.model.mixture import Mixture, MixtureConfig, kernel  # noqa: PLC0415
    from pipeline.model.mixture.batched import fit_sweeps  # noqa: PLC0415
    from pipeline.stages.fit import DEFAULT_IGNORE  # noqa: PLC0415
    from pipeline.stages.observations import column_seconds, kept_columns  # noqa: PLC0415

    if not kernel.available():
        return None
    kept = kept_columns(read_observations(table), DEFAULT_IGNORE)
    demo, action = kept.demo.strings(), kept.action.strings()
    start, end = column_seconds(kept.demo, kept.start_ns, kept.end_ns)

    def compiled(sets: Sequence[np.ndarray], config: MixtureConfig) -> list[Mixture]:
        return fit_sweeps(sets, config, compiled=True)[0]

    times = []
    for _ in range(3):
        began = time.perf_counter()
        fit_apkm(demo, action, start, end, fitter=compiled)
        times.append(time.perf_counter() - began)
    return min(times[1:])


def bench_fit_whole(quick: bool) -> dict[str, Any]:
    """(g): ``ttm-pipe fit`` batched and ``--fitter sklearn``, whole process, one core.

    Also, taking turns with the batched fit, the floor (:data:`FLOOR_READ`) and ``fit``
    of the first demonstration alone: the same pairs and sets, one value each, nothing
    to fit, so what the rest of ``fit`` costs; and the same sets fitted in process by the
    compiled kernels (:func:`compiled_fit_s`). Each bounds the ratio any fitter reaches.
    """
    table, single = FOLDER / "fit" / "keypoints.parquet", FOLDER / "fit" / "single.parquet"
    actions = first_demos(MOTOR_TABLE, FIT_DEMOS, table)
    first_demos(MOTOR_TABLE, 1, single)
    fit: list[str | Path | int] = [*ttm(), "fit", "--jobs", 1, "-o"]
    batched, floor, empty = [], [], []

    def seconds(command: Sequence[str | Path | int]) -> float:
        return float(run(command, env=ONE_THREAD)["seconds"])

    for _ in range(1 if quick else 3):
        batched.append(seconds([*fit, FOLDER / "fit" / "batched.json", table]))
        floor.append(seconds([sys.executable, "-c", FLOOR_READ, table]))
        empty.append(seconds([*fit, FOLDER / "fit" / "single.json", single]))
    reference = [*fit, FOLDER / "fit" / "sklearn.json", table, "--fitter", "sklearn"]
    sklearn = run(reference, env=ONE_THREAD)
    ours, floor_s, empty_s = (statistics.median(t) for t in (batched, floor, empty))
    kernels_s = compiled_fit_s(table)
    return {
        "demos": FIT_DEMOS,
        "actions": actions,
        "batched_s": ours,
        "batched_runs_s": batched,
        "sklearn_s": sklearn["seconds"],
        "ratio": sklearn["seconds"] / ours,
        "floor_s": floor_s,
        "ceiling_ratio": sklearn["seconds"] / floor_s,
        "nothing_to_fit_s": empty_s,
        "nothing_to_fit_ratio": sklearn["seconds"] / empty_s,
        **(
            {}
            if kernels_s is None
            else {
                "compiled_fit_s": kernels_s,
                "compiled_ratio": sklearn["seconds"] / (empty_s + kernels_s),
            }
        ),
    }


# --- (h) -------------------------------------------------------------------------------


def _step_means(path: Path, scenarios: int) -> dict[tuple[str, int], tuple[float, float]]:
    """Mean precision and recall at each (method, step) over the first ``scenarios``."""
    frame = pq.read_table(path).to_pandas()
    frame = frame[frame["scenario"] < scenarios]
    means = frame.groupby(["method", "step"], as_index=False)[["precision", "recall"]].mean()
    columns = (means[c].tolist() for c in ("method", "step", "precision", "recall"))
    return {(str(m), int(t)): (float(p), float(r)) for m, t, p, r in zip(*columns, strict=True)}


def _last_correct(path: Path, scenarios: int) -> dict[str, int]:
    """Scenarios correct at the last step, per method, of the first ``scenarios``."""
    frame = pq.read_table(path).to_pandas()
    frame = frame[frame["scenario"] < scenarios]
    last = frame[frame["step"] == frame["step"].max()]
    counts = last.groupby("method")["correct_scenario"].sum()
    return dict(zip(map(str, counts.index), map(int, counts.tolist()), strict=True))


def bench_evaluation(quick: bool) -> dict[str, Any]:
    """(h): the whole evaluation, warm, then its first scenarios cold; tables compared."""
    scenarios = QUICK_SCENARIOS if quick else SCENARIOS
    cold_scenarios = QUICK_COLD_SCENARIOS if quick else COLD_SCENARIOS
    warm_dir, cold_dir = FOLDER / "evaluate", FOLDER / "evaluate-cold"
    for folder in (warm_dir, cold_dir):
        shutil.rmtree(folder, ignore_errors=True)
    common: list[str | Path | int] = [MOTOR_TABLE, "--truth", MOTOR_TRUTH, "--demos", 100]
    common += ["-j", 2]
    warm = run([*ttm(), "evaluate", *common, "--scenarios", scenarios, "-o", warm_dir])
    cold = run(
        [*ttm(), "evaluate", *common, "--scenarios", cold_scenarios, "--cold", "-o", cold_dir]
    )
    table = "evaluation.parquet"
    ours, reference = (_step_means(d / table, cold_scenarios) for d in (warm_dir, cold_dir))
    gaps = np.array([np.abs(np.subtract(ours[k], reference[k])) for k in reference])
    return {
        "scenarios": scenarios,
        "demos": 100,
        "jobs": 2,
        "seconds": warm["seconds"],
        "peak_kib": warm["peak_kib"],
        "cold_scenarios": cold_scenarios,
        "cold_seconds": cold["seconds"],
        "largest_precision_gap": float(gaps[:, 0].max()),
        "largest_recall_gap": float(gaps[:, 1].max()),
        "correct_at_last_step": _last_correct(warm_dir / table, cold_scenarios),
        "cold_correct_at_last_step": _last_correct(cold_dir / table, cold_scenarios),
        "bar": TABLE_BAR,
    }


if __name__ == "__main__":
    # One section alone: ``python bench/whole.py startup`` (f), ``fit`` (g) or
    # ``evaluation`` (h); add ``quick`` for the short run of each.
    _SECTIONS = {"startup": bench_startup, "fit": bench_fit_whole, "evaluation": bench_evaluation}
    _chosen = [a for a in sys.argv[1:] if a in _SECTIONS]
    if len(_chosen) != 1:
        sys.stderr.write(f"usage: python bench/whole.py {'|'.join(_SECTIONS)} [quick]\n")
        sys.exit(2)
    _figures = _SECTIONS[_chosen[0]]("quick" in sys.argv[1:])
    sys.stdout.write(json.dumps({"load_average": os.getloadavg(), **_figures}, indent=1) + "\n")
