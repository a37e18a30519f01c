"""Opening a Rerun recording from the command line."""

from __future__ import annotations

import os
import pathlib
import shutil
import sys


def rerun_command(path) -> str:
    """How to open a recording: the `rerun` viewer beside this Python (a venv's bin/,
    which need not be on PATH), else plain `rerun`."""
    beside = pathlib.Path(sys.executable).parent / "rerun"
    found = shutil.which("rerun")
    if beside.exists() and (found is None or pathlib.Path(found).resolve() != beside.resolve()):
        return f"{os.path.relpath(beside)} {path}"
    return f"rerun {path}"
