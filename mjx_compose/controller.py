"""The controller protocol (DESIGN.md) and a finite-state-machine pose-control helper.

A controller is one object that runs unchanged inside the batched sampler (under
`vmap` and `jit`) and inside the non-batched supervisor. All its methods are pure
functions of arrays; `memory` is a fixed-shape pytree it owns (FSM phase, timers).

    margin = ctrl.pre(sensors, state)            # > 0: pre-conditions hold
    done = ctrl.post(sensors, state)             # post-conditions hold
    ok = ctrl.expected(sensors, state, memory)   # False: failing
    command, memory = ctrl.act(sensors, state, memory, t)   # t: seconds since activation
"""

from __future__ import annotations

from typing import Callable, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from mjx_compose.model import Model
from mjx_compose.physics import Command, State, joint_angles
from mjx_compose.sensors import Sensors, support_centre


class Controller:
    """Base class: subclasses set `name`, `priority`, `voluntary` and override methods."""

    name: str = "controller"
    priority: float = 1.0
    voluntary: bool = False  # True: acts only on a user command
    # True for a controller whose job goes on once its post-conditions hold (balance):
    # after a success it stays eligible in the new bid; others hand the figure over.
    sustains: bool = False

    def __init__(self, model: Model, config=None):
        self.model = model
        self.config = config if config is not None else self.default_config()

    @staticmethod
    def default_config():
        return None

    def init_memory(self, joint_angles=None):
        """Memory at activation (FSM controllers start their blend from `joint_angles`)."""
        return jnp.zeros((), jnp.float32)

    def pre(self, sensors: Sensors, state: State) -> jax.Array:
        raise NotImplementedError

    def post(self, sensors: Sensors, state: State) -> jax.Array:
        return jnp.asarray(False)

    def expected(self, sensors: Sensors, state: State, memory) -> jax.Array:
        return jnp.asarray(True)

    def act(self, sensors: Sensors, state: State, memory, t) -> tuple[Command, object]:
        raise NotImplementedError

    def nominal_state(self, model: Model | None = None) -> tuple[np.ndarray, np.ndarray] | None:
        """(qpos, qvel) the sampler perturbs; None when the controller has none."""
        return None

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.model.name!r})"


def soft_min(*margins) -> jax.Array:
    """Margin of a conjunction: the smallest of the individual margins."""
    out = jnp.asarray(margins[0], jnp.float32)
    for m in margins[1:]:
        out = jnp.minimum(out, jnp.asarray(m, jnp.float32))
    return out


def upright_margin(sensors: Sensors, max_tilt_deg: float) -> jax.Array:
    """Positive while the pelvis up vector is within `max_tilt_deg` of vertical (normalized)."""
    cos_limit = np.cos(np.deg2rad(max_tilt_deg))
    return (sensors.up[2] - cos_limit) / (1.0 - cos_limit)


def horizontal(v: jax.Array) -> jax.Array:
    return jnp.linalg.norm(v[:2])


def both_feet_down(sensors: Sensors) -> jax.Array:
    return sensors.contacts.foot_l & sensors.contacts.foot_r


def ankle_com_offset(sensors: Sensors, com_gain: float, velocity_gain: float, com_ahead: float,
                     limit: float = 0.3) -> jax.Array:
    """Ankle target offset (rad, planar) that keeps the COM `com_ahead` m in front of the
    feet's centre: proportional to its offset from there and to its forward velocity."""
    error = sensors.com_pos[0] - support_centre(sensors)[0] - com_ahead
    return jnp.clip(com_gain * error + velocity_gain * sensors.com_vel[0], -limit, limit)


def sign_margin(flag, scale: float = 1.0) -> jax.Array:
    """A boolean condition as a margin: +scale when it holds, -scale when not."""
    return jnp.where(flag, scale, -scale).astype(jnp.float32)


class PoseController(Controller):
    """A controller that plays a `PoseFSM` (`self.fsm`, built by the subclass), with an
    optional per-step `adjust` of the command (feedback on top of the poses) and `pace`
    of its clock (feedback on how fast the poses are played)."""

    fsm: "PoseFSM"

    def init_memory(self, joint_angles=None):
        if joint_angles is None:
            joint_angles = jnp.zeros(self.model.nu, jnp.float32)
        return self.fsm.init_memory(joint_angles)

    def act(self, sensors, state, memory, t):
        angles = joint_angles(self.model, state.qpos)
        pace = self.pace(sensors, state, memory)
        command, memory = self.fsm.step(sensors, state, memory, angles, self.model.dt, pace)
        return self.adjust(command, sensors, state, memory), memory

    def adjust(self, command: Command, sensors, state, memory) -> Command:
        return command

    def pace(self, sensors, state, memory) -> jax.Array | float:
        """How fast the current phase's clock runs this step: 1 is real time, 0 holds
        the targets where they are."""
        return 1.0


class FSMMemory(NamedTuple):
    phase: jax.Array  # int32, index of the current pose
    phase_time: jax.Array  # seconds spent in the current phase
    start_pose: jax.Array  # joint angles when the current phase began
    elapsed: jax.Array  # seconds since the FSM started


class PoseFSM:
    """A sequence of target poses, each held for a duration or until a feedback test passes.

    Targets move linearly from where the joints were when a phase began to that
    phase's pose over `blend` seconds, so transitions do not kick the figure.
    `advance_when[i](sensors, state) -> bool` (optional) ends phase i early.
    """

    def __init__(self, poses: Sequence[np.ndarray], kp: Sequence, kd: Sequence,
                 durations: Sequence[float], blend: float | Sequence[float] = 0.2,
                 advance_when: Sequence[Callable | None] | None = None):
        n = self.n = len(poses)
        self.poses = jnp.asarray(np.stack(poses), jnp.float32)
        self.kp = self._per_phase(kp)
        self.kd = self._per_phase(kd)
        self.durations = jnp.asarray(durations, jnp.float32)
        self.blend = jnp.broadcast_to(jnp.asarray(blend, jnp.float32), (n,))
        self.advance_when = list(advance_when or [None] * n)

    def _per_phase(self, gains) -> jax.Array:
        """Gains as (phases, joints) from a scalar, one value per phase, or a full table."""
        g = np.asarray(gains, np.float32)
        if g.ndim == 1 and len(g) == self.n:
            g = g[:, None]
        return jnp.asarray(np.broadcast_to(g, self.poses.shape))

    def init_memory(self, joint_angles) -> FSMMemory:
        return FSMMemory(jnp.zeros((), jnp.int32), jnp.zeros((), jnp.float32),
                         jnp.asarray(joint_angles, jnp.float32), jnp.zeros((), jnp.float32))

    def step(self, sensors, state, memory: FSMMemory, joint_angles, dt: float,
             pace: jax.Array | float = 1.0):
        """Returns the command for this step and the advanced memory. The phase's clock
        (its blend and duration) advances by `pace * dt`; `elapsed` by `dt`."""
        tests = [jnp.asarray(False) if f is None else jnp.asarray(f(sensors, state))
                 for f in self.advance_when]
        early = jnp.stack(tests)[memory.phase]
        timed_out = memory.phase_time >= self.durations[memory.phase]
        advance = (early | timed_out) & (memory.phase < self.n - 1)
        phase = jnp.where(advance, memory.phase + 1, memory.phase)
        start = jnp.where(advance, joint_angles, memory.start_pose)
        phase_time = jnp.where(advance, 0.0, memory.phase_time + pace * dt)
        alpha = jnp.clip(phase_time / jnp.maximum(self.blend[phase], 1e-6), 0.0, 1.0)
        target = start + alpha * (self.poses[phase] - start)
        command = Command(target, self.kp[phase], self.kd[phase], jnp.zeros_like(target))
        return command, FSMMemory(phase, phase_time, start, memory.elapsed + dt)

    def finished(self, memory: FSMMemory) -> jax.Array:
        return (memory.phase == self.n - 1) & (memory.phase_time >= self.durations[-1])
