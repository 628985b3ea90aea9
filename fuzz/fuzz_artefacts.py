"""Coverage-guided fuzzing of infer, plan and synth (atheris, libFuzzer): ``make fuzz``.

    python fuzz/fuzz_artefacts.py [libFuzzer options] [CORPUS_FOLDER]

An input is one byte, then a file: the byte modulo 3 picks the stage (0: ``apkm.json``
for infer, 1: ``constraints.json`` for plan, 2: a task spec for synth) and, for synth,
the byte divided by 3 the recording format. Each stage runs in-process; a
:class:`~pipeline.errors.PipelineError` is a clean rejection, any other exception a
crash, and so is an output that breaks its schema or does not read back. The corpus
(default ``build/fuzz/corpus/artefacts``) is seeded with the artefacts the real stages
make of ``sample_logs/pouring/mcap`` and with the bundled task specs. ``report`` is left
to the hypothesis suite: at seconds a run (its pictures) it is too slow to fuzz here.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Final

import atheris

with atheris.instrument_imports(include=["pipeline", "tomllib"]):
    from fuzz_common import ROOT, SAMPLES, check_schema, corpus_folder, seed_corpus

    from pipeline.errors import PipelineError
    from pipeline.io.constraints import read_constraints
    from pipeline.io.keypoints import read_keypoints
    from pipeline.io.plan import read_plan
    from pipeline.io.truth import read_truth
    from pipeline.stages.extract import extract
    from pipeline.stages.fit import fit
    from pipeline.stages.infer import infer
    from pipeline.stages.plan import plan
    from pipeline.stages.synth import FORMATS, RecordingFormat, SynthOptions, synth

WORK: Final = Path(tempfile.mkdtemp(prefix="fuzz-artefacts-"))
TRUTH_SAMPLES: Final = 20  # demonstrations synth samples for the truth (500 by default)


def seeds() -> dict[str, tuple[int, bytes]]:
    """The seed corpus: the pouring benchmark's APKM and constraints, and the specs."""
    folder = WORK / "seeds"
    extract([SAMPLES / "pouring" / "mcap"], folder / "keypoints.parquet", show_progress=False)
    fit(folder / "keypoints.parquet", folder / "apkm.json", show_progress=False)
    infer(folder / "apkm.json", folder / "constraints.json")
    found = {
        "apkm": (0, (folder / "apkm.json").read_bytes()),
        "constraints": (1, (folder / "constraints.json").read_bytes()),
    }
    for spec in sorted((SAMPLES / "specs").glob("*.toml")):
        found[spec.stem] = (2, spec.read_bytes())
    return found


def _infer(path: Path, out: Path, _kind: int) -> None:
    infer(path, out)


def _check_infer(out: Path, _kind: int) -> None:
    check_schema(out, "constraints.schema.json")
    read_constraints(out)


def _plan(path: Path, out: Path, _kind: int) -> None:
    plan(path, out, mcap=out.with_suffix(".mcap"))


def _check_plan(out: Path, _kind: int) -> None:
    check_schema(out, "plan.schema.json")
    read_plan(out)
    extract([out.with_suffix(".mcap")], out.with_suffix(".parquet"), show_progress=False)
    read_keypoints(out.with_suffix(".parquet"))


def _format(kind: int) -> RecordingFormat:
    return FORMATS[kind // 3 % len(FORMATS)]


def _synth(path: Path, out: Path, kind: int) -> None:
    options = SynthOptions(demos=2, format=_format(kind), truth_samples=TRUTH_SAMPLES)
    synth(path, out.parent, options, show_progress=False)


def _check_synth(out: Path, kind: int) -> None:
    check_schema(out.parent / "truth.json", "truth.schema.json")
    read_truth(out.parent / "truth.json")
    extract([out.parent / _format(kind)], out.parent / "keypoints.parquet", show_progress=False)
    read_keypoints(out.parent / "keypoints.parquet")


Step = Callable[[Path, Path, int], None]
Check = Callable[[Path, int], None]
TARGETS: Final[tuple[tuple[Step, Check], ...]] = (
    (_infer, _check_infer),
    (_plan, _check_plan),
    (_synth, _check_synth),
)


def test_one_input(data: bytes) -> None:
    """Run the stage the input picks; raise on anything but a clean end."""
    if not data:
        return
    folder = WORK / "case"
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir()
    kind, path, out = data[0], folder / "input", folder / "out" / "output.json"
    path.write_bytes(data[1:])
    run, check = TARGETS[kind % len(TARGETS)]
    try:
        run(path, out, kind)
    except PipelineError as err:
        if out.parent.exists() and any(out.parent.iterdir()):
            msg = f"a stage failed ({err}) but left {sorted(out.parent.iterdir())}"
            raise AssertionError(msg) from err
        return
    try:
        check(out, kind)
    except PipelineError as err:  # the pipeline's own readers reject what it wrote
        msg = f"an output does not read back: {err}"
        raise AssertionError(msg) from err


def main() -> None:
    """Seed the corpus if it is empty, then fuzz with the libFuzzer options in argv."""
    warnings.simplefilter("error")  # as the test suite runs: a warning is a finding
    corpus = corpus_folder(sys.argv, ROOT / "build" / "fuzz" / "corpus" / "artefacts")
    seed_corpus(corpus, seeds())
    atheris.Setup(sys.argv, test_one_input)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
