"""The command line as a user meets it: output, JSON, exit codes."""

import json
import subprocess
import sys

import pytest


def mjx_compose(*args):
    return subprocess.run([sys.executable, "-m", "mjx_compose.app.cli", *args],
                          capture_output=True, text=True, timeout=600)


def test_models_lists_both_models_with_dof_and_mass():
    out = mjx_compose("models")
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert any(line.split()[:3] == ["planar", "16", "89.57"] for line in lines)
    assert any(line.split()[:3] == ["skeleton", "37", "89.57"] for line in lines)


def test_models_json_is_one_object():
    out = mjx_compose("models", "--json")
    assert out.returncode == 0, out.stderr
    models = json.loads(out.stdout)["models"]
    assert models["planar"]["dof"] == 16 and models["skeleton"]["dof"] == 37
    assert abs(models["skeleton"]["total_mass_kg"] - 89.57) < 0.01


@pytest.mark.parametrize("args", [
    ("models", "--model", "nosuch"),
    ("run", "--model", "nosuch"),
    ("run", "--controller", "nosuch"),
    ("run", "--seconds", "-1"),
    ("run", "--push-force", "nan"),
    ("nosuch",),
])
def test_bad_input_exits_2_with_one_line(args):
    out = mjx_compose(*args)
    assert out.returncode == 2
    assert len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert out.stderr.startswith("error:")
    assert "Traceback" not in out.stderr


def test_unknown_model_message_lists_the_known_names():
    out = mjx_compose("models", "--model", "nosuch")
    assert "planar" in out.stderr and "skeleton" in out.stderr
