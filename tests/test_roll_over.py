"""roll-over: the skeleton, lying face up, rolls onto its front toward the side it lies
tilted to, and hands over face down with its hands in for prone-to-kneel."""

import mujoco
import numpy as np
import pytest

from controllers import make_controller, poses
from controllers.registry import controller_names
from controllers.roll_over import (ROLL_JOINTS, TWIST_JOINTS, RollOver, default_config,
                                   side_pose)
from mjx_compose import sensors as sensing
from mjx_compose.physics import State
from mjx_compose.supervisor import Supervisor


def _margin(model, qpos, qvel) -> float:
    data = mujoco.MjData(model.mj_model)
    data.qpos[:], data.qvel[:] = qpos, qvel
    mujoco.mj_forward(model.mj_model, data)
    state = State(data.qpos.astype(np.float32), data.qvel.astype(np.float32), np.float32(0))
    return float(make_controller(model, "roll-over").pre(sensing.read(model, data), state))


def _pelvis_axes(model, qpos):
    data = mujoco.MjData(model.mj_model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model.mj_model, data)
    return data.xmat[model.pelvis_body].reshape(3, 3), data.xpos[model.pelvis_body].copy()


def _tilted_supine(model, roll_deg):
    angles = poses.supine_pose(model)
    qpos = poses.placed_qpos(model, angles, -np.pi / 2, roll=np.deg2rad(roll_deg))
    return poses.settled_state(model, qpos, angles)


def test_it_bids_only_for_a_figure_lying_face_up(skeleton):
    assert _margin(skeleton, *poses.lying_state(skeleton, face_down=False)) > 0
    assert _margin(skeleton, *poses.lying_state(skeleton, face_down=True)) < 0
    assert _margin(skeleton, *poses.standing_state(skeleton)) < 0


def test_it_is_the_skeletons_and_replaces_the_backward_roll(planar):
    assert "roll-over" in controller_names("skeleton")
    assert "supine-to-kneel" not in controller_names("skeleton")
    assert "roll-over" not in controller_names("planar")
    with pytest.raises(ValueError, match="cannot roll"):
        RollOver(planar)


def test_rolling_onto_the_left_side_is_the_right_side_roll_mirrored(skeleton):
    reach = default_config().reach
    right, left = side_pose(skeleton, reach, "r"), side_pose(skeleton, reach, "l")
    for joint, value in zip(ROLL_JOINTS, np.deg2rad(reach)):
        if "_near" in joint or "_far" in joint:  # the actuator it names on either path
            side_on_right, side_on_left = ("r", "l") if "_near" in joint else ("l", "r")
            base = joint.replace("_near", "").replace("_far", "")
            assert right[skeleton.actuator_index(f"{base}_{side_on_right}")] == pytest.approx(value)
            assert left[skeleton.actuator_index(f"{base}_{side_on_left}")] == pytest.approx(value)
        else:  # the trunk's twist and side bend turn the other way, its flexion does not
            i, sign = skeleton.actuator_index(joint), -1 if joint in TWIST_JOINTS else 1
            assert right[i] == pytest.approx(value) and left[i] == pytest.approx(sign * value)


@pytest.mark.slow
@pytest.mark.parametrize("roll_deg", [3.0, -3.0])
def test_it_rolls_onto_its_front_toward_the_lower_side_and_reports_success(
        skeleton, roll_deg):
    """Tilted 3 degrees (roll_deg > 0: the left side up), it rolls over that way: the
    pelvis ends face down, moved toward the side that was lower."""
    supervisor = Supervisor(skeleton, [make_controller(skeleton, n)
                                       for n in ("default", "roll-over")])
    qpos, qvel = _tilted_supine(skeleton, roll_deg)
    axes, start = _pelvis_axes(skeleton, qpos)
    lower_side = -np.sign(axes[2, 1]) * axes[:, 1]  # the pelvis's lateral axis, lower end
    supervisor.reset(qpos, qvel)
    while supervisor.data.time < RollOver.time_limit + 0.1:
        supervisor.step()
        if len(supervisor.record.events) == 2:
            break
    assert [e.text for e in supervisor.record.events] == [
        "default -> roll-over (bid)", "roll-over -> default (success)"]
    axes, end = _pelvis_axes(skeleton, supervisor.data.qpos)
    assert axes[2, 0] < -0.85  # face down
    assert (end - start)[:2] @ lower_side[:2] > 0.2
