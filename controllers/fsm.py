"""Pose controllers: a finite-state machine of target poses (docs/paper.md, section III)."""

from __future__ import annotations

from typing import Callable, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from mjx_compose.controller import Controller
from mjx_compose.physics import Command, joint_angles
from mjx_compose.sensors import heading_frame


class PoseController(Controller):
    """A controller that plays a `PoseFSM` (`self.fsm`, built by the subclass), with an
    optional per-step `adjust` of the command (feedback on top of the poses) and `pace`
    of its clock (feedback on how fast the poses are played). The poses are sagittal: on
    the skeleton the feedback reads the sensors in the figure's heading frame."""

    fsm: "PoseFSM"

    def init_memory(self, joint_angles=None):
        if joint_angles is None:
            joint_angles = jnp.zeros(self.model.nu, jnp.float32)
        return self.fsm.init_memory(joint_angles)

    def act(self, sensors, state, memory, t):
        angles = joint_angles(self.model, state.qpos)
        sensors = heading_frame(self.model, sensors)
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

    def init_memory(self, joint_angles, phase=0) -> FSMMemory:
        """Memory at the start of phase `phase` (an int or a traced int32: a controller
        with more than one path through its poses picks where to begin)."""
        return FSMMemory(jnp.asarray(phase, jnp.int32), jnp.zeros((), jnp.float32),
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
