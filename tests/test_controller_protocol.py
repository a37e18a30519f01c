"""The finite-state-machine pose helper and the controller protocol's pure functions."""

import jax
import jax.numpy as jnp
import numpy as np

from controllers.fsm import PoseFSM
from controllers.margins import soft_min

DT = 0.01


def test_pose_fsm_holds_each_pose_for_its_duration_and_blends_between():
    poses = [np.zeros(2), np.array([1.0, -1.0]), np.array([2.0, 0.0])]
    fsm = PoseFSM(poses, kp=[10, 20, 30], kd=1.0, durations=[0.1, 0.2, 1.0], blend=0.05)
    memory = fsm.init_memory(np.zeros(2))
    step = jax.jit(lambda m, q: fsm.step(None, None, m, q, DT))
    phases, targets, gains = [], [], []
    angles = jnp.zeros(2)
    for _ in range(40):
        command, memory = step(memory, angles)
        angles = command.target  # a perfect servo
        phases.append(int(memory.phase))
        targets.append(np.asarray(command.target))
        gains.append(float(command.kp[0]))
    phases = np.array(phases)
    assert phases[0] == 0 and phases[-1] == 2
    assert np.sum(phases == 1) in (20, 21)  # 0.2 s at 10 ms steps
    first_in_1 = np.argmax(phases == 1)
    assert gains[first_in_1] == 20
    # blended over 0.05 s: halfway after ~2.5 steps, there after 5
    np.testing.assert_allclose(targets[first_in_1 + 5], [1.0, -1.0], atol=1e-6)
    np.testing.assert_allclose(targets[first_in_1], [0.0, 0.0], atol=1e-6)  # starts where it was
    assert 0 < targets[first_in_1 + 1][0] < 1.0
    assert bool(fsm.finished(memory)) is False


def test_pose_fsm_feedback_transition_ends_a_phase_early():
    poses = [np.zeros(1), np.ones(1)]
    fsm = PoseFSM(poses, kp=1.0, kd=0.0, durations=[10.0, 10.0],
                  advance_when=[lambda sensors, state: sensors > 0.5, None])
    memory = fsm.init_memory(np.zeros(1))
    _, memory = fsm.step(jnp.float32(0.0), None, memory, jnp.zeros(1), DT)
    assert int(memory.phase) == 0
    _, memory = fsm.step(jnp.float32(1.0), None, memory, jnp.zeros(1), DT)
    assert int(memory.phase) == 1


def test_pose_fsm_pace_holds_or_slows_the_blend_but_not_the_elapsed_time():
    fsm = PoseFSM([np.zeros(1), np.ones(1)], kp=1.0, kd=0.0, durations=[0.0, 10.0], blend=1.0)
    memory = fsm.init_memory(np.zeros(1))
    _, memory = fsm.step(None, None, memory, jnp.zeros(1), DT)  # into the blend, at 0
    targets = {}
    for pace in (1.0, 0.5, 0.0):
        m, target = memory, None
        for _ in range(10):
            command, m = fsm.step(None, None, m, jnp.zeros(1), DT, pace)
            target = float(command.target[0])
        targets[pace] = target
        np.testing.assert_allclose(float(m.elapsed), 11 * DT, rtol=1e-5)
    np.testing.assert_allclose([targets[1.0], targets[0.5], targets[0.0]], [0.1, 0.05, 0.0],
                               atol=1e-6)


def test_pose_fsm_runs_under_vmap():
    fsm = PoseFSM([np.zeros(3), np.ones(3)], kp=5.0, kd=0.5, durations=[0.05, 1.0])
    memory = jax.vmap(fsm.init_memory)(jnp.zeros((4, 3)))
    for _ in range(10):
        command, memory = jax.vmap(lambda m: fsm.step(None, None, m, jnp.zeros(3), DT))(memory)
    assert command.target.shape == (4, 3)
    assert np.all(np.asarray(memory.phase) == 1)


def test_soft_min_is_the_conjunction_margin():
    assert float(soft_min(0.5, -0.1, 2.0)) == np.float32(-0.1)
