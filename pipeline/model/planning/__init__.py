"""Timed plans on simple temporal networks.

* :mod:`~pipeline.model.planning.stn`: simple temporal networks, and Allen relations as
  bounds on their time points;
* :mod:`~pipeline.model.planning.hands`: which hand does each action;
* :mod:`~pipeline.model.planning.orders`: the orders of one hand's actions that keep a
  network consistent;
* :mod:`~pipeline.model.planning.synchronise`: timed bimanual plans from a learned model
  (the paper's synchronisation of movement primitives), of the types in
  :mod:`~pipeline.model.planning.plan`.
"""
