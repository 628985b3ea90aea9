"""How well a learned model does: against a ground truth, and without one.

* :mod:`~pipeline.model.evaluation.truth`: the ground truth of a task (plain data);
* :mod:`~pipeline.model.evaluation.scoring`: learned constraints scored against it;
* :mod:`~pipeline.model.evaluation.learning`: learning scenarios, demonstrations added
  one at a time (the paper's evaluation);
* :mod:`~pipeline.model.evaluation.validation`: a model's checks on demonstrations it
  has not seen (cross-validation, no truth needed).
"""
