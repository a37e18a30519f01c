"""The skeleton's stunt: it sits on a chair the seed draws and rises on command, is pushed
over once balanced, falls, gets up on its own and ends balanced."""

import numpy as np
import pytest

from mjx_compose.app.scenarios import (SKELETON_STUNT_PUSH_DEG, SKELETON_STUNT_PUSH_N,
                                       STUNT_RANGES, SkeletonStuntWatch,
                                       random_chair, run_scenario, scenario_controllers,
                                       scenario_layout, skeleton_stunt_push)
from mjx_compose.errors import UserError


def test_its_layout_is_the_seeds_chair_alone_and_stairs_are_refused():
    layout = scenario_layout("stunt", 7, model_name="skeleton")
    assert (layout.seat_height, layout.chair_gap) == random_chair(7)
    assert layout.stair_steps is None and layout.stairs_distance is None
    with pytest.raises(UserError, match="stair-steps"):
        scenario_layout("stunt", 7, stair_steps=3, model_name="skeleton")
    assert scenario_layout("stunt", 7).stair_steps in range(STUNT_RANGES["stair_steps"][0],
                                                            STUNT_RANGES["stair_steps"][1] + 1)
    assert scenario_controllers("skeleton", "stunt") == ("stand-to-sit", "sit-to-crouch")
    assert "walk" in scenario_controllers("planar", "stunt")


def test_each_seed_draws_a_push_from_behind_away_from_the_chair():
    pushes = [skeleton_stunt_push(seed) for seed in range(200)]
    forces, directions = np.array(pushes).T
    assert SKELETON_STUNT_PUSH_N[0] <= forces.min() and forces.max() <= SKELETON_STUNT_PUSH_N[1]
    ahead = (directions + 180.0) % 360.0 - 180.0  # degrees from straight ahead
    assert np.abs(ahead).max() <= SKELETON_STUNT_PUSH_DEG
    assert (ahead < -20).sum() > 30 and (ahead > 20).sum() > 30
    assert skeleton_stunt_push(5) == skeleton_stunt_push(5)


class _Stub:
    """What the watch reads of a supervisor: the time, who is active, and its commands."""

    def __init__(self, names):
        self.names, self.active, self.commands = names, 0, []
        self.data = type("Data", (), {"time": 0.0})()

    def command(self, command):
        self.commands.append(command.controller)


def test_the_push_comes_only_once_balance_has_held_after_the_rise(skeleton):
    names = ["balance", "default", "sit-to-crouch", "stand-to-sit"]
    stub, watch = _Stub(names), SkeletonStuntWatch(skeleton, names, 600.0, 90.0)
    for step in range(int(12.0 / skeleton.dt)):
        stub.data.time = step * skeleton.dt
        stub.active = 0 if stub.data.time < 0.5 or stub.data.time > 7.0 else 2
        watch(stub)
    assert stub.commands == ["stand-to-sit", "sit-to-crouch"]
    assert watch.push_start == pytest.approx(8.0, abs=3 * skeleton.dt)
    assert np.linalg.norm(watch.push(watch.push_start + 0.1)) == pytest.approx(600.0)
    assert not watch.push(watch.push_start - 0.01).any()
    assert not watch.push(watch.push_start + 0.25).any()


@pytest.mark.slow
def test_it_sits_rises_is_pushed_over_gets_up_and_ends_balanced():
    result, _ = run_scenario("skeleton", "stunt", 9500)
    chain = [link["controller"] for link in result["chain"]]
    assert chain[:5] == ["balance", "stand-to-sit", "sit-to-crouch", "crouch-to-stand",
                         "balance"]
    assert "fall" in chain and chain[-1] == "balance"
    assert result["stunt"]["push_start_s"] is not None
    assert result["stunt_completed"] and result["ended_balanced"]
