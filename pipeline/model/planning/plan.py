"""Timed bimanual plans: what :func:`~pipeline.model.planning.synchronise.plan_task` makes.

A plan gives each selected action a hand, a start and an end; its targets say how
close the timing came to the SSTTC means and mean durations it aimed at, and its
parameters what it was made with (``plan.json`` stores all of it).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Final, Literal, get_args

from pipeline.defaults import DEFAULT_EPSILON, DEFAULT_MARGIN, DEFAULT_TARGET_MIN_STD, OrderKey
from pipeline.model.actions import Hand
from pipeline.model.constraints.task import STTC
from pipeline.model.relations.allen import KeypointName, Relation

__all__ = [
    "DEFAULT_MARGIN",
    "DEFAULT_TARGET_MIN_STD",
    "ORDER_KEYS",
    "PLAN_RESOLUTION",
    "OrderKey",
    "Plan",
    "PlanConfig",
    "PlanParameters",
    "PlanTarget",
    "PlannedAction",
    "TargetKeypoints",
    "ssttcs_within_one_std",
    "within_one_std",
]

ORDER_KEYS: Final[tuple[OrderKey, ...]] = get_args(OrderKey)
TargetKeypoints = KeypointName | Literal["duration"]
"""What a plan's target measures: an SSTTC's keypoint difference, or a duration."""

PLAN_RESOLUTION: Final = 1e-9  # s: a difference of two times rounded to ns is this far off


@dataclass(frozen=True, slots=True)
class PlanConfig:
    """Parameters of a plan.

    Attributes:
        order: Key that orders a hand's actions where no constraint does.
        margin: Seconds by which a strict point relation clears the equality margin
            (and an equal one stays inside it).
        min_std: Least std (s) of a target, so that no weight is infinite.
        durations: action -> (least, greatest) duration (s), instead of the observed
            range; equal bounds fix the duration (e.g. to that of a robot's MP).
        hands: action -> the hand that must do it (e.g. the arm that holds a tool).
    """

    order: OrderKey = "best"
    margin: float = DEFAULT_MARGIN
    min_std: float = DEFAULT_TARGET_MIN_STD
    durations: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    hands: Mapping[str, Hand] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class PlanParameters:
    """What a plan was made with: the model's margin, the config, the actions asked for.

    Attributes:
        epsilon: The model's equality margin (s).
        config: The planner's settings.
        actions: The selection asked for; ``None``: all of the model's actions.
    """

    epsilon: float = DEFAULT_EPSILON
    config: PlanConfig = field(default_factory=PlanConfig)
    actions: tuple[str, ...] | None = None

    def as_dict(self) -> dict[str, Any]:
        """Plain values as ``plan.json`` writes them."""
        c = self.config
        return {
            "epsilon": self.epsilon,
            "order": c.order,
            "margin": c.margin,
            "min_std": c.min_std,
            "actions": list(self.actions) if self.actions is not None else None,
            "durations": {a: list(b) for a, b in sorted(c.durations.items())},
            "hands": dict(sorted(c.hands.items())),
        }

    @classmethod
    def of(cls, data: Mapping[str, Any]) -> PlanParameters:
        """The parameters of a file's plain values (its schema checked).

        >>> p = PlanParameters(0.1, PlanConfig(durations={"a": (1.0, 2.0)}), ("a",))
        >>> PlanParameters.of(p.as_dict()) == p
        True
        """
        config = PlanConfig(
            order=data["order"],
            margin=float(data["margin"]),
            min_std=float(data["min_std"]),
            durations={a: (float(lo), float(hi)) for a, (lo, hi) in data["durations"].items()},
            hands=dict(data["hands"]),
        )
        actions = data["actions"]
        return cls(float(data["epsilon"]), config, tuple(actions) if actions is not None else None)


@dataclass(frozen=True, slots=True)
class PlannedAction:
    """One action of a plan: its hand, and start and end in seconds from the plan's start."""

    action: str
    hand: Hand
    start: float
    end: float

    @property
    def duration(self) -> float:
        """End minus start (s)."""
        return self.end - self.start


@dataclass(frozen=True, slots=True)
class PlanTarget:
    """A soft target of a plan and the value the plan gives it.

    ``keypoints`` is an SSTTC's (``"end-start"``: e1 - s2) or ``"duration"`` (then
    ``a2 == a1`` and ``relation`` is ``None``); ``weight`` is 1 / std^2 per second
    of deviation.
    """

    a1: str
    a2: str
    relation: Relation | None
    keypoints: TargetKeypoints
    mean: float
    std: float
    weight: float
    value: float

    @property
    def deviation(self) -> float:
        """The plan's value minus the target's mean (s)."""
        return self.value - self.mean


@dataclass(frozen=True, slots=True)
class Plan:
    """A timed bimanual plan.

    Attributes:
        actions: The planned actions, by start, then hand, then id.
        sttcs: The STTCs between them (the hard constraints), in the model's order.
        targets: Duration targets by action, then SSTTC targets in the model's order.
        orders: The actions of each hand in the order it does them.
        cost: The weighted sum of absolute deviations the plan reaches.
        parameters: What it was made with.
    """

    actions: tuple[PlannedAction, ...]
    sttcs: tuple[STTC, ...]
    targets: tuple[PlanTarget, ...]
    orders: Mapping[Hand, tuple[str, ...]]
    cost: float
    parameters: PlanParameters

    def action(self, action: str) -> PlannedAction:
        """The planned action ``action``.

        Raises:
            KeyError: The plan does not have it.
        """
        for a in self.actions:
            if a.action == action:
                return a
        raise KeyError(action)

    @property
    def makespan(self) -> float:
        """Seconds from the plan's start to its last end."""
        return max((a.end for a in self.actions), default=0.0)


def within_one_std(plan: Plan, target: PlanTarget) -> bool:
    """Whether ``plan`` gives ``target`` a value within one std of its mean.

    The std is the one the plan was made to meet: the target's, at least the plan's
    ``min_std``. A target the timing puts exactly one std off (the least deviation
    beyond the std, zero, is often reached at the edge) counts as within: the times
    are rounded to nanoseconds, so the value may lie up to :data:`PLAN_RESOLUTION`
    beyond the edge.
    """
    band = max(target.std, plan.parameters.config.min_std)
    return abs(target.deviation) <= band + PLAN_RESOLUTION


def ssttcs_within_one_std(plan: Plan) -> tuple[int, int]:
    """How many of the plan's SSTTC targets lie within one std of their mean, of how many.

    The one count of the ``plan:`` line, the report's plan section and the README's
    table of plans (:func:`within_one_std`); duration targets are not SSTTCs.
    """
    ssttcs = [t for t in plan.targets if t.keypoints != "duration"]
    return sum(within_one_std(plan, t) for t in ssttcs), len(ssttcs)
