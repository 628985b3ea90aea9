"""Synthetic benchmarks: tasks with known ground truth, demonstrated with label noise.

* :mod:`~pipeline.model.synthesis.taskspec`: task specs (actions, constraints, modes,
  annotation noise), built from a spec file's data by
  :mod:`~pipeline.model.synthesis.spec_builder`;
* :mod:`~pipeline.model.synthesis.executions`: the exhaustive planner that enumerates a
  spec's executions and samples demonstrations of them;
* :mod:`~pipeline.model.synthesis.annotation`: how people labelling video segment the
  true actions;
* :mod:`~pipeline.model.synthesis.truth`: the ground truth a learner should find.
"""
