"""The fuzz suite's machinery: settings, mutations, the run of one case and its tally.

A case runs the real command line in-process (typer's ``CliRunner``) on a mutated input
and must end in one of two ways (issue 8):

* success: exit status 0, and every output reads back and matches its contract;
* a clean error: exit status 2 (bad input) or 3 (unwritable output), one ``error:`` line
  on stderr that names the input, nothing on stdout, and no output left behind.

Anything else (a traceback, another status, a run longer than :data:`CASE_SECONDS`, an
output that breaks its schema) is a failure. Every run is tallied per target and
:func:`write_summary` leaves the tally in ``build/fuzz/summary.json`` for the README.

``HYPOTHESIS_PROFILE=fuzz`` runs :data:`FUZZ_SCALE` times as many cases, randomised and
with hypothesis's example database; the default ``ci`` profile is derandomised, so
that CI and the README's figures see the same cases every run. ``FUZZ_SUMMARY`` names
another file for the tally.
"""

from __future__ import annotations

import contextlib
import copy
import json
import math
import os
import re
import signal
import time
import traceback
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any, Final, Literal

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from jsonschema import Draft202012Validator
from typer.testing import CliRunner

from pipeline.cli import app

__all__ = [
    "CASE_SECONDS",
    "HUGE_INT",
    "JSON_ODDITIES",
    "ROOT",
    "SUMMARY",
    "Json",
    "case_settings",
    "check_schema",
    "fuzz_run",
    "json_bytes",
    "mutated_bytes",
    "mutated_json",
    "strict_json",
    "write_summary",
]

ROOT: Final = Path(__file__).resolve().parents[2]
SUMMARY: Final = Path(os.environ.get("FUZZ_SUMMARY", ROOT / "build" / "fuzz" / "summary.json"))
CASE_SECONDS: Final = 60
"""A run that takes longer hangs (the slowest real case, a report, takes a few seconds)."""

PROFILE: Final = os.environ.get("HYPOTHESIS_PROFILE", "ci")
FUZZ_SCALE: Final = 40

_HEALTH: Final = [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.large_base_example]
settings.register_profile(
    "ci", deadline=None, derandomize=True, database=None, suppress_health_check=_HEALTH
)
settings.register_profile("fuzz", deadline=None, suppress_health_check=_HEALTH, print_blob=True)
if PROFILE not in ("ci", "fuzz"):
    msg = f"HYPOTHESIS_PROFILE must be ci or fuzz for the fuzz suite, got {PROFILE!r}"
    raise ValueError(msg)


def case_settings(examples: int) -> settings:
    """Settings of one fuzz test: ``examples`` cases under ``ci``, more under ``fuzz``.

    The profile is applied per test, not loaded globally, so that the rest of the suite
    keeps its own settings.
    """
    scale = FUZZ_SCALE if PROFILE == "fuzz" else 1
    return settings(settings.get_profile(PROFILE), max_examples=examples * scale)


# --- the tally ----------------------------------------------------------------------------

Outcome = Literal["successes", "clean_errors", "failures"]
_TALLY: dict[str, Counter[str]] = {}
_SLOWEST: dict[str, float] = {}
_STARTED: Final = time.monotonic()


def _count(target: str, outcome: Outcome, seconds: float) -> None:
    _TALLY.setdefault(target, Counter())[outcome] += 1
    _SLOWEST[target] = max(_SLOWEST.get(target, 0.0), seconds)


def write_summary(path: Path = SUMMARY) -> Path:
    """Write the runs of this session so far, per target, to ``path`` (JSON)."""
    targets = {
        name: {
            "cases": sum(tally.values()),
            "successes": tally["successes"],
            "clean_errors": tally["clean_errors"],
            "failures": tally["failures"],
            "slowest_seconds": round(_SLOWEST[name], 2),
        }
        for name, tally in sorted(_TALLY.items())
    }
    totals = {
        key: sum(int(t[key]) for t in targets.values())
        for key in ("cases", "successes", "clean_errors", "failures")
    }
    doc = {
        "profile": PROFILE,
        "seconds": round(time.monotonic() - _STARTED, 1),
        "totals": totals,
        "targets": targets,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    return path


# --- one run ------------------------------------------------------------------------------


class _Hang(BaseException):
    """Raised by SIGALRM; a BaseException so that no ``except Exception`` swallows it."""


@contextlib.contextmanager
def _time_limit(seconds: int) -> Iterator[None]:
    def expire(_signum: int, _frame: FrameType | None) -> None:
        raise _Hang

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@dataclass(frozen=True, slots=True)
class _Run:
    args: tuple[str, ...]
    exit_code: int
    stdout: str
    stderr: str
    error: str  # the traceback of an exception that escaped the command, else ""

    def describe(self) -> str:
        return (
            f"ttm-pipe {' '.join(self.args)}\nexit status {self.exit_code}\n"
            f"stdout: {self.stdout!r}\nstderr: {self.stderr!r}\n{self.error}"
        )


def _invoke(args: Sequence[str | Path]) -> _Run:
    argv = tuple(str(a) for a in args)
    try:
        with _time_limit(CASE_SECONDS):
            result = CliRunner().invoke(app, list(argv))
    except _Hang:
        return _Run(argv, -1, "", "", f"hang: still running after {CASE_SECONDS} s")
    error = ""
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        error = "".join(traceback.format_exception(result.exception))
    return _Run(argv, result.exit_code, result.stdout, result.stderr, error)


def _leftovers(outputs: Sequence[Path]) -> list[Path]:
    """Outputs, and temporary files beside them, that a failed run left."""
    found = [p for p in outputs if p.exists()]
    for folder in {p.parent for p in outputs}:
        if folder.is_dir():
            found += [p for p in folder.iterdir() if p.name.startswith(".") and ".tmp" in p.name]
    return found


def _clean_error_problem(run: _Run, names: Sequence[Path | str], outputs: Sequence[Path]) -> str:
    """Why a run that exited with 2 or 3 is not a clean error ("" when it is one)."""
    lines = run.stderr.splitlines()
    if run.error or "Traceback" in run.stderr:
        return "a traceback"
    if run.stdout:
        return "output on stdout"
    if len(lines) != 1 or not lines[0].startswith("error: "):
        return "not exactly one 'error:' line on stderr"
    if not any(str(n) in lines[0] for n in names):
        return f"the error names none of {[str(n) for n in names]}"
    if left := _leftovers(outputs):
        return f"outputs left behind: {[str(p) for p in left]}"
    return ""


def fuzz_run(
    target: str,
    args: Sequence[str | Path],
    *,
    names: Sequence[Path | str],
    outputs: Sequence[Path],
    check: Callable[[], None],
) -> int:
    """Run ``ttm-pipe args`` as one case of ``target``; tally it and assert its outcome.

    Args:
        target: The tally's name of what is fuzzed (``extract/csv``, ``infer``, ...).
        args: The command line, without ``ttm-pipe``.
        names: The error line of a clean error must name one of these (the inputs, or
            a phrase that stands for the input as a whole).
        outputs: Files the run writes; none may exist (nor a temporary one beside it)
            after an error.
        check: Reads the outputs back after a success; raises if one breaks its contract.

    Returns:
        The exit status (0, 2 or 3).
    """
    started = time.monotonic()
    run = _invoke(args)
    seconds = time.monotonic() - started
    if run.exit_code == 0 and not run.error:
        try:
            check()
        except Exception as err:
            _count(target, "failures", seconds)
            msg = f"an output breaks its contract: {err!r}\n{run.describe()}"
            raise AssertionError(msg) from err
        problem = "output on stdout" if run.stdout else ""
    elif run.exit_code in (2, 3):
        problem = _clean_error_problem(run, names, outputs)
    else:
        problem = "neither a success nor a clean error"
    if problem:
        _count(target, "failures", seconds)
        msg = f"{target}: {problem}\n{run.describe()}"
        raise AssertionError(msg)
    _count(target, "successes" if run.exit_code == 0 else "clean_errors", seconds)
    return run.exit_code


# --- checks of outputs --------------------------------------------------------------------


def _no_constant(token: str) -> float:
    msg = f"{token} is not JSON"
    raise ValueError(msg)


def strict_json(path: Path) -> Any:
    """Parse ``path`` as strict JSON (RFC 8259: no NaN or Infinity), UTF-8."""
    return json.loads(path.read_text(encoding="utf-8"), parse_constant=_no_constant)


def check_schema(path: Path, contract: str) -> Any:
    """Check that ``path`` is strict JSON matching ``schemas/<contract>``; return it.

    The validator is built here from the schema file, independently of the pipeline's
    own reading code.
    """
    doc = strict_json(path)
    schema = json.loads((ROOT / "schemas" / contract).read_text(encoding="utf-8"))
    errors = [e.message for e in Draft202012Validator(schema).iter_errors(doc)]
    if errors:
        msg = f"{path} breaks {contract}: {errors[:3]}"
        raise ValueError(msg)
    return doc


# --- mutations of bytes -------------------------------------------------------------------

HUGE_INT: Final = b"9" * 5000
"""An integer beyond Python's limit of 4300 digits: int() raises a plain ValueError."""

# Values a parser may mishandle, as they appear in text: non-finite and huge numbers,
# numbers beyond int64 and beyond Python's 4300-digit int limit, non-UTF-8 and NUL bytes.
TEXT_TOKENS: Final[tuple[bytes, ...]] = (
    b"NaN",
    b"nan",
    b"-inf",
    b"Infinity",
    b"1e309",
    b"-1e-400",
    b"9223372036854775808",
    b"-99999999999999999999999999",
    HUGE_INT,
    b"\xff\xfe",
    b"\xc3\x28",
    b"\xed\xa0\x80",  # an encoded surrogate, invalid UTF-8
    b"\x00",
    b"\r",
    b"\n",
    b'"',
    b",",
    b"{",
    b"]",
    b"\xef\xbb\xbf",  # a byte-order mark
)
# What a number of a text format may be replaced by: JSON's and TOML's non-finite
# spellings, overflowing and underflowing floats, ints beyond int64 and float range.
NUMBER_TOKENS: Final[tuple[bytes, ...]] = (
    b"NaN",
    b"nan",
    b"Infinity",
    b"-inf",
    b"1e309",
    b"1e-400",
    b"-0",
    b"0.1e1",
    b"18446744073709551616",
    b"1" + b"0" * 400,
    HUGE_INT,
)
_NUMBER: Final = re.compile(rb"-?[0-9]+(?:\.[0-9]+)?(?:[eE][-+]?[0-9]+)?")

# Little-endian integers that break length and count fields of binary records.
_WIDE_INTS: Final = (0, 1, 0x7F, 0xFF, 0x7FFF_FFFF, 0xFFFF_FFFF, 2**63 - 1, 2**64 - 1)

_Op = Callable[[st.DrawFn, bytearray], bytearray]


def _flip(draw: st.DrawFn, data: bytearray) -> bytearray:
    if data:
        i = draw(st.integers(0, len(data) - 1))
        data[i] ^= draw(st.integers(1, 255))
    return data


def _truncate(draw: st.DrawFn, data: bytearray) -> bytearray:
    return data[: draw(st.integers(0, len(data)))]


def _span(draw: st.DrawFn, data: bytearray) -> tuple[int, int]:
    start = draw(st.integers(0, len(data)))
    return start, draw(st.integers(start, min(len(data), start + 4096)))


def _duplicate(draw: st.DrawFn, data: bytearray) -> bytearray:
    start, end = _span(draw, data)
    at = draw(st.integers(0, len(data)))
    return data[:at] + data[start:end] + data[at:]


def _delete(draw: st.DrawFn, data: bytearray) -> bytearray:
    start, end = _span(draw, data)
    return data[:start] + data[end:]


def _insert_token(draw: st.DrawFn, data: bytearray, tokens: Sequence[bytes]) -> bytearray:
    at = draw(st.integers(0, len(data)))
    token = draw(st.sampled_from(tokens))
    replace = draw(st.integers(0, 24))  # overwrite what was there, e.g. a number
    return data[:at] + token + data[at + replace :]


def _number(draw: st.DrawFn, data: bytearray, tokens: Sequence[bytes]) -> bytearray:
    """Replace a number of the text with one of ``tokens``."""
    spans = [m.span() for m in _NUMBER.finditer(data)]
    if not spans:
        return data
    start, end = draw(st.sampled_from(spans))
    return data[:start] + draw(st.sampled_from(tokens)) + data[end:]


def _wide_int(draw: st.DrawFn, data: bytearray) -> bytearray:
    width = draw(st.sampled_from([1, 2, 4, 8]))
    if len(data) < width:
        return data
    at = draw(st.integers(0, len(data) - width))
    value = draw(st.sampled_from(_WIDE_INTS)) % (1 << (8 * width))
    data[at : at + width] = value.to_bytes(width, "little")
    return data


def _splice(draw: st.DrawFn, data: bytearray) -> bytearray:
    start, end = _span(draw, data)
    return data[:start] + draw(st.binary(max_size=32)) + data[end:]


_OPS: Final[dict[str, _Op]] = {
    "flip": _flip,
    "truncate": _truncate,
    "duplicate": _duplicate,
    "delete": _delete,
    "wide-int": _wide_int,
    "splice": _splice,
}


@st.composite
def mutated_bytes(draw: st.DrawFn, seed: bytes) -> bytes:
    """``seed`` after one to four byte mutations (flips, cuts, duplicated ranges, ...)."""
    ops: dict[str, _Op] = {
        **_OPS,
        "token": lambda draw, data: _insert_token(draw, data, list(TEXT_TOKENS)),
        "number": lambda draw, data: _number(draw, data, list(NUMBER_TOKENS)),
    }
    data = bytearray(seed)
    for name in draw(st.lists(st.sampled_from(sorted(ops)), min_size=1, max_size=4)):
        data = ops[name](draw, data)
    return bytes(data)


# --- mutations of JSON documents ----------------------------------------------------------

Json = Any
"""A parsed JSON (or TOML) document: dicts, lists, str, int, float, bool, None."""

JSON_ODDITIES: Final[tuple[Json, ...]] = (
    None,
    True,
    0,
    -1,
    2**63,
    -(2**64),
    10**30,
    1.5,
    -0.0,
    1e308,
    5e-324,
    math.nan,
    math.inf,
    -math.inf,
    "",
    "x",
    "left",
    "nan",
    "\udcff",  # a lone surrogate: not encodable as UTF-8
    [],
    {},
    [None],
    {"": None},
)

Path_ = tuple[str | int, ...]


def _oddity(draw: st.DrawFn) -> Json:
    # A copy: the lists and dicts among the oddities must not be changed in place later.
    return copy.deepcopy(draw(st.sampled_from(JSON_ODDITIES)))


def _paths(doc: Json, here: Path_ = ()) -> Iterator[Path_]:
    yield here
    if isinstance(doc, dict):
        for key, value in doc.items():
            yield from _paths(value, (*here, key))
    elif isinstance(doc, list):
        for i, value in enumerate(doc):
            yield from _paths(value, (*here, i))


def _get(doc: Json, path: Path_) -> Json:
    for step in path:
        doc = doc[step]
    return doc


# Numbers that keep a document's types but not its sense: zero, signs, extremes, NaN.
NUMBERS: Final[tuple[int | float, ...]] = (
    0,
    1,
    -1,
    0.5,
    1e-9,
    -1e-9,
    1e308,
    -1e308,
    5e-324,
    2**63,
    -(2**63) - 1,
    10**30,
    10**400,
    math.nan,
    math.inf,
    -math.inf,
)


def _strings(doc: Json) -> set[str]:
    """Every string of ``doc``, keys too: a vocabulary of names it knows."""
    if isinstance(doc, dict):
        return set(doc) | {s for v in doc.values() for s in _strings(v)}
    if isinstance(doc, list):
        return {s for v in doc for s in _strings(v)}
    return {doc} if isinstance(doc, str) else set()


def _other_list(draw: st.DrawFn, value: list[Json]) -> list[Json]:
    """``value`` with an item dropped or duplicated, reversed, or emptied."""
    i = draw(st.integers(0, len(value) - 1))
    op = draw(st.sampled_from(["drop", "duplicate", "reverse", "empty"]))
    if op == "drop":
        return value[:i] + value[i + 1 :]
    if op == "duplicate":
        return [*value[: i + 1], copy.deepcopy(value[i]), *value[i + 1 :]]
    return value[::-1] if op == "reverse" else []


def _same_type(draw: st.DrawFn, value: Json, words: Sequence[str]) -> Json:
    """Another value of the type of ``value``: what a schema lets through."""
    if isinstance(value, bool):
        other: Json = not value
    elif isinstance(value, int | float):
        other = draw(st.sampled_from(NUMBERS))
    elif isinstance(value, str):
        other = draw(st.sampled_from([*words, "", "x", "\udcff"]))
    elif isinstance(value, list) and value:
        other = _other_list(draw, value)
    elif isinstance(value, dict) and value:
        drop = draw(st.sampled_from(sorted(value)))
        other = {k: v for k, v in value.items() if k != drop}
    else:
        other = _oddity(draw)
    return other


def _mutate_at(draw: st.DrawFn, doc: Json, path: Path_, words: Sequence[str]) -> Json:
    """Return ``doc`` with one change at ``path`` (the root: the document replaced).

    Most changes keep the type (so that the document passes its schema and reaches the
    code behind it); some drop the key, duplicate a list item, add a key or put a value
    of another type.
    """
    if not path:
        return _oddity(draw)
    parent = _get(doc, path[:-1])
    key = path[-1]
    value = copy.deepcopy(parent[key])
    op = draw(
        st.sampled_from(["same-type"] * 4 + ["drop", "duplicate", "wrong-type", "unknown-key"])
    )
    if op == "same-type":
        parent[key] = _same_type(draw, value, words)
    elif op == "drop":
        del parent[key]
    elif op == "duplicate" and isinstance(parent, list):
        parent.insert(int(key), value)
    elif op == "unknown-key" and isinstance(parent, dict):
        parent[draw(st.sampled_from(["extra", "", *words[:8]]))] = value
    else:
        parent[key] = _oddity(draw)
    return doc


@st.composite
def mutated_json(draw: st.DrawFn, doc: Json) -> Json:
    """A deep copy of ``doc`` with one to three changes: keys dropped, wrong types, ..."""
    result: Json = copy.deepcopy(doc)
    words = sorted(_strings(doc))
    for _ in range(draw(st.integers(1, 3))):
        paths = list(_paths(result))
        result = _mutate_at(draw, result, draw(st.sampled_from(paths)), words)
    return result


def json_bytes(doc: Json) -> bytes:
    """``doc`` as JSON text; NaN and infinities become the non-standard tokens."""
    return json.dumps(doc, indent=1).encode("utf-8", errors="surrogateescape")
