"""Control step physics: PD torques, joint-limit springs, vmap consistency."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjx_compose
from controllers import make_controller
from mjx_compose import physics
from mjx_compose.rollout import simulate


def test_pd_torque_is_clipped_to_each_joints_torque_limit(planar):
    qpos = np.zeros(planar.mj_model.nq, np.float32)
    qvel = np.zeros(planar.mj_model.nv, np.float32)
    cmd = physics.Command.hold(np.full(planar.nu, 3.0), 1e4, 0.0)
    tau = np.asarray(physics.pd_torque(planar, qpos, qvel, cmd))
    assert np.allclose(tau, planar.torque_limit)


def test_spring_torque_is_the_documented_exponential(planar):
    knee = planar.actuator_index("knee_l")  # range 0..165 deg
    qpos = np.asarray(physics.standing_qpos(planar, np.zeros(planar.nu)), np.float32)
    qvel = np.zeros(planar.mj_model.nv, np.float32)
    qpos[planar.actuated_qpos[knee]] = np.deg2rad(-2.0)  # 2 degrees of hyperextension
    tau = np.asarray(physics.limit_spring_torque(planar, qpos, qvel))
    assert np.isclose(tau[knee], 10.0 * (np.exp(2.0) - 1.0), rtol=1e-4)  # 63.9 N m, restoring
    assert np.count_nonzero(tau) == 1
    qpos[planar.actuated_qpos[knee]] = np.deg2rad(170.0)  # 5 deg past 165: capped at 4.5
    tau = np.asarray(physics.limit_spring_torque(planar, qpos, qvel))
    assert np.isclose(tau[knee], -10.0 * (np.exp(4.5) - 1.0), rtol=1e-4)


@functools.cache
def _limp_rollout(model_name: str, joint: str, start_deg: float, steps: int = 150):
    """The figure lying still with every servo off and one joint forced past its limit."""
    model = mjx_compose.load_model(model_name)
    i = model.actuator_index(joint)
    qpos = physics.standing_qpos(model, np.zeros(model.nu))
    qpos[model.actuated_qpos[i]] = np.deg2rad(start_deg)
    qpos[1] += 0.5  # in the air: only the spring acts on the joint
    zero = physics.Command.hold(np.zeros(model.nu), 0.0, 0.0)

    @jax.jit
    def run(qpos):
        data = physics.make_data(model, qpos, jnp.zeros(model.mj_model.nv))
        step = lambda d, _: (physics.control_step(model, d, zero), d.qpos)  # noqa: E731
        return jax.lax.scan(step, data, None, length=steps)[1]

    angles = np.asarray(run(jnp.asarray(qpos, jnp.float32)))[:, model.actuated_qpos[i]]
    return np.rad2deg(angles)


@pytest.mark.slow
def test_joint_pushed_past_its_limit_is_pushed_back(planar):
    angles = _limp_rollout("planar", "elbow_l", -8.0)  # elbow range 0..120 deg
    assert angles[0] < -7.9
    assert angles[-1] > -1.5  # back to within 1.5 degrees of the limit in 0.3 s
    assert np.all(np.isfinite(angles))


@pytest.mark.slow
def test_same_controller_alone_and_inside_vmap_gives_identical_results(planar):
    # XLA compiles the batched program with other fusions, so the last float32 bits
    # may differ; the decisions (margins' signs, post, expected) must not.
    ctrl = make_controller("planar", "balance")
    qpos, qvel = ctrl.nominal_state(planar)
    starts = np.stack([qpos, qpos]).astype(np.float32)
    starts[1, 3] += 0.1  # a different second figure in the batch
    alone = simulate(planar, ctrl, starts[0], qvel, 200)
    batched = jax.jit(jax.vmap(lambda q: simulate(planar, ctrl, q, qvel, 200)))(starts)
    np.testing.assert_allclose(np.asarray(alone.qpos), np.asarray(batched.qpos[0]), atol=1e-5)
    np.testing.assert_allclose(np.asarray(alone.margin), np.asarray(batched.margin[0]), atol=1e-4)
    np.testing.assert_array_equal(np.asarray(alone.post), np.asarray(batched.post[0]))
    np.testing.assert_array_equal(np.asarray(alone.expected), np.asarray(batched.expected[0]))
    assert not np.array_equal(np.asarray(batched.qpos[0]), np.asarray(batched.qpos[1]))


def test_nan_state_is_reported_not_finite(planar):
    data = physics.make_data(planar, physics.standing_qpos(planar, np.zeros(planar.nu)),
                             np.zeros(planar.mj_model.nv))
    assert bool(physics.is_finite(data))
    assert not bool(physics.is_finite(data.replace(qvel=data.qvel.at[4].set(jnp.nan))))
    assert not bool(physics.is_finite(data.replace(qvel=data.qvel.at[4].set(1e6))))
