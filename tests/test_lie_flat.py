"""lie-flat: the skeleton, left by a fall rolled onto a side, lies flat for a get-up."""

import mujoco
import numpy as np
import pytest

from controllers import make_controller
from controllers.lie_flat import LieFlat, rolled_state
from controllers.registry import automatic_names, controller_names
from controllers import poses
from mjx_compose import sensors as sensing
from mjx_compose.app.scenarios import fallen_state
from mjx_compose.supervisor import Supervisor


def _pelvis_axes(model, qpos):
    data = mujoco.MjData(model.mj_model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model.mj_model, data)
    return data.xmat[model.pelvis_body].reshape(3, 3)


def _roll_deg(model, qpos) -> float:
    return float(np.rad2deg(np.arcsin(abs(_pelvis_axes(model, qpos)[2, 1]))))


def _margin(model, name, qpos, qvel) -> float:
    data = mujoco.MjData(model.mj_model)
    data.qpos[:], data.qvel[:] = qpos, qvel
    mujoco.mj_forward(model.mj_model, data)
    from mjx_compose.physics import State
    state = State(data.qpos.astype(np.float32), data.qvel.astype(np.float32), np.float32(0))
    return float(make_controller(model, name).pre(sensing.read(model, data), state))


def test_it_bids_only_for_a_figure_lying_rolled_onto_a_side(skeleton):
    assert _margin(skeleton, "lie-flat", *rolled_state(skeleton, 45.0)) > 0
    assert _margin(skeleton, "lie-flat", *rolled_state(skeleton, -40.0, face_down=False)) > 0
    assert _margin(skeleton, "lie-flat", *poses.lying_state(skeleton, face_down=True)) < 0
    assert _margin(skeleton, "lie-flat", *poses.standing_state(skeleton)) < 0


def _expected(model, name, qpos, qvel, elapsed=0.0) -> bool:
    data = mujoco.MjData(model.mj_model)
    data.qpos[:], data.qvel[:] = qpos, qvel
    mujoco.mj_forward(model.mj_model, data)
    controller = make_controller(model, name)
    memory = controller.init_memory()._replace(elapsed=np.float32(elapsed))
    return bool(controller.expected(sensing.read(model, data), None, memory))


@pytest.mark.parametrize("name", ["lie-flat", "roll-over"])
def test_started_standing_or_already_at_its_end_it_reports_failure(skeleton, name):
    """Otherwise every sample succeeds (a standing figure collapses and ends lying; a
    flat, or face-down, one is there already) and a learned pre-condition says yes
    everywhere, to a figure still falling and to one it has just laid flat."""
    start = rolled_state(skeleton, 45.0) if name == "lie-flat" else poses.lying_state(
        skeleton, face_down=False)
    at_end = poses.lying_state(skeleton, face_down=True)
    assert _expected(skeleton, name, *start)
    assert not _expected(skeleton, name, *poses.standing_state(skeleton))
    assert not _expected(skeleton, name, *at_end)
    assert _expected(skeleton, name, *at_end, elapsed=1.0)  # it got there itself


def test_it_is_the_skeletons_alone(planar):
    assert "lie-flat" not in controller_names("planar")
    with pytest.raises(ValueError, match="cannot roll"):
        LieFlat(planar)


@pytest.mark.slow
@pytest.mark.parametrize("roll_deg, face_down", [(45.0, True), (-45.0, True), (45.0, False)])
def test_from_rolled_onto_a_side_it_lies_flat_the_nearer_way_and_reports_success(
        skeleton, roll_deg, face_down):
    supervisor = Supervisor(skeleton, [make_controller(skeleton, n)
                                       for n in ("default", "lie-flat")])
    qpos, qvel = rolled_state(skeleton, roll_deg, face_down)
    assert _roll_deg(skeleton, qpos) > 25  # it rests rolled where it was put
    supervisor.reset(qpos, qvel)
    while supervisor.data.time < LieFlat.default_config().time_limit + 0.1:
        supervisor.step()
        if len(supervisor.record.events) == 2:
            break
    assert [e.text for e in supervisor.record.events] == [
        "default -> lie-flat (bid)", "lie-flat -> default (success)"]
    assert _roll_deg(skeleton, supervisor.data.qpos) < 10
    facing_z = _pelvis_axes(skeleton, supervisor.data.qpos)[2, 0]
    assert (facing_z < -0.95) if face_down else (facing_z > 0.95)


@pytest.mark.slow
def test_where_a_fall_left_the_skeleton_rolled_it_lies_flat_and_a_get_up_takes_over(skeleton):
    """getup-random seed 103: the fall leaves it face down, rolled 44 degrees onto a side."""
    supervisor = Supervisor(skeleton, [make_controller(skeleton, n)
                                       for n in automatic_names("skeleton")])
    qpos, qvel = fallen_state(skeleton, 103)
    assert _roll_deg(skeleton, qpos) > 35
    supervisor.reset(qpos, qvel)
    supervisor.run(6.0)
    chain = [link["controller"] for link in supervisor.record.chain()]
    assert chain[:2] == ["lie-flat", "prone-to-kneel"], chain
    assert any(e.text == "lie-flat -> prone-to-kneel (success)"
               for e in supervisor.record.events), supervisor.record.events
