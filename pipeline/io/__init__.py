"""Files in and out: recording readers and writers, artefacts, and the contracts.

Everything that touches a file lives here or in :mod:`pipeline.stages`; the model
(:mod:`pipeline.model`) never does.
"""
