"""Planning a learned model in memory: the plan stage's steps, which the report shares.

:func:`plan_model` plans a model's actions with :class:`PlanOptions`, an option the
model cannot serve being a usage error; :func:`plan_timeline` draws a plan. The plan
stage (:mod:`pipeline.stages.plan`) writes what they give; the report stage
(:mod:`pipeline.stages.report`) shows the plan of all actions on its page.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Final

import pandas as pd
from matplotlib.figure import Figure

from pipeline.errors import UsageError
from pipeline.io.plan import plan_observations
from pipeline.limits import MAX_PLAN_ACTIONS
from pipeline.model.actions import Hand
from pipeline.model.constraints.task import TaskConstraints
from pipeline.model.planning.plan import (
    DEFAULT_MARGIN,
    DEFAULT_TARGET_MIN_STD,
    OrderKey,
    Plan,
    PlanConfig,
)
from pipeline.model.planning.synchronise import plan_task
from pipeline.plots.timeline import timeline_figure

__all__ = ["PlanOptions", "plan_model", "plan_timeline", "unknown_actions"]

_LISTED: Final = 5  # actions of the model an error about unknown ones lists


@dataclass(frozen=True, slots=True)
class PlanOptions:
    """Parameters of the plan stage (see :class:`~pipeline.model.planning.plan.PlanConfig`).

    Attributes:
        actions: The actions to plan; ``None``: all of the model's.
        order: How a hand's actions are ordered where no constraint does.
        margin: Seconds by which strict point relations clear the equality margin.
        min_std: Least std (s) of a target.
        durations: action -> (least, greatest) duration, instead of the observed range.
        hands: action -> the hand that must do it.
        demo_id: Demonstration id of the plan's messages in the MCAP file.
        origin: Time (s since the epoch) of the plan's start in the MCAP file.
    """

    actions: tuple[str, ...] | None = None
    order: OrderKey = "best"
    margin: float = DEFAULT_MARGIN
    min_std: float = DEFAULT_TARGET_MIN_STD
    durations: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    hands: Mapping[str, Hand] = field(default_factory=dict)
    demo_id: str = "plan"
    origin: float = 0.0

    def config(self) -> PlanConfig:
        """The model's parameters among these."""
        return PlanConfig(self.order, self.margin, self.min_std, self.durations, self.hands)


def unknown_actions(model: TaskConstraints, actions: Sequence[str] | None) -> str | None:
    """Why ``actions`` cannot all be planned: the ones the model lacks, and what it has.

    ``None`` when the model has every one (or ``actions`` is ``None``: all of them).
    """
    unknown = [a for a in dict.fromkeys(actions or ()) if a not in model.actions]
    if not unknown:
        return None
    known = model.actions
    listed = ", ".join(repr(a) for a in known[:_LISTED])
    more = f" and {len(known) - _LISTED} more" if len(known) > _LISTED else ""
    msg = (
        f"no action{'s' if len(unknown) > 1 else ''} {', '.join(repr(a) for a in unknown)} "
        f"in the model; it has {len(known)} actions: {listed}{more}"
    )
    # A verb without its object ("hold" for "hold cup") is the likely slip.
    close = dict.fromkeys(m for a in unknown for m in difflib.get_close_matches(a, known, 2))
    if close:
        msg += f"; did you mean {' or '.join(repr(a) for a in close)}?"
    return msg


def plan_model(model: TaskConstraints, options: PlanOptions | None = None) -> Plan:
    """Plan a model's actions; an option the model cannot serve is a usage error.

    Raises:
        UsageError: An action is not in the model, or an option is out of range.
        InfeasibleError: The constraints cannot hold together (naming them).
    """
    options = options or PlanOptions()
    if (msg := unknown_actions(model, options.actions)) is not None:
        raise UsageError(msg)
    count = len(set(options.actions)) if options.actions is not None else len(model.actions)
    if count > MAX_PLAN_ACTIONS:
        msg = f"a plan takes at most {MAX_PLAN_ACTIONS} actions, got {count}: select some"
        raise UsageError(msg)
    try:
        return plan_task(model, options.actions, options.config())
    except ValueError as err:
        raise UsageError(str(err)) from None


def plan_timeline(plan: Plan, title: str = "") -> Figure:
    """The plan drawn as a timeline, one row per hand."""
    observations = plan_observations(plan)
    table = pd.DataFrame(
        {
            "demo_id": [o.demo_id for o in observations],
            "hand": [o.hand for o in observations],
            "action": [o.action for o in observations],
            "start_ns": [o.start_ns for o in observations],
            "end_ns": [o.end_ns for o in observations],
        }
    )
    return timeline_figure(table, ["plan"], title, xlabel="time since the plan's start [s]")
