"""The version of ttm-pipe (read by the build backend too)."""

__version__ = "0.1.0"
