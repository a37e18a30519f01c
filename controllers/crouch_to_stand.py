"""`crouch-to-stand`: rise from a squat on flat feet to the balanced standing pose.

The joints blend from the squat to the standing pose while the ankles keep the centre
of mass over the feet (the balance controller's ankle feedback, active throughout), so
the figure neither sits back nor tips over its toes as it rises. The blend is paced by
the COM's vertical speed: it slows while the COM climbs faster than `max_rise_speed` and
stops `rise_speed_band` above it, so the legs never reach full extension at speed and
throw the figure off its feet. That is what lets the rise be quick (`rise_seconds`):
without the pacing a 0.6 s rise ends 355 of 400 large pushes balanced, with it 383 (a
1 s rise without it: 374; 385 with `airborne_seconds` as well; seeds 0-99, 2000-2099,
3000-3099 and 4000-4099).

Pre-conditions: both feet flat on the ground, COM ground projection inside the support
  interval, pelvis between `min_height` and `max_height` (crouched), pelvis within
  `max_tilt_deg` of vertical, COM speed under `max_speed`.
Post-conditions: standing: pelvis above `stand_height`, upright within 15 deg, both feet
  down, COM inside the support by 1 cm and slower than 0.15 m/s, vertically too: it has
  stopped rising (balance takes over).
Expected performance: a foot stays down (both may be off the floor for up to
  `airborne_seconds` at a time, the contacts chattering as the figure rises, and for
  the whole first `takeover_seconds`: a squat handed over while still rising can bounce
  both feet off the floor for a few ms as the stiffer gains take over), the COM stays
  within 5 cm of the feet (heel to toe, touching or not), and the figure is up within
  `time_limit` seconds.
Nominal state: `poses.held_squat_state`, the squat kneel-to-crouch hands over in (pelvis
  0.38 m high, knees 144 degrees flexed), feet flat, COM over the feet, at rest.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from controllers import poses
from mjx_compose import fused
from controllers.fsm import FSMMemory, PoseController, PoseFSM
from controllers.margins import (ankle_com_offset, both_feet_down, horizontal, sign_margin,
                                 soft_min, upright_margin)
from mjx_compose.sensors import feet_margin


@dataclass(frozen=True)
class CrouchToStandConfig:
    min_height: float = 0.3  # m, pelvis
    max_height: float = 0.85
    max_tilt_deg: float = 60.0
    max_speed: float = 0.5
    stand_height: float = 1.0
    rise_seconds: float = 0.6
    time_limit: float = 4.0
    takeover_seconds: float = 0.1
    airborne_seconds: float = 0.04  # both feet may bounce off the floor this long
    ankle_com_gain: float = 1.5  # rad per m of COM offset from the feet
    ankle_velocity_gain: float = 0.3
    com_ahead: float = 0.03  # m: where over the feet the COM is held
    # The rise slows while the COM climbs faster than `max_rise_speed` (stopping
    # `rise_speed_band` above it), so the legs do not reach full extension at speed and
    # launch the figure off its feet.
    max_rise_speed: float = 0.6  # m/s
    rise_speed_band: float = 0.2  # m/s


def default_config() -> CrouchToStandConfig:
    return CrouchToStandConfig()


RISE = 1  # the FSM phase the pacing applies to


class CrouchToStandMemory(NamedTuple):
    fsm: FSMMemory
    airborne: jax.Array  # s for which neither foot has touched the floor


class CrouchToStand(PoseController):
    name = "crouch-to-stand"
    priority = 4.0

    @staticmethod
    def default_config():
        return default_config()

    def __init__(self, model, config=None):
        super().__init__(model, config)
        c = self.config
        kp = model.per_joint(poses.scaled(poses.STAND_KP, 1.0))
        kd = model.per_joint(poses.STAND_KD)
        crouch, stand = poses.crouch_pose(model), poses.standing_pose(model)
        # phases: settle into the crouch, rise (`RISE`), stand
        self.fsm = PoseFSM([crouch, stand, stand], kp, kd, [0.15, c.rise_seconds, 10.0],
                           blend=[0.15, c.rise_seconds, 0.01])
        self._ankles = np.array(model.flexion_indices("ankle"))

    def init_memory(self, joint_angles=None):
        return CrouchToStandMemory(super().init_memory(joint_angles), jnp.zeros((), jnp.float32))

    def act(self, sensors, state, memory, t):
        command, fsm = super().act(sensors, state, memory.fsm, t)
        off = ~(sensors.contacts.foot_l | sensors.contacts.foot_r)
        airborne = jnp.where(off, memory.airborne + self.model.dt, 0.0)
        return command, CrouchToStandMemory(fsm, airborne)

    def pre(self, sensors, state):
        c = self.config
        h = sensors.pelvis_pos[2]
        return soft_min(sign_margin(both_feet_down(sensors)),
                        sensors.com_margin / 0.03,
                        (h - c.min_height) / 0.1, (c.max_height - h) / 0.1,
                        upright_margin(sensors, c.max_tilt_deg),
                        (c.max_speed - horizontal(sensors.com_vel)) / c.max_speed)

    def post(self, sensors, state, memory=None):
        return (both_feet_down(sensors) & (sensors.pelvis_pos[2] > self.config.stand_height)
                & (upright_margin(sensors, 15.0) > 0) & (sensors.com_margin > 0.01)
                & (jnp.linalg.norm(sensors.com_vel) < 0.15))

    def expected(self, sensors, state, memory):
        # Against the whole feet: a toe lifting for a moment as the figure rocks is not a
        # failure. Nor are both feet leaving the floor for a moment (`airborne_seconds`:
        # large pushes 383 -> 385 of 400 ended balanced, and 0.08 s did the same), or as
        # the stiff gains take over from the squat's softer ones (`takeover_seconds`).
        c, elapsed = self.config, memory.fsm.elapsed
        foot_down = ((memory.airborne <= c.airborne_seconds)
                     | (elapsed < c.takeover_seconds))
        return (foot_down & (feet_margin(self.model, sensors) > -0.05)
                & (elapsed < c.time_limit))

    def adjust(self, command, sensors, state, memory):
        c = self.config
        offset = ankle_com_offset(sensors, c.ankle_com_gain, c.ankle_velocity_gain, c.com_ahead)
        return command._replace(target=fused.add_at(command.target, self._ankles, offset))

    def pace(self, sensors, state, memory):
        c = self.config
        braking = (sensors.com_vel[2] - c.max_rise_speed) / c.rise_speed_band
        return jnp.where(memory.phase == RISE, jnp.clip(1.0 - braking, 0.0, 1.0), 1.0)

    def nominal_state(self, model=None):
        return poses.held_squat_state(model or self.model)
