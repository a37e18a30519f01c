"""The skeleton gets up as the planar robot does: the same poses, read in its heading frame."""

import mujoco
import numpy as np
import pytest

from controllers import make_controller, poses
from controllers.registry import controller_names
from mjx_compose import sensors as sensing
from mjx_compose.physics import turned
from mjx_compose.supervisor import Supervisor
from mjx_compose.app.scenarios import run_until_balanced


def _sensors(model, qpos):
    data = mujoco.MjData(model.mj_model)
    data.qpos[:] = qpos
    mujoco.mj_forward(model.mj_model, data)
    return sensing.read(model, data)


@pytest.mark.parametrize("yaw", [1.0, 2.5, -2.0])
def test_a_kneeling_figure_turned_about_the_vertical_reads_the_same_in_its_heading_frame(
        skeleton, yaw):
    qpos, _ = poses.kneel_state(skeleton)
    straight = sensing.heading_frame(skeleton, _sensors(skeleton, qpos))
    other = sensing.heading_frame(skeleton, _sensors(skeleton, turned(skeleton, qpos, yaw)))
    for field in ("up", "facing", "com_vel"):
        np.testing.assert_allclose(getattr(other, field), getattr(straight, field), atol=1e-5)
    # where the COM lies over the hands and knees does not depend on the heading
    ahead = lambda s: np.asarray(s.com_pos[:2]) - np.asarray(s.support_vertices[:, :2])  # noqa: E731
    np.testing.assert_allclose(ahead(other), ahead(straight), atol=1e-5)
    assert np.asarray(straight.up)[0] > 0.7  # pitched forward over the hands


def test_the_planar_robots_sensors_are_their_own_heading_frame(planar):
    qpos, _ = poses.kneel_state(planar)
    sensors = _sensors(planar, qpos)
    assert sensing.heading_frame(planar, sensors) is sensors


@pytest.mark.slow
@pytest.mark.parametrize("face_down, first", [(True, []), (False, ["roll-over"])])
def test_the_skeleton_gets_up_from_lying_turned_a_radian_from_the_world_axes(
        skeleton, face_down, first):
    """Turned 1 rad, the hands pushed along a diagonal of the floor's axes: with a
    pyramidal friction cone they slid and the figure rolled onto its side. Face up, it
    rolls over onto its front first."""
    names = controller_names("skeleton")
    supervisor = Supervisor(skeleton, [make_controller("skeleton", n) for n in names])
    qpos, qvel = poses.lying_state(skeleton, face_down=face_down)
    supervisor.reset(turned(skeleton, qpos, 1.0), qvel)
    balanced, _ = run_until_balanced(supervisor, 15.0, 0.5)
    chain = [link["controller"] for link in supervisor.record.chain()]
    assert balanced, chain
    assert chain == [*first, "prone-to-kneel", "kneel-to-crouch", "crouch-to-stand", "balance"]


@pytest.mark.slow
@pytest.mark.parametrize("roll_deg", [1.5, -2.0])
def test_the_skeleton_gets_up_from_lying_face_down_rolled_a_few_degrees(skeleton, roll_deg):
    """An exactly symmetric start hides a get-up that falls onto its side: rolled a few
    degrees, the sagittal poses alone toppled it sideways as the knees came under it."""
    names = controller_names("skeleton")
    supervisor = Supervisor(skeleton, [make_controller("skeleton", n) for n in names])
    angles = poses.prone_pose(skeleton)
    qpos = poses.placed_qpos(skeleton, angles, np.pi / 2, roll=np.deg2rad(roll_deg))
    supervisor.reset(*poses.settled_state(skeleton, qpos, angles))
    balanced, _ = run_until_balanced(supervisor, 10.0, 0.5)
    chain = [link["controller"] for link in supervisor.record.chain()]
    assert balanced, chain
    assert chain[:4] == ["prone-to-kneel", "kneel-to-crouch", "crouch-to-stand", "balance"]


def test_rolling_toward_a_side_reaches_that_sides_thigh_and_arm_out(skeleton, planar):
    from controllers.frontal import FrontalBalance, FrontalConfig
    from mjx_compose.physics import Command

    frontal = FrontalBalance(skeleton, FrontalConfig(), (), (0,))
    zero = np.zeros(skeleton.nu, np.float32)
    command = Command(zero, zero, zero, zero)
    qpos, _ = poses.kneel_state(skeleton)
    mujoco.mju_mulQuat(qpos[3:7], [np.cos(0.1), np.sin(0.1), 0.0, 0.0], qpos[3:7].copy())
    sensors = _sensors(skeleton, qpos)  # kneeling, rolled 0.2 rad right: the left side up
    target = np.asarray(frontal.adjust(command, sensors, 0).target)
    hip = {s: target[skeleton.actuator_index(f"hip_y_{s}")] for s in "lr"}
    shoulder = {s: target[skeleton.actuator_index(f"shoulder_z_{s}")] for s in "lr"}
    assert hip["r"] < 0 < hip["l"]  # the right thigh abducts (hip_y < 0), the left comes in
    assert shoulder["l"] < 0 < shoulder["r"]  # the right arm abducts (shoulder_z > 0)
    assert not np.any(np.asarray(frontal.adjust(command, sensors, 1).target))  # not steered
    assert FrontalBalance(planar, FrontalConfig(), (0,), (0,)).adjust(command, sensors, 0) \
        is command


def test_the_seed_turns_a_lying_skeleton_and_the_planar_robot_keeps_facing_x(skeleton, planar):
    from mjx_compose.app.scenarios import lying_heading, start_state

    headings = []
    for seed in (0, 3, 11):
        qpos, _ = start_state(skeleton, "getup-supine", seed)
        sensors = _sensors(skeleton, qpos)
        lateral = np.cross(np.asarray(sensors.up), np.asarray(sensors.facing))
        heading = np.arctan2(-lateral[0], lateral[1])
        assert abs(np.angle(np.exp(1j * (heading - lying_heading(seed))))) < 1e-3
        headings.append(heading)
    assert abs(headings[0]) < 1e-3 and len({round(h, 2) for h in headings}) == 3
    np.testing.assert_array_equal(start_state(planar, "getup-supine", 3)[0],
                                  poses.lying_state(planar, face_down=False)[0])


def test_getup_random_starts_lying_still_where_a_fall_left_it(planar):
    from mjx_compose.app.scenarios import start_state

    qpos, qvel = start_state(planar, "getup-random", 5)
    sensors = _sensors(planar, qpos)
    assert float(sensors.pelvis_pos[2]) < 0.35  # down on the floor
    assert np.linalg.norm(qvel) < 0.5  # and come to rest
    again, _ = start_state(planar, "getup-random", 5)
    np.testing.assert_array_equal(again, qpos)
    assert not np.array_equal(start_state(planar, "getup-random", 6)[0], qpos)


@pytest.mark.parametrize("roll_deg, failing", [(10.0, False), (70.0, True)])
def test_prone_to_kneel_fails_once_the_figure_has_toppled_onto_a_side(skeleton, roll_deg,
                                                                      failing):
    """The pike path can topple the skeleton onto its side; saying so at once lets lie-flat
    take over instead of waiting out the time limit."""
    from controllers.lie_flat import rolled_state
    from mjx_compose.physics import State

    qpos, qvel = rolled_state(skeleton, roll_deg)
    controller = make_controller(skeleton, "prone-to-kneel")
    state = State(qpos.astype(np.float32), qvel.astype(np.float32), np.float32(0))
    memory = controller.init_memory()
    assert bool(controller.expected(_sensors(skeleton, qpos), state, memory)) is not failing


def _face_down_arms_overhead(skeleton):
    angles = poses.face_down_pose(skeleton, (150, 0, 30), 30)
    return poses.settled_state(skeleton, poses.placed_qpos(skeleton, angles, np.pi / 2), angles)


def test_face_down_with_the_arms_overhead_prone_to_kneel_bends_the_elbows_first(skeleton):
    prone_to_kneel = make_controller(skeleton, "prone-to-kneel")
    qpos, _ = _face_down_arms_overhead(skeleton)
    memory = prone_to_kneel.init_memory(qpos[skeleton.actuated_qpos].astype(np.float32))
    assert int(memory.phase) == 0  # the overhead path, before the hands path


@pytest.mark.slow
def test_after_a_forward_fall_onto_the_hands_it_gets_up_without_rolling_over(skeleton):
    """Seed 1081's medium push (178 N, 335 degrees: ahead and to the right) fells it
    forward onto its front, wherever its arms land: prone-to-kneel gets it up from there,
    without a roll-over first. Without the protective step, so that the fall takes it."""
    from mjx_compose.app.scenarios import PUSH_DURATION, PUSH_START, pelvis_push, random_push

    names = [n for n in controller_names("skeleton") if n != "protective-step"]
    supervisor = Supervisor(skeleton, [make_controller("skeleton", n) for n in names])
    supervisor.reset(*poses.standing_state(skeleton))
    force, direction = random_push(skeleton, 1081, "medium")
    push = pelvis_push(skeleton, force, direction)
    balanced, _ = run_until_balanced(supervisor, 15.0, 0.5, push, after=PUSH_START + PUSH_DURATION)
    chain = [link["controller"] for link in supervisor.record.chain()]
    assert balanced, chain
    assert chain[chain.index("fall"):] == ["fall", "default", "prone-to-kneel", "kneel-to-crouch",
                                           "crouch-to-stand", "balance"]
