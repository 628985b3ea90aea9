"""The pure model of ttm-pipe: plain data in, plain data out, no file access.

Only numpy, scipy, scikit-learn, networkx and pure standard modules may be imported
here (the allow-list contract in ``pyproject.toml``). The folders follow the paper:

* the data model: :mod:`~pipeline.model.actions` (actions, hands, observations),
  :mod:`~pipeline.model.occurrences` (repeated actions, numbered),
  :mod:`~pipeline.model.timebase` (nanoseconds, seconds, frames);
* :mod:`~pipeline.model.apkm`: the Action Pair Keypoint Model, the keypoint
  differences of :mod:`~pipeline.model.differences` fitted by the GMMs of
  :mod:`~pipeline.model.mixture`;
* :mod:`~pipeline.model.relations`: Allen's algebra, the fuzzy relations of an APKM,
  path consistency;
* :mod:`~pipeline.model.constraints`: STTCs, subtasks and SSTTCs inferred from the
  degrees, and the crisp baseline's degrees;
* :mod:`~pipeline.model.planning`: timed bimanual plans on simple temporal networks;
* :mod:`~pipeline.model.synthesis`: synthetic tasks, their exhaustive planner, label
  noise and ground truth;
* :mod:`~pipeline.model.evaluation`: scoring against a truth, learning scenarios, and
  validation without one.
"""

from pipeline.model.actions import HANDS, Hand, Observation, action_id
from pipeline.model.relations.allen import RELATIONS, Relation, classify, converse

__all__ = [
    "HANDS",
    "RELATIONS",
    "Hand",
    "Observation",
    "Relation",
    "action_id",
    "classify",
    "converse",
]
