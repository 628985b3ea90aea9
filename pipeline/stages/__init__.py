"""Stages: read inputs, call the model, write artefacts. The CLI calls these."""
