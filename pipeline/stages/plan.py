"""The plan stage: ``constraints.json`` in; ``plan.json``, and optionally MCAP and a timeline, out.

Everything is computed before anything is written, and each file is written to a
temporary file and renamed: an infeasible request or a bad option writes nothing. The
planning of a model in memory, :func:`~pipeline.stages.planning.plan_model` and
:func:`~pipeline.stages.planning.plan_timeline` with their :class:`PlanOptions`, is in
:mod:`pipeline.stages.planning`, which the report shares; the names are importable from
here too.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from pipeline.errors import InfeasibleError, InputError, UsageError
from pipeline.io.atomic import atomic_output, check_destination
from pipeline.io.constraints import read_constraints
from pipeline.io.inputs import input_ref
from pipeline.io.plan import write_plan, write_plan_mcap
from pipeline.model.actions import HANDS, Hand
from pipeline.model.planning.plan import Plan
from pipeline.model.timebase import NS_PER_S
from pipeline.stages.htmlreport import png_bytes, svg_bytes
from pipeline.stages.planning import PlanOptions, plan_model, plan_timeline, unknown_actions

__all__ = [
    "PlanOptions",
    "PlanResult",
    "parse_actions",
    "parse_durations",
    "parse_hands",
    "plan",
    "plan_model",
    "plan_timeline",
]

_FIGURES: Final = (".png", ".svg")


def parse_actions(text: str | None) -> tuple[str, ...] | None:
    """``"a,b,c"`` -> the actions (``None``: all).

    Raises:
        UsageError: An empty name.
    """
    if text is None:
        return None
    names = tuple(a.strip() for a in text.split(","))
    if not all(names):
        msg = f'--actions takes "a,b,...", got {text!r}'
        raise UsageError(msg)
    return names


def _assignment(option: str, text: str) -> tuple[str, str]:
    action, sep, value = text.rpartition("=")
    if not sep or not action.strip() or not value.strip():
        msg = f'{option} takes "ACTION=VALUE", got {text!r}'
        raise UsageError(msg)
    return action.strip(), value.strip()


def parse_durations(texts: Sequence[str]) -> dict[str, tuple[float, float]]:
    """``"pour milk=3.2"`` (fixed) or ``"pour milk=2.5:4"`` (a range), in seconds.

    Raises:
        UsageError: Not of that form.
    """
    durations = {}
    for text in texts:
        action, value = _assignment("--duration", text)
        lo, _, hi = value.partition(":")
        try:
            durations[action] = (float(lo), float(hi or lo))
        except ValueError:
            msg = f'--duration takes "ACTION=SECONDS" or "ACTION=LEAST:GREATEST", got {text!r}'
            raise UsageError(msg) from None
    return durations


def parse_hands(texts: Sequence[str]) -> dict[str, Hand]:
    """``"hold cup=left"`` -> {"hold cup": "left"}.

    Raises:
        UsageError: Not of that form, or not a hand.
    """
    hands: dict[str, Hand] = {}
    for text in texts:
        action, value = _assignment("--hand", text)
        if value not in HANDS:
            msg = f"--hand takes left or right, got {value!r} in {text!r}"
            raise UsageError(msg)
        hands[action] = "left" if value == "left" else "right"
    return hands


@dataclass(frozen=True, slots=True)
class PlanResult:
    """What a plan run wrote."""

    output: Path
    plan: Plan
    mcap: Path | None
    timeline: Path | None


def plan(
    constraints: Path | str,
    output: Path | str,
    options: PlanOptions | None = None,
    *,
    mcap: Path | str | None = None,
    timeline: Path | str | None = None,
) -> PlanResult:
    """Plan the task of ``constraints`` and write ``output`` (and the MCAP and picture).

    Raises:
        InputError: The constraints file is missing or invalid.
        UsageError: An action is not in the model, an option is out of range, the
            picture's suffix is unknown, or an output is a folder or under a file.
        InfeasibleError: The constraints cannot hold together for the selection; the
            message names the conflicting constraints.
        OutputError: A file cannot be written.
    """
    options = options or PlanOptions()
    constraints, output = Path(constraints), Path(output)
    picture = Path(timeline) if timeline is not None else None
    _check_request(options, output, Path(mcap) if mcap is not None else None, picture)
    model = read_constraints(constraints)
    if (unknown := unknown_actions(model, options.actions)) is not None:
        msg = f"{constraints}: {unknown}"  # the model the names were looked up in
        raise UsageError(msg)
    chosen = options.actions if options.actions is not None else model.actions
    if missing := sorted(
        a for a in set(chosen) if a in model.actions and a not in model.durations
    ):
        msg = f"no duration statistics of {missing[0]!r}, which the plan needs"
        raise InputError(constraints, msg, "durations")
    try:
        result = plan_model(model, options)
    except InfeasibleError as err:  # the file whose constraints conflict, then which
        msg = f"{constraints}: {err}"
        raise InfeasibleError(msg, err.conflicts) from None
    source = input_ref(constraints, output)
    image = None
    if picture is not None:
        figure = plan_timeline(result, _title(result))
        image = png_bytes(figure) if picture.suffix.lower() == ".png" else svg_bytes(figure)
    if mcap is not None:
        origin_ns = round(options.origin * NS_PER_S)
        write_plan_mcap(result, Path(mcap), options.demo_id, origin_ns)
    if picture is not None and image is not None:
        with atomic_output(picture) as tmp:
            tmp.write_bytes(image)
    write_plan(result, output, source)  # last: a plan.json comes with its other files
    return PlanResult(output, result, Path(mcap) if mcap else None, picture)


def _check_request(
    options: PlanOptions, output: Path, mcap: Path | None, picture: Path | None
) -> None:
    """Refuse options out of range and outputs of the wrong kind, before any work.

    Raises:
        UsageError: The picture's suffix is unknown, the origin negative, or an output
            a folder or under a file.
    """
    if picture is not None and picture.suffix.lower() not in _FIGURES:
        msg = f"--timeline must end in {', '.join(_FIGURES)}, got {picture.name!r}"
        raise UsageError(msg)
    if not options.origin >= 0:
        msg = f"--origin must be >= 0 s since the epoch, got {options.origin}"
        raise UsageError(msg)
    # All three before the first is written: a plan.json comes with its other files.
    for dest in (output, mcap, picture):
        if dest is not None:
            check_destination(dest)


def _title(plan: Plan) -> str:
    return f"Plan of {len(plan.actions)} actions, {plan.makespan:.2f} s"
