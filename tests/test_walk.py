"""The walk: started and stopped on command, the walk scenario, and commands refused."""

import json

import numpy as np
import pytest

from test_cli import mjx_compose


def test_walk_scenario_walks_the_distance_stops_and_ends_balanced():
    out = mjx_compose("run", "--scenario", "walk", "--walk-distance", "2", "--json")
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads(out.stdout)
    walk = result["walk"]
    assert walk["reached"] and not walk["fell"]
    assert 0.3 < walk["speed_mps"] < 1.2
    assert [link["controller"] for link in result["chain"]] == ["balance", "walk", "balance"]
    assert result["ended_balanced"]
    assert any(e["text"] == "user asks walk to stop" for e in result["events"])
    assert result["push_start_s"] is None  # no push unless one is asked for


def test_a_stop_for_a_controller_that_cannot_stop_is_refused_and_the_run_goes_on():
    out = mjx_compose("run", "--scenario", "push-recovery", "--push-force", "0",
                      "--seconds", "1.5", "--command", "1.0:stop")
    assert out.returncode == 0, out.stderr[-2000:]
    assert "refused: stop: the active controller, balance, does not stop on command" in out.stdout
    assert "ended upright and balanced" in out.stdout


def test_a_command_whose_preconditions_do_not_hold_is_refused_with_its_reason():
    out = mjx_compose("run", "--scenario", "getup-prone", "--seconds", "4",
                      "--command", "0.2:walk", "--json")
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads(out.stdout)
    refused = [e for e in result["events"] if e["kind"] == "refused"]
    assert len(refused) == 1 and refused[0]["text"].startswith("walk: its pre-conditions")
    assert "walk" not in [link["controller"] for link in result["chain"]]


@pytest.mark.parametrize("args, message", [
    (["--scenario", "walk", "--walk-distance", "-1"], "--walk-distance: expected a positive"),
    (["--scenario", "walk", "--command", "2.0:fly"], "unknown controller"),
    (["--scenario", "walk", "--command", "later:stop"], "malformed command"),
    (["--scenario", "walk", "--model", "skeleton"], "needs walk; the skeleton model"),
])
def test_bad_walk_input_exits_2_with_one_line(args, message):
    out = mjx_compose("run", *args)
    assert out.returncode == 2, out.stderr
    assert message in out.stderr and len(out.stderr.strip().splitlines()) == 1


def test_sampled_alone_a_walk_steps_off_stops_on_its_own_and_is_labelled_a_success(planar):
    """The sampler runs walk batched in MJX and sends it the stop `stop_after` s in: from
    its nominal state and gentle pushes it walks, stops and stands (success), and the
    label takes longer than the stop's delay."""
    from controllers import make_controller
    from mjx_compose import sampler

    walk = make_controller(planar, "walk")
    config = sampler.SamplerConfig(chunk_size=8, max_force=20.0, max_target_offset=0.02)
    batch = sampler.sample(planar, walk, 8, 0, config)
    assert np.all(batch.outcome == sampler.SUCCESS)
    assert np.all(batch.steps * planar.dt > walk.stop_after + 0.5)
