"""`mjx-compose run --scenario`: the summary, JSON, the recording, and bad input."""

import json

import numpy as np
import pytest

from test_cli import mjx_compose


def test_getup_prone_scenario_ends_balanced_and_writes_a_recording(tmp_path):
    rrd = tmp_path / "prone.rrd"
    out = mjx_compose("run", "--model", "planar", "--scenario", "getup-prone", "--seconds", "8",
                      "--rrd", str(rrd), "--json")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    chain = [link["controller"] for link in result["chain"]]
    assert result["ended_balanced"] and chain[-1] == "balance"
    assert {"prone-to-kneel", "kneel-to-crouch", "crouch-to-stand"} <= set(chain)
    assert result["rrd"] == str(rrd) and rrd.stat().st_size > 10_000


def test_push_start_and_duration_are_honoured():
    out = mjx_compose("run", "--scenario", "push-recovery", "--push-force", "300",
                      "--push-start", "2.0", "--push-duration", "0.3", "--seconds", "3.5", "--json")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert (result["push_start_s"], result["push_duration_s"]) == (2.0, 0.3)
    chain = result["chain"]
    assert chain[0]["controller"] == "balance"  # standing until the push comes
    assert 2.0 < chain[1]["start"] < 3.5 and "fall" in [link["controller"] for link in chain]


@pytest.mark.parametrize("args, message", [
    (["--scenario", "cartwheel"], "unknown scenario 'cartwheel'"),
    (["--scenario", "push-recovery", "--command", "2.0:sit"], "unknown controller"),
    (["--scenario", "push-recovery", "--command", "soon:crouch"], "malformed command"),
    (["--scenario", "push-recovery", "--push-band", "huge"], "unknown push band"),
    (["--scenario", "push-recovery", "--push-duration", "-1"], "--push-duration: expected a non-negative"),
    (["--scenario", "walk", "--model", "skeleton"], "needs walk"),
    (["--scenario", "push-recovery", "--preconditions", "no/such/folder"], "not a folder"),
])
def test_bad_scenario_input_exits_2_with_one_line(args, message):
    out = mjx_compose("run", *args)
    assert out.returncode == 2, out.stderr
    assert message in out.stderr and len(out.stderr.strip().splitlines()) == 1


def test_preconditions_learned_for_another_model_are_refused(tmp_path):
    from learning.kernels import KernelParams
    from learning.precondition import LearnedPrecondition
    from mjx_compose.model import load_model
    from mjx_compose.sampler import feature_names

    skeleton = load_model("skeleton")
    names = feature_names(skeleton)
    d = len(names)
    LearnedPrecondition("skeleton", skeleton.xml_sha256, "balance", names,
                        KernelParams("rbf", 0.1, 3, 0.0), np.zeros((2, d), np.float32),
                        np.ones(2, np.float32), 0.0, 0.0, np.zeros(d, np.float32),
                        np.ones(d, np.float32), {}).save(tmp_path / "pre" / "balance")
    before = sorted(p.name for p in (tmp_path / "pre" / "balance").iterdir())
    out = mjx_compose("run", "--scenario", "push-recovery", "--preconditions",
                      str(tmp_path / "pre"))
    assert out.returncode == 2
    assert "for model 'skeleton', not 'planar'" in out.stderr
    assert sorted(p.name for p in (tmp_path / "pre" / "balance").iterdir()) == before


def _saved(folder, controller, bias):
    from learning.kernels import KernelParams
    from learning.precondition import LearnedPrecondition
    from mjx_compose.model import load_model
    from mjx_compose.sampler import feature_names

    planar = load_model("planar")
    names = feature_names(planar)
    d = len(names)
    LearnedPrecondition("planar", planar.xml_sha256, controller, names,
                        KernelParams("rbf", 0.1, 3, 0.0), np.zeros((2, d), np.float32),
                        np.ones(2, np.float32), bias, 0.0, np.zeros(d, np.float32),
                        np.ones(d, np.float32), {}).save(folder / controller)


def test_two_learns_combine_and_the_last_wins_where_both_learned_a_controller(tmp_path):
    """`--preconditions A,B`: a repertoire's learn and a learn of one controller added."""
    from mjx_compose.app.scenarios import load_preconditions
    from mjx_compose.model import load_model

    _saved(tmp_path / "a", "balance", 1.0)
    _saved(tmp_path / "a", "fall", 1.0)
    _saved(tmp_path / "b", "balance", 2.0)
    names = ["balance", "fall", "crouch-to-stand"]
    planar = load_model("planar")
    learned = load_preconditions(planar, f"{tmp_path / 'a'},{tmp_path / 'b'}", names)
    assert sorted(learned) == ["balance", "fall"]
    assert learned["balance"].intercept == 2.0 and learned["fall"].intercept == 1.0
    out = mjx_compose("run", "--scenario", "push-recovery", "--preconditions",
                      f"{tmp_path / 'a'},{tmp_path / 'missing'}")
    assert out.returncode == 2 and "missing: not a folder" in out.stderr
