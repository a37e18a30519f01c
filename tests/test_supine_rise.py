"""supine-to-crouch and the supine-rise scenario: lying face up, the skeleton equipped with
supine-to-crouch in place of roll-over sits up onto its feet and stands, without rolling
over onto its front."""

import mujoco
import numpy as np
import pytest

from controllers import make_controller, poses
from controllers.registry import automatic_names, controller_names, known_names, repertoire
from mjx_compose import sensors as sensing
from mjx_compose.app.scenarios import (SUPINE_RISE_ROLL_DEG, run_scenario, scenario_repertoire,
                                       start_state)
from mjx_compose.errors import UserError
from mjx_compose.physics import State


def _margins(model, qpos, qvel) -> tuple[float, bool]:
    data = mujoco.MjData(model.mj_model)
    data.qpos[:], data.qvel[:] = qpos, qvel
    mujoco.mj_forward(model.mj_model, data)
    state = State(data.qpos.astype(np.float32), data.qvel.astype(np.float32), np.float32(0))
    controller = make_controller(model, "supine-to-crouch")
    s = sensing.read(model, data)
    return float(controller.pre(s, state)), bool(controller.post(s, state))


def test_it_bids_lying_face_up_and_counts_the_squat_crouch_to_stand_starts_from(skeleton):
    lying_pre, lying_post = _margins(skeleton, *poses.lying_state(skeleton, face_down=False))
    assert lying_pre > 0 and not lying_post
    assert _margins(skeleton, *poses.lying_state(skeleton, face_down=True))[0] < 0
    standing_pre, standing_post = _margins(skeleton, *poses.standing_state(skeleton))
    assert standing_pre < 0 and not standing_post
    assert _margins(skeleton, *poses.held_squat_state(skeleton))[1]


def test_it_stands_in_for_roll_over_only_where_a_scenario_asks():
    assert "supine-to-crouch" not in controller_names("skeleton")
    assert "supine-to-crouch" in known_names("skeleton")
    swapped = repertoire("skeleton", ["supine-to-crouch"])
    assert "roll-over" not in swapped and "supine-to-crouch" in swapped
    assert set(swapped) - {"supine-to-crouch"} == set(controller_names("skeleton")) - {"roll-over"}
    assert "supine-to-crouch" in automatic_names("skeleton", ["supine-to-crouch"])
    assert scenario_repertoire("skeleton", "supine-rise")[0] == swapped
    assert scenario_repertoire("skeleton", "getup-supine")[0] == controller_names("skeleton")


def test_supine_rise_is_refused_on_the_planar_robot_before_it_runs():
    with pytest.raises(UserError, match="needs supine-to-crouch"):
        run_scenario("planar", "supine-rise")


def test_each_seed_lies_face_up_in_its_own_pose(skeleton):
    qpos = [start_state(skeleton, "supine-rise", seed)[0] for seed in range(6)]
    assert len({q.tobytes() for q in qpos}) == 6
    np.testing.assert_array_equal(qpos[2], start_state(skeleton, "supine-rise", 2)[0])
    data = mujoco.MjData(skeleton.mj_model)
    for q in qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(skeleton.mj_model, data)
        axes = data.xmat[skeleton.pelvis_body].reshape(3, 3)
        assert axes[2, 0] > np.cos(np.deg2rad(SUPINE_RISE_ROLL_DEG + 10))  # facing up
        assert data.xpos[skeleton.pelvis_body][2] < 0.2


@pytest.mark.slow
@pytest.mark.parametrize("seed", [9300, 9301])
def test_lying_face_up_it_rises_without_rolling_over_and_ends_balanced(seed):
    result, _ = run_scenario("skeleton", "supine-rise", seed)
    chain = [link["controller"] for link in result["chain"]]
    assert chain[:3] == ["supine-to-crouch", "crouch-to-stand", "balance"]
    assert "roll-over" not in chain and "prone-to-kneel" not in chain
    assert result["ended_balanced"]
