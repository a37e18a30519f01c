"""fall on the skeleton: pushed over in any direction it turns toward the fall, reaches
with its arms and lands on its hands before its trunk or head touches the ground."""

import mujoco
import numpy as np
import pytest

from controllers import make_controller, poses
from controllers.fall import FallMemory
from controllers.registry import controller_names
from mjx_compose import sensors as sensing
from mjx_compose.app.scenarios import PUSH_START, pelvis_push
from mjx_compose.supervisor import Supervisor

TRUNK_AND_HEAD = ("pelvis_c", "torso_c", "head_c")
HANDS = ("hand_l_c", "hand_r_c")


def _leaning(model, pitch_deg):
    """Standing, the whole figure pitched `pitch_deg` toward +x."""
    angles = poses.standing_pose(model)
    data = mujoco.MjData(model.mj_model)
    data.qpos[:] = poses.placed_qpos(model, angles, np.deg2rad(pitch_deg))
    mujoco.mj_forward(model.mj_model, data)
    return sensing.read(model, data)


def _memory(heading):
    zero = np.float32(0)
    return FallMemory(np.float32(1), np.float32(0.5), np.bool_(False), zero, zero,
                      np.asarray(heading, np.float32))


def test_a_fall_whose_lean_turns_against_its_direction_fails(skeleton):
    fall = make_controller(skeleton, "fall")
    toward_x = _leaning(skeleton, 30.0)
    assert bool(fall.expected(toward_x, None, _memory([1.0, 0.0])))
    assert bool(fall.expected(toward_x, None, _memory([0.0, 1.0])))  # sideways: still on
    assert not bool(fall.expected(toward_x, None, _memory([-1.0, 0.0])))


def test_it_is_in_the_skeletons_repertoire_below_balance():
    names = controller_names("skeleton")
    assert "fall" in names
    fall, balance = (make_controller("skeleton", n) for n in ("fall", "balance"))
    assert fall.priority < balance.priority


def _first_touch(model, data, parts):
    """The first of `parts` (geom names) touching the floor, else None."""
    for k in range(data.ncon):
        contact = data.contact[k]
        for geom in (contact.geom1, contact.geom2):
            name = mujoco.mj_id2name(model.mj_model, mujoco.mjtObj.mjOBJ_GEOM, geom)
            if name in parts and contact.dist < 0.002:
                return name
    return None


@pytest.mark.slow
@pytest.mark.parametrize("direction_deg", [40.0, -65.0])
def test_pushed_over_it_turns_toward_the_fall_and_lands_on_its_hands(skeleton, direction_deg):
    """A 400 N push for 0.2 s (large) ahead and to one side of where the figure faces; the
    fall from standing, without a protective step tried first."""
    names = [n for n in controller_names("skeleton") if n != "protective-step"]
    supervisor = Supervisor(skeleton, [make_controller("skeleton", n) for n in names])
    supervisor.reset(*poses.standing_state(skeleton))
    push = pelvis_push(skeleton, 400.0, direction_deg)
    waist_twist = skeleton.actuated_qpos[skeleton.actuator_index("waist_z")]
    fall = names.index("fall")
    first, twists = None, []
    while supervisor.data.time < PUSH_START + 2.5 and first is None:
        supervisor.force = push(supervisor.data.time)
        supervisor.step()
        if supervisor.active == fall:
            twists.append(supervisor.data.qpos[waist_twist])
        first = (_first_touch(skeleton, supervisor.data, HANDS) and "hand"
                 or _first_touch(skeleton, supervisor.data, TRUNK_AND_HEAD))
    assert twists, "the fall never took over"
    assert np.sign(twists[-1]) == np.sign(direction_deg)  # turned toward the fall
    assert abs(np.rad2deg(twists[-1])) > 15.0
    assert first == "hand"
    while supervisor.data.time < PUSH_START + 4.0:
        supervisor.step()
    assert any(e.text.startswith("fall -> ") and e.text.endswith("(success)")
               for e in supervisor.record.events)
