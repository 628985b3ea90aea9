"""Temporal relations between two actions, crisp and fuzzy.

* :mod:`~pipeline.model.relations.allen`: the 13 Allen relations, their time point
  conditions on the four keypoint differences, and their composition;
* :mod:`~pipeline.model.relations.fuzzy`: an APKM's degrees of membership to the point
  and interval relations (the paper's fuzzy relations);
* :mod:`~pipeline.model.relations.network`: path consistency on networks of relation
  sets, the one implementation the learner, the scoring and the truth share.
"""
