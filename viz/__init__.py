"""Rerun views of runs and datasets (the supervisor issue fills this package)."""
