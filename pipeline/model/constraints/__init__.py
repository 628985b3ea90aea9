"""The learned temporal task constraints and the steps that infer them.

* :mod:`~pipeline.model.constraints.task`: STTCs, SSTTCs and the task model that holds
  them (plain data);
* :mod:`~pipeline.model.constraints.inference`: from an APKM's degrees to a
  contradiction-free set of STTCs, and the SSTTCs of its STTCs;
* :mod:`~pipeline.model.constraints.subtasks`: subtasks and their precedences;
* :mod:`~pipeline.model.constraints.baseline`: the crisp, frequency-based degrees the
  paper compares with.
"""
