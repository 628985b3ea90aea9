"""Development tools loaded by the linters (not part of the package)."""
