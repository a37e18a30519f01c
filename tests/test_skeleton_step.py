"""protective-step on the skeleton: a push that carries the capture point out of the feet is
caught by a step toward it and a closing step, and balance holds again."""

import jax
import mujoco
import numpy as np
import pytest

from controllers import make_controller, poses
from controllers.legs import SkeletonLegs
from controllers.registry import controller_names
from controllers.skeleton_step import CLOSED, SWING, TRANSFER, SkeletonStep, toppling_state
from mjx_compose import sensors as sensing
from mjx_compose.app.scenarios import PUSH_DURATION, PUSH_START, pelvis_push, run_until_balanced
from mjx_compose.supervisor import Supervisor


def _read(model, qpos, qvel):
    data = mujoco.MjData(model.mj_model)
    data.qpos[:], data.qvel[:] = qpos, qvel
    mujoco.mj_forward(model.mj_model, data)
    return sensing.read(model, data)


def _moving(model, speed):
    qpos, qvel = poses.standing_state(model)
    qvel = qvel.copy()
    qvel[0] = speed
    return qpos, qvel


def test_its_nominal_state_topples_forward_about_the_still_feet(skeleton):
    mj = skeleton.mj_model
    data = mujoco.MjData(mj)
    data.qpos[:], data.qvel[:] = toppling_state(skeleton, 0.6)
    mujoco.mj_forward(mj, data)
    for foot in ("foot_l", "foot_r"):
        velocity = np.zeros(6)
        mujoco.mj_objectVelocity(mj, data, mujoco.mjtObj.mjOBJ_BODY, mj.body(foot).id,
                                 velocity, 0)
        np.testing.assert_allclose(velocity, 0.0, atol=1e-4)
    com_velocity = np.zeros((3, mj.nv))
    mujoco.mj_jacSubtreeCom(mj, data, com_velocity, 0)
    forward, sideways, _ = com_velocity @ data.qvel
    assert abs(forward - 0.6) < 0.02 and abs(sideways) < 1e-3


def test_it_is_in_the_skeletons_repertoire_below_balance_above_the_fall(skeleton):
    assert "protective-step" in controller_names("skeleton")
    step = make_controller(skeleton, "protective-step")
    assert isinstance(step, SkeletonStep)
    balance, fall = (make_controller(skeleton, n) for n in ("balance", "fall"))
    assert fall.priority < step.priority < balance.priority


def test_it_bids_only_when_the_capture_point_leaves_the_feet(skeleton):
    step = make_controller(skeleton, "protective-step")
    at_rest = _read(skeleton, *poses.standing_state(skeleton))
    assert float(step.pre(at_rest, None)) < 0.0
    assert float(step.pre(_read(skeleton, *step.nominal_state()), None)) > 0.0


def test_balance_gives_up_on_the_skeleton_once_the_ankles_cannot_hold_the_push(skeleton,
                                                                               planar):
    """A figure moving forward at 0.6 m/s over its feet is still inside them, but its
    capture point is beyond the toes: the skeleton's balance hands it to the step."""
    balance = make_controller(skeleton, "balance")
    assert bool(balance.expected(_read(skeleton, *poses.standing_state(skeleton)), None, None))
    assert not bool(balance.expected(_read(skeleton, *_moving(skeleton, 0.6)), None, None))
    planar_balance = make_controller(planar, "balance")
    assert bool(planar_balance.expected(_read(planar, *_moving(planar, 0.3)), None, None))


def test_balance_on_the_skeleton_holds_through_a_heel_strike(skeleton, planar):
    """Standing still, a heel touching down spikes the ground reaction (the sensed COM
    acceleration) past twice the pre-condition's bound for one step: the skeleton's
    balance, which judges a push by its capture point, keeps going; its pre-condition
    still asks for a calm COM, and the planar robot's expected performance (no capture
    point) still reads the acceleration."""
    def spiked(model):
        still = _read(model, *poses.standing_state(model))
        return still._replace(com_acc=still.com_acc.at[0].set(25.0))

    balance = make_controller(skeleton, "balance")
    assert bool(balance.expected(spiked(skeleton), None, None))
    assert float(balance.pre(spiked(skeleton), None)) < 0.0
    assert not bool(make_controller(planar, "balance").expected(spiked(planar), None, None))


def _drifting(sensors):
    """`sensors` with the COM moved up to 10 cm over the feet and drifting at up to 0.29 m/s
    (the skeleton step's settled speed is 0.3), each in 8 directions: a batch."""
    shift, speed, angle = (a.ravel() for a in np.meshgrid(
        np.linspace(-0.1, 0.1, 9), np.linspace(0.0, 0.29, 6),
        np.linspace(0.0, 2 * np.pi, 8, endpoint=False)))
    direction = np.stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)], axis=1)
    batch = jax.tree_util.tree_map(lambda x: np.broadcast_to(x, (len(angle), *np.shape(x))),
                                   sensors)
    return batch._replace(com_pos=batch.com_pos + shift[:, None] * direction,
                          com_vel=batch.com_vel + speed[:, None] * direction)


def test_where_the_step_counts_a_catch_balance_can_hold_the_figure(skeleton):
    """Standing with the COM anywhere over the feet, drifting slower than the step's settled
    speed in any direction: wherever the step's post-conditions hold (it hands over),
    balance's expected performance holds too, so balance does not hand the figure straight
    back; near the feet's edge, drifting out, the step does not count it caught yet."""
    step, balance = (make_controller(skeleton, n) for n in ("protective-step", "balance"))
    batch = _drifting(_read(skeleton, *poses.standing_state(skeleton)))
    caught = np.asarray(jax.jit(jax.vmap(lambda s: step.post(s, None)))(batch))
    holds = np.asarray(jax.jit(jax.vmap(lambda s: balance.expected(s, None, None)))(batch))
    assert caught.any() and not caught.all()
    assert holds[caught].all()


def test_expected_performance_fails_when_the_step_did_not_catch_the_figure(skeleton):
    step = make_controller(skeleton, "protective-step")
    running = _read(skeleton, *_moving(skeleton, 1.5))
    memory = step.init_memory()
    swinging = memory._replace(phase=np.int32(SWING), swing_time=np.float32(0.1),
                               elapsed=np.float32(0.1))
    assert bool(step.expected(running, None, swinging))
    planted = memory._replace(phase=np.int32(TRANSFER), phase_time=np.float32(0.5),
                              elapsed=np.float32(0.8))
    assert not bool(step.expected(running, None, planted))  # still falling after touchdown
    at_rest = _read(skeleton, *poses.standing_state(skeleton))
    assert bool(step.expected(at_rest, None, planted._replace(phase=np.int32(CLOSED))))
    assert not bool(step.expected(at_rest, None, planted._replace(elapsed=np.float32(3.5))))


def test_the_legs_inverse_kinematics_puts_the_ankle_where_asked(skeleton):
    legs = SkeletonLegs(skeleton)
    qpos, _ = poses.standing_state(skeleton)
    data = mujoco.MjData(skeleton.mj_model)
    foot = {s: mujoco.mj_name2id(skeleton.mj_model, mujoco.mjtObj.mjOBJ_BODY, f"foot_{s}")
            for s in "lr"}
    for side, offset in (("r", (0.35, -0.05, 0.1)), ("l", (0.2, 0.15, 0.15)),
                         ("r", (-0.15, -0.08, 0.05))):
        data.qpos[:] = qpos
        mujoco.mj_kinematics(skeleton.mj_model, data)
        point = data.xpos[foot[side]] + np.asarray(offset)
        angles = np.asarray(legs.reach(qpos, poses.EQUILIBRIUM_LEAN, side,
                                       point.astype(np.float32)))
        for joint, angle in zip(legs.joints[side], angles):
            data.qpos[skeleton.actuated_qpos[joint]] = angle
        mujoco.mj_kinematics(skeleton.mj_model, data)
        np.testing.assert_allclose(data.xpos[foot[side]], point, atol=1e-3)


@pytest.mark.slow
@pytest.mark.parametrize("force, direction_deg", [(200.0, 0.0), (250.0, -60.0)])
def test_a_push_no_stance_holds_is_caught_by_a_step_without_a_fall(skeleton, force,
                                                                   direction_deg):
    """Without a step a 150 N push forward already fells it (0.2 s at the pelvis)."""
    names = controller_names("skeleton")
    supervisor = Supervisor(skeleton, [make_controller("skeleton", n) for n in names])
    supervisor.reset(*poses.standing_state(skeleton))
    push = pelvis_push(skeleton, force, direction_deg)
    start_feet = SkeletonLegs.sensed_ankles(sensing.read(skeleton, supervisor.data))
    balanced, _ = run_until_balanced(supervisor, 6.0, 0.5, push,
                                     after=PUSH_START + PUSH_DURATION)
    chain = [link["controller"] for link in supervisor.record.chain()]
    assert balanced and "fall" not in chain, chain
    assert chain[:2] == ["balance", "protective-step"] and chain[-1] == "balance", chain
    end = sensing.read(skeleton, supervisor.data)
    moved = np.mean([np.linalg.norm(a - b) for a, b in
                     zip(SkeletonLegs.sensed_ankles(end), start_feet)])
    assert moved > 0.25  # both feet stepped toward the push
    assert np.linalg.norm(np.subtract(*SkeletonLegs.sensed_ankles(end))) < 0.35


@pytest.mark.slow
def test_from_its_nominal_state_it_reaches_its_post_conditions(skeleton):
    """Toppling forward at 0.6 m/s: a step, a closing step that has to land ahead of the
    front foot, and the other foot stepping up beside it."""
    names = controller_names("skeleton")
    supervisor = Supervisor(skeleton, [make_controller("skeleton", n) for n in names])
    step = make_controller(skeleton, "protective-step")
    supervisor.reset(*step.nominal_state(), only="protective-step")
    reached = False
    for _ in range(int(step.config.time_limit / skeleton.dt)):
        out = supervisor._call(supervisor.active, False)
        reached = bool(out.done)
        assert out.ok or reached, "it failed before reaching its post-conditions"
        if reached:
            break
        supervisor.step()
    assert reached
    left, right = SkeletonLegs.sensed_ankles(sensing.read(skeleton, supervisor.data))
    assert left[0] > 0.6 and right[0] > 0.6  # both feet stepped forward
