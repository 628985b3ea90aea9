"""Validation without a ground truth: a model's checks on demonstrations it has not seen.

``ttm-pipe validate`` asks how well a model learned on some demonstrations describes
the others.

The demonstrations are split into k folds (:func:`assign_folds`), by demonstration or
by group (all demonstrations of one subject, say: :func:`groups_of`), so that no group
is on both sides. A model is learned on the other folds; each held-out demonstration is
then checked against it:

- **STTCs** (:func:`check_relations`): each observation pair of a1 and a2 is classified
  crisply with the model's equality margin, by
  :func:`~pipeline.model.constraints.baseline.relation_counts` (the rule of the symbolic baseline
  and of the truth); a pair that keeps the relation is kept, one of another relation
  violates it, and one that fits no relation under the margin (an interval no longer
  than twice the margin) is left out, as the baseline leaves it out. An STTC whose two
  actions do not both occur in a held-out demonstration is not checked there: it is
  neither kept nor violated.
- **SSTTCs** (:func:`check_gaussians`): the share of the held-out differences within one
  and within two standard deviations of its mean (a calibrated Gaussian gives 68.3 % and
  95.4 %). An SSTTC is one component of a GMM, so differences that belong to another
  component (another way of doing the task) fall outside it however well it is fitted:
  the shares are also given over the held-out differences the training GMM assigns to
  that component (the one :func:`~pipeline.model.constraints.inference.select_component` chose).

:func:`summarise` adds the checks up over demonstrations, folds, STTCs and SSTTCs: a
rate is violated observation pairs over checked ones, a share differences within over
differences, each summed before dividing. The learning curve repeats the folds with a
share of each fold's training demonstrations (:func:`training_subset`).
"""

from pipeline.defaults import DEFAULT_FOLDS
from pipeline.model.evaluation.validation.checks import (
    ONE_STD,
    TWO_STD,
    Block,
    Calibration,
    GaussianCheck,
    RelationCheck,
    Violations,
    check_gaussians,
    check_model,
    check_relations,
)
from pipeline.model.evaluation.validation.folds import assign_folds, groups_of, training_subset
from pipeline.model.evaluation.validation.summary import (
    DEFAULT_FRACTIONS,
    CurvePoint,
    FoldResult,
    FoldSummary,
    SsttcSummary,
    SttcSummary,
    Summary,
    Validation,
    summarise,
)

__all__ = [
    "DEFAULT_FOLDS",
    "DEFAULT_FRACTIONS",
    "ONE_STD",
    "TWO_STD",
    "Block",
    "Calibration",
    "CurvePoint",
    "FoldResult",
    "FoldSummary",
    "GaussianCheck",
    "RelationCheck",
    "SsttcSummary",
    "SttcSummary",
    "Summary",
    "Validation",
    "Violations",
    "assign_folds",
    "check_gaussians",
    "check_model",
    "check_relations",
    "groups_of",
    "summarise",
    "training_subset",
]
