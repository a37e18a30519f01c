"""One control step: controller command -> PD torques + joint-limit springs -> `mjx.step`.

Every function here is pure, float32, and works on one figure or under `vmap`.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from mjx_compose import fused
from mjx_compose.model import Model

# The paper's exponential joint-limit springs (models/generate.py documents them).
SPRING_SCALE = 10.0  # N m
SPRING_RATE = 1.0  # 1 / degree of violation
SPRING_MAX_VIOLATION = np.deg2rad(4.5)  # rad; caps the torque at ~890 N m
SPRING_DAMPING = 2.0  # N m s / rad, only while past a limit


class Command(NamedTuple):
    """What a controller asks of the PD servos, per actuated joint.

    torque = clip(kp * (target - q) - kd * qdot + feedforward, -limit, limit)
    """

    target: jax.Array  # rad
    kp: jax.Array  # N m / rad
    kd: jax.Array  # N m s / rad
    feedforward: jax.Array  # N m

    @staticmethod
    def hold(target, kp, kd) -> "Command":
        target = jnp.asarray(target, jnp.float32)
        shape = target.shape
        return Command(target, jnp.broadcast_to(jnp.asarray(kp, jnp.float32), shape),
                       jnp.broadcast_to(jnp.asarray(kd, jnp.float32), shape),
                       jnp.zeros(shape, jnp.float32))


class State(NamedTuple):
    """The figure's generalized state, as controllers see it."""

    qpos: jax.Array
    qvel: jax.Array
    time: jax.Array


def joint_angles(model: Model, qpos: jax.Array) -> jax.Array:
    return fused.take(qpos, model.actuated_qpos)


def joint_velocities(model: Model, qvel: jax.Array) -> jax.Array:
    return fused.take(qvel, model.actuated_dofs)


def pd_torque(model: Model, qpos: jax.Array, qvel: jax.Array, command: Command) -> jax.Array:
    q = joint_angles(model, qpos)
    qd = joint_velocities(model, qvel)
    tau = command.kp * (command.target - q) - command.kd * qd + command.feedforward
    limit = jnp.asarray(model.torque_limit, jnp.float32)
    return jnp.clip(tau, -limit, limit)


def limit_spring_torque(model: Model, qpos: jax.Array, qvel: jax.Array) -> jax.Array:
    """Exponential springs (and damping) pushing each joint back inside its range."""
    q = joint_angles(model, qpos)
    qd = joint_velocities(model, qvel)
    lo = jnp.asarray(model.joint_range[:, 0], jnp.float32)
    hi = jnp.asarray(model.joint_range[:, 1], jnp.float32)
    below = jnp.clip(lo - q, 0.0, SPRING_MAX_VIOLATION)
    above = jnp.clip(q - hi, 0.0, SPRING_MAX_VIOLATION)
    spring = lambda v: SPRING_SCALE * jnp.expm1(SPRING_RATE * jnp.rad2deg(v))  # noqa: E731
    outside = (q < lo) | (q > hi)
    return spring(below) - spring(above) - jnp.where(outside, SPRING_DAMPING * qd, 0.0)


def pelvis_force(model: Model, force: jax.Array) -> jax.Array:
    """`xfrc_applied` with a world-frame force (N) on the pelvis centre of mass."""
    xfrc = jnp.zeros((model.mj_model.nbody, 6), jnp.float32)
    return xfrc.at[model.pelvis_body, :3].set(force)


def control_step(model: Model, data: mjx.Data, command: Command,
                 external_force: jax.Array | None = None) -> mjx.Data:
    """Applies a command (and an optional pelvis force) and advances one timestep."""
    tau = pd_torque(model, data.qpos, data.qvel, command)
    springs = limit_spring_torque(model, data.qpos, data.qvel)
    qfrc = fused.place(springs, model.actuated_dofs, data.qvel.shape[-1])
    force = jnp.zeros(3, jnp.float32) if external_force is None else external_force
    data = data.replace(ctrl=tau, qfrc_applied=qfrc, xfrc_applied=pelvis_force(model, force))
    return mjx.step(model.mjx_model, data)


@functools.partial(jax.jit, static_argnums=0)
def make_data(model: Model, qpos, qvel) -> mjx.Data:
    """MJX data at a given state, with positions, velocities and sensors computed."""
    data = mjx.make_data(model.mjx_model, device=jax.local_devices()[0])
    data = data.replace(qpos=jnp.asarray(qpos, jnp.float32), qvel=jnp.asarray(qvel, jnp.float32))
    return mjx.forward(model.mjx_model, data)


def state_of(data: mjx.Data) -> State:
    return State(data.qpos, data.qvel, data.time)


def is_finite(data: mjx.Data, limit: float = 1e4) -> jax.Array:
    """False once the state holds NaN/inf or velocities that no figure reaches (exploded)."""
    finite = jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel))
    return finite & jnp.all(jnp.abs(data.qvel) < limit) & jnp.all(jnp.abs(data.qpos) < limit)


def standing_qpos(model: Model, angles: np.ndarray, pitch: float = 0.0,
                  clearance: float = 0.0005) -> np.ndarray:
    """Generalized positions with the given joint angles, pelvis pitched by `pitch`
    (rad, positive leans forward), the lowest heel/toe `clearance` m into the floor
    (so contacts are active) and the feet's midpoint at x = y = 0."""
    mj = model.mj_model
    data = mujoco.MjData(mj)
    qpos = mj.qpos0.copy()
    qpos[model.actuated_qpos] = angles
    if model.planar:
        qpos[2] = pitch
    else:
        qpos[3:7] = [np.cos(pitch / 2), 0.0, np.sin(pitch / 2), 0.0]
    data.qpos[:] = qpos
    mujoco.mj_kinematics(mj, data)
    foot = model.support_geoms
    bottoms = data.geom_xpos[foot, 2] - mj.geom_size[foot, 0]
    centre = data.geom_xpos[foot, :2].mean(axis=0)
    ankle_x = 0.5 * (data.geom_xpos[foot[0], 0] + data.geom_xpos[foot[2], 0]) + 0.03
    if model.planar:
        qpos[0] -= ankle_x
        qpos[1] -= bottoms.min() + clearance
    else:
        qpos[0] -= ankle_x
        qpos[1] -= centre[1]
        qpos[2] -= bottoms.min() + clearance
    return qpos


def turned(model: Model, qpos: np.ndarray, yaw: float) -> np.ndarray:
    """The same figure turned by `yaw` (rad, counter-clockwise seen from above) about the
    vertical through its root: only the skeleton can face another way."""
    if model.planar:
        raise ValueError("the planar robot always faces +x")
    qpos = np.array(qpos, np.float64)
    c, s = np.cos(yaw / 2), np.sin(yaw / 2)
    w, x, y, z = qpos[3:7]
    qpos[3:7] = [c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w]
    return qpos
