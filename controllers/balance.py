"""`balance`: the inverted-pendulum ankle strategy of docs/paper.md, section III.

The body is held stiff in the standing pose and pivots about the ankles, whose
equilibrium angle is 0.06 rad of dorsiflexion (the body leans forward so the centre
of mass sits over the middle of the feet). For small perturbations the stiff ankle
servos alone restore it; for larger ones the ankle targets are also driven by the
centre of mass's horizontal offset from its equilibrium and its velocity, so the
ankles actuate against the fall. On the skeleton the same feedback acts sideways
through the hips' ab/adduction, in the figure's heading frame (it may face any way).

Observation: the shared `Sensors` (COM position, velocity, acceleration, support
polygon margin, foot contacts, pelvis up vector).

Pre-conditions (margin = the smallest of these normalized slacks, > 0 when all hold):
  * upright: pelvis within `max_tilt_deg` of vertical and higher than `min_height`;
  * both feet on the ground;
  * COM ground projection inside the support polygon by `min_com_margin`;
  * horizontal COM speed under `max_com_speed`, COM acceleration under `max_com_acc`.
Post-conditions (settled): both feet down, upright, COM inside the support polygon
  by `settled_margin`, horizontal COM speed under `settled_speed`.
Expected performance: the pre-conditions with `expected_slack` times looser
  thresholds (the paper's E = P, with room to work): one foot down is enough, and the
  COM is measured against the whole feet rather than only the touching heel/toe points.
  On the skeleton the capture point (`sensors.capture_point`) within
  `max_capture_outside` of the feet stands in for the COM acceleration: beyond it the
  ankles and hips cannot hold the push, and the protective step takes over while it still
  can. (The acceleration is the ground reaction over the mass; on the skeleton's many foot
  contacts a heel or toe touching down spikes it past 16 m/s^2 for a single 2 ms step while
  the figure is standing steadily, so as a running check it ended balance on nothing.)
Nominal state: standing at the equilibrium lean, at rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from controllers import poses
from mjx_compose import fused
from mjx_compose.controller import Controller
from controllers.margins import horizontal, soft_min, upright_margin
from mjx_compose.physics import Command
from mjx_compose.sensors import capture_outside, feet_margin, heading_frame, support_centre
from mjx_compose.model import SUPPORT_GEOMS


@dataclass(frozen=True)
class BalanceConfig:
    max_tilt_deg: float = 20.0
    min_height: float = 0.85  # m, pelvis: standing, not squatting
    min_com_margin: float = 0.0  # m
    max_com_speed: float = 0.6  # m/s
    max_com_acc: float = 8.0  # m/s^2
    expected_slack: float = 2.0
    settled_margin: float = 0.02  # m
    settled_speed: float = 0.05  # m/s
    ankle_kp: float = 900.0  # N m / rad
    ankle_kd: float = 60.0
    com_gain: float = 1.0  # rad of ankle target per m of COM offset
    velocity_gain: float = 0.3  # rad per m/s of COM velocity
    max_ankle_offset: float = 0.35  # rad
    hip_lateral_gain: float = 2.0  # rad per m (skeleton only)
    # m: the capture point this far outside the whole feet is a push the ankles cannot
    # hold, and the skeleton's protective step must start while it still can (skeleton only)
    max_capture_outside: float = 0.04


def default_config() -> BalanceConfig:
    return BalanceConfig()


class BalanceController(Controller):
    name = "balance"
    priority = 5.0
    voluntary = False
    sustains = True
    # Sampled alone, a sample ends (balanced, or failing its expected performance) while
    # the figure is still on its feet.
    sampled_contacts = SUPPORT_GEOMS

    @staticmethod
    def default_config():
        return default_config()

    def __init__(self, model, config=None):
        super().__init__(model, config)
        c = self.config
        kp = dict(poses.STAND_KP, ankle=c.ankle_kp)
        kd = dict(poses.STAND_KD, ankle=c.ankle_kd)
        self._pose = jnp.asarray(poses.standing_pose(model), jnp.float32)
        self._kp = jnp.asarray(model.per_joint(kp))
        self._kd = jnp.asarray(model.per_joint(kd))
        self._ankles = np.array(model.flexion_indices("ankle"))
        qpos, _ = self.nominal_state(model)
        self._com_rest = jnp.asarray(self._rest_com_offset(model, qpos), jnp.float32)
        if not model.planar:
            self._hip_y = np.array([model.actuator_index(f"hip_y_{s}") for s in ("l", "r")])
            self._hip_sign = jnp.array([-1.0, 1.0], jnp.float32)

    @staticmethod
    def _rest_com_offset(model, qpos) -> np.ndarray:
        """COM position relative to the feet's centre in the nominal stance."""
        import mujoco

        data = mujoco.MjData(model.mj_model)
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model.mj_model, data)
        mujoco.mj_comPos(model.mj_model, data)
        feet = data.geom_xpos[model.support_geoms, :2].mean(axis=0)
        return data.subtree_com[model.pelvis_body, :2] - feet

    def _margin(self, sensors, slack: float, com_margin, feet_down, with_acc: bool = True):
        c = self.config
        both_feet = jnp.where(feet_down, 1.0, -1.0)
        speed = horizontal(sensors.com_vel)
        margins = [
            upright_margin(sensors, c.max_tilt_deg * slack),
            (sensors.pelvis_pos[2] - c.min_height / slack) / 0.1,
            both_feet,
            (com_margin - c.min_com_margin + 0.02 * (slack - 1.0)) / 0.05,
            (c.max_com_speed * slack - speed) / (c.max_com_speed * slack),
        ]
        if with_acc:
            acc = horizontal(sensors.com_acc)
            margins.append((c.max_com_acc * slack - acc) / (c.max_com_acc * slack))
        return soft_min(*margins)

    def pre(self, sensors, state):
        contacts = sensors.contacts
        return self._margin(sensors, 1.0, sensors.com_margin, contacts.foot_l & contacts.foot_r)

    def expected(self, sensors, state, memory):
        # One foot, and the whole feet: a heel, toe or foot lifting for a moment is not a
        # loss of balance.
        contacts = sensors.contacts
        ok = self._margin(sensors, self.config.expected_slack, feet_margin(self.model, sensors),
                          contacts.foot_l | contacts.foot_r, with_acc=self.model.planar) > 0.0
        if self.model.planar:
            return ok
        return ok & (capture_outside(self.model, sensors) < self.config.max_capture_outside)

    def post(self, sensors, state, memory=None):
        c = self.config
        return ((sensors.contacts.foot_l & sensors.contacts.foot_r)
                & (upright_margin(sensors, c.max_tilt_deg) > 0.0)
                & (sensors.com_margin > c.settled_margin)
                & (horizontal(sensors.com_vel) < c.settled_speed))

    def _com_error(self, sensors):
        # No foot down: no error (the centre would be the COM itself).
        touching = fused.any(sensors.support_valid)
        feet = jnp.where(touching, support_centre(sensors), sensors.com_pos[:2] - self._com_rest)
        return sensors.com_pos[:2] - feet - self._com_rest

    def act(self, sensors, state, memory, t):
        c = self.config
        sensors = heading_frame(self.model, sensors)  # x forward, y to the figure's left
        error = self._com_error(sensors)
        offset = jnp.clip(c.com_gain * error + c.velocity_gain * sensors.com_vel[:2],
                          -c.max_ankle_offset, c.max_ankle_offset)
        target = fused.add_at(self._pose, self._ankles, offset[0])
        if not self.model.planar:
            target = target.at[self._hip_y].add(self._hip_sign * c.hip_lateral_gain * error[1])
        return Command(target, self._kp, self._kd, jnp.zeros_like(target)), memory

    def nominal_state(self, model=None):
        return poses.standing_state(model or self.model)
