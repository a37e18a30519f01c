"""The envelope every benchmark writes around its results: how to rerun it and where it
ran (command line, commit, library versions, machine, date), so a number in
benchmarks/results/ can be traced and reproduced."""

from __future__ import annotations

import datetime
import json
import os
import pathlib
import platform
import subprocess
import sys
from importlib import metadata

FORMAT = "mjx-compose-benchmark/1"
PACKAGES = ("jax", "jaxlib", "mujoco", "mujoco-mjx", "scikit-learn", "numpy", "optax",
            "rerun-sdk")


def _commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                             cwd=pathlib.Path(__file__).parent, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def _cpu_model() -> str:
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def learn_summary(preconditions) -> dict | None:
    """Which `learn` made a pre-condition folder (`DIR/preconditions` beside its
    `DIR/report.json`): its rounds, harvest runs and work, or None."""
    if preconditions is None:
        return None
    from mjx_compose.app.scenarios import precondition_folders

    first, *others = precondition_folders(preconditions)
    if others:  # several folders: the first's learn, then the others'
        summary = learn_summary(first)
        return summary and {**summary, "combined_with": [learn_summary(o) for o in others]}
    report = pathlib.Path(preconditions).parent / "report.json"
    try:
        r = json.loads(report.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    settings = r.get("settings", {})
    controllers = [{key: row.get(key) for key in ("controller", "samples", "base_rate",
                                                  "precision", "recall", "support_vectors")}
                   for row in r.get("controllers", [])]
    return {"rounds": settings.get("rounds"), "runs": settings.get("runs"),
            "stunt_runs": settings.get("stunt_runs"), "n": settings.get("n"),
            "total_s": r.get("total_s", r.get("wall_s")), "controllers": controllers}


def provenance() -> dict:
    """This run's command line, commit and date (for a part of a file run on its own)."""
    return {"command": " ".join(["python", *sys.argv]), "commit": _commit(),
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}


def envelope(benchmark: str, results: dict) -> dict:
    return {"format": FORMAT, "benchmark": benchmark, **provenance(),
            "machine": {"cores": os.cpu_count(), "cpu": _cpu_model(),
                        "platform": platform.platform(), "python": platform.python_version()},
            "versions": {p: _version(p) for p in PACKAGES},
            "results": results}


def write(path, benchmark: str, results: dict) -> pathlib.Path:
    """Writes `results` in the envelope to `path` (a temporary file, then renamed)."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(envelope(benchmark, results), indent=2) + "\n")
    tmp.replace(path)
    return path


def read(path) -> dict:
    """A results file's envelope (files written before the envelope: their results)."""
    payload = json.loads(pathlib.Path(path).read_text())
    return payload if payload.get("format") == FORMAT else {"results": payload}
