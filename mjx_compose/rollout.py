"""Closed-loop simulation of one controller: sensors -> act -> control step, under `lax.scan`.

`controller_step` is the single step that the sampler, the supervisor and the
tests all use; `simulate` scans it for a fixed number of steps and records a trace.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
from mujoco import mjx

from mjx_compose import physics, sensors as sensing
from mjx_compose.controller import Controller
from mjx_compose.model import Model


class Push(NamedTuple):
    """A world-frame force (N) on the pelvis COM, acting for t in [start, stop)."""

    force: jax.Array
    start: jax.Array
    stop: jax.Array

    @staticmethod
    def none() -> "Push":
        return Push(jnp.zeros(3, jnp.float32), jnp.zeros((), jnp.float32),
                    jnp.zeros((), jnp.float32))


class Trace(NamedTuple):
    """Per-step record of a rollout (leading axis: time)."""

    time: jax.Array
    com_pos: jax.Array
    com_vel: jax.Array
    up: jax.Array
    margin: jax.Array  # the controller's pre-condition margin
    post: jax.Array
    expected: jax.Array
    finite: jax.Array
    qpos: jax.Array


def controller_step(model: Model, controller: Controller, data: mjx.Data, memory,
                    t_active, push: Push | None = None):
    """Reads the sensors, asks the controller, steps the physics. Returns
    (data, memory, sensors) where sensors describe the state the command saw."""
    obs = sensing.read(model, data)
    state = physics.state_of(data)
    command, memory = controller.act(obs, state, memory, t_active)
    force = None
    if push is not None:
        active = (data.time >= push.start) & (data.time < push.stop)
        force = jnp.where(active, push.force, 0.0)
    data = physics.control_step(model, data, command, force)
    return data, memory, obs


def initial_memory(controller: Controller, data: mjx.Data):
    return controller.init_memory(physics.joint_angles(controller.model, data.qpos))


@functools.partial(jax.jit, static_argnums=(0, 1, 4))
def simulate(model: Model, controller: Controller, qpos, qvel, steps: int,
             push: Push | None = None) -> Trace:
    """Runs `controller` from (qpos, qvel) for `steps` control steps and returns its trace."""
    push = Push.none() if push is None else push
    data = physics.make_data(model, qpos, qvel)
    memory = initial_memory(controller, data)

    def body(carry, _):
        data, memory = carry
        t = data.time
        new_data, memory, obs = controller_step(model, controller, data, memory, t, push)
        state = physics.state_of(data)
        record = Trace(t, obs.com_pos, obs.com_vel, obs.up,
                       controller.pre(obs, state), controller.post(obs, state, memory),
                       controller.expected(obs, state, memory),
                       physics.is_finite(new_data), data.qpos)
        return (new_data, memory), record

    _, trace = jax.lax.scan(body, (data, memory), None, length=steps)
    return trace
