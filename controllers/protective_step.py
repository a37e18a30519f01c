"""`protective-step`: when a push carries the body past its toes or heels, a step catches it.

The foot farther from the capture point of the linear inverted pendulum (where the COM
would come to rest over it: COM x + its velocity / sqrt(g / COM height)) swings to
`overshoot` beyond that point, forward or backward as the body heads, placed in the world
frame by leg inverse kinematics (`legs.PlanarLegs`) and re-aimed every step while it
swings, never short of the farthest point seen and at most `max_forward` (`max_backward`)
from the stance foot. The stance hip turns the trunk upright; the stance ankle is soft,
so the body rolls over the foot. Once the swing foot is down the front leg holds its
landing posture while its hip rights the trunk, the rear foot keeps to the ground (it is
drawn along as the body moves over the front foot), and the ankles keep the COM over the
feet. Caught with the feet together, balance takes over; in a split stance,
double-stance-to-crouch. If the capture point is still beyond the feet after
`settle_time` the step reports failure, and the new bid takes another step with the other
foot. The timings and gains were searched through the supervisor
(`tools/tune_step.py`); see the README for how often it catches the figure.

Pre-conditions: standing (a foot down, pelvis above `min_height`, within `max_tilt_deg` of
  vertical) and the capture point beyond the feet by at least `min_outside` and at most
  `max_start_forward` ahead (`max_start_backward` behind: 0, no steps back; see the
  config), within `max_reach` of the nearer ankle.
Post-conditions: caught: both feet on the ground, together or apart, the COM inside their
  support by 1 cm and slower than `settled_speed`, the pelvis within `settled_tilt_deg` of
  vertical and turning slower than `settled_pitch_rate`.
Expected performance: the pelvis within `max_tilt_deg` + 15 deg of vertical and above
  `min_height` - 0.2 m, nothing but the feet on the ground, the swing foot down within
  `swing_time` + 0.3 s, once down the capture point back within `max_outside` of the feet
  after `settle_time` s, and caught within `time_limit` s.
Nominal state: standing at the equilibrium lean, moving forward at `nominal_speed` (the
  capture point beyond the toes, as after a medium push).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from controllers import poses
from controllers.legs import PlanarLegs
from mjx_compose import fused, sensors as sensing
from mjx_compose.controller import Controller
from mjx_compose.model import SUPPORT_GEOMS
from controllers.margins import (ankle_com_offset, both_feet_down, horizontal, sign_margin,
                                 soft_min, upright_margin)
from mjx_compose.physics import Command, joint_angles


@dataclass(frozen=True)
class ProtectiveStepConfig:
    min_height: float = 0.85  # m, pelvis
    max_tilt_deg: float = 25.0
    min_outside: float = 0.02  # m: capture point beyond the toe or heel
    max_reach: float = 0.8  # m: capture point from the nearer ankle
    # m: capture point beyond the toes (heels) when the step may start: farther, one step
    # was not seen to catch the figure (and a step back that lands in a split is followed
    # by a squat that falls back), so the fall controller takes the figure
    max_start_forward: float = 0.07
    max_start_backward: float = 0.0
    swing_time: float = 0.32  # s
    reach_share: float = 0.99  # share of the swing by which the foot's target is over
    # the landing point
    clearance: float = 0.1  # m: swing ankle lift at mid-swing
    overshoot: float = 0.1  # m: land this far beyond the capture point
    max_forward: float = 0.5  # m: landing, from the stance ankle
    max_backward: float = 0.44
    settled_speed: float = 0.15  # m/s
    settled_tilt_deg: float = 12.0
    settled_pitch_rate: float = 0.5  # rad/s
    max_outside: float = 0.016  # m: capture point beyond the feet once landed
    settle_time: float = 0.138  # s
    time_limit: float = 2.0
    stance_ankle_kp: float = 102.4
    stance_hip_kp: float = 400.0
    trunk_pitch_deg: float = 5.0  # trunk target, forward
    righting: float = 0.679  # planted: the front hip's share of the trunk's pitch error
    ankle_com_gain: float = 1.229  # planted: rad of ankle target per m of COM offset
    ankle_velocity_gain: float = 0.381
    nominal_speed: float = 0.6  # m/s


def default_config() -> ProtectiveStepConfig:
    return ProtectiveStepConfig()


class StepMemory(NamedTuple):
    swing_right: jax.Array  # bool
    direction: jax.Array  # +1 stepping forward, -1 backward
    start_x: jax.Array  # swing ankle x at activation
    aim: jax.Array  # landing x: the farthest capture point seen so far, in `direction`
    swing_time: jax.Array  # s swinging (stops growing once planted)
    planted: jax.Array  # bool: the swing foot is down
    planted_time: jax.Array
    landed_pose: jax.Array  # joint targets at touchdown, held since
    elapsed: jax.Array


def capture_point(sensors) -> jax.Array:
    """The capture point's x (the planar robot moves in x-z)."""
    return sensing.capture_point(sensors)[0]


def feet_extent(sensors):
    """Rear heel and front toe x of both feet, touching or not."""
    v = sensors.support_vertices[:, 0]
    return fused.amin(v), fused.amax(v)


def capture_outside(sensors) -> jax.Array:
    """How far (m) the capture point lies beyond the feet (negative: between them)."""
    heel, toe = feet_extent(sensors)
    cp = capture_point(sensors)
    return jnp.maximum(cp - toe, heel - cp)


class ProtectiveStep(Controller):
    name = "protective-step"
    priority = 4.5
    # Sampled alone, a sample ends (balanced, or failing its expected performance: any
    # other part touching) while the figure is still on its feet.
    sampled_contacts = SUPPORT_GEOMS

    @staticmethod
    def default_config():
        return default_config()

    def __init__(self, model, config=None):
        super().__init__(model, config)
        c = self.config
        self.legs = legs = PlanarLegs(model)
        self._pose = jnp.asarray(poses.standing_pose(model), jnp.float32)
        self._leg = {s: np.array([legs.hip[s], legs.knee[s], legs.ankle[s]]) for s in "lr"}
        swing_kp = model.per_joint(poses.STAND_KP)
        self._kp = {}
        for swing, stance in (("r", "l"), ("l", "r")):
            kp = swing_kp.copy()
            kp[legs.hip[stance]] = c.stance_hip_kp  # the stance hip rights the trunk
            kp[legs.ankle[stance]] = c.stance_ankle_kp  # the body rolls over the foot
            self._kp[swing] = jnp.asarray(kp)
        self._ankles = np.array([legs.ankle["l"], legs.ankle["r"]])
        self._planted_kp = jnp.asarray(model.per_joint(poses.STAND_KP))
        self._kd = jnp.asarray(model.per_joint(poses.STAND_KD))

    def init_memory(self, joint_angles=None):
        zero, no = jnp.zeros((), jnp.float32), jnp.zeros((), bool)
        return StepMemory(no, zero, zero, zero, zero, no, zero,
                          jnp.zeros(self.model.nu, jnp.float32), zero)

    def pre(self, sensors, state):
        c, contacts = self.config, sensors.contacts
        left, right = self.legs.sensed_ankles_x(sensors)
        cp = capture_point(sensors)
        nearest = jnp.minimum(jnp.abs(cp - left), jnp.abs(cp - right))
        heel, toe = feet_extent(sensors)
        outside = jnp.maximum(cp - toe, heel - cp)
        limit = jnp.where(cp > 0.5 * (heel + toe), c.max_start_forward, c.max_start_backward)
        return soft_min(sign_margin(contacts.foot_l | contacts.foot_r),
                        (sensors.pelvis_pos[2] - c.min_height) / 0.1,
                        upright_margin(sensors, c.max_tilt_deg),
                        (outside - c.min_outside) / 0.05,
                        (limit - outside) / 0.05,
                        (c.max_reach - nearest) / 0.1)

    def post(self, sensors, state, memory=None):
        # Caught: standing still on both feet, together or apart, the trunk settled.
        c = self.config
        return (both_feet_down(sensors) & (sensors.com_margin > 0.01)
                & (upright_margin(sensors, c.settled_tilt_deg) > 0)
                & (horizontal(sensors.com_vel) < c.settled_speed)
                & (jnp.abs(state.qvel[2]) < c.settled_pitch_rate))

    def expected(self, sensors, state, memory):
        c, contacts = self.config, sensors.contacts
        others = (contacts.hand_l | contacts.hand_r | contacts.knee_l | contacts.knee_r
                  | contacts.head | contacts.pelvis | contacts.torso | contacts.thigh_l
                  | contacts.thigh_r)
        still_falling = (memory.planted_time > c.settle_time) & (
            capture_outside(sensors) > c.max_outside)
        return ((upright_margin(sensors, c.max_tilt_deg + 15.0) > 0)
                & (sensors.pelvis_pos[2] > c.min_height - 0.2) & ~others
                & (memory.planted | (memory.swing_time < c.swing_time + 0.3))
                & ~still_falling & (memory.elapsed < c.time_limit))

    def act(self, sensors, state, memory, t):
        c, legs = self.config, self.legs
        angles = joint_angles(self.model, state.qpos)
        first = memory.elapsed == 0.0
        left, right = legs.ankles_x(state.qpos, angles)
        cp = capture_point(sensors)
        swing_right = jnp.where(first, jnp.abs(right - cp) >= jnp.abs(left - cp),
                                memory.swing_right)
        swing_x = jnp.where(swing_right, right, left)
        stance_x = jnp.where(swing_right, left, right)
        start_x = jnp.where(first, swing_x, memory.start_x)
        direction = jnp.where(first, jnp.where(cp >= stance_x, 1.0, -1.0), memory.direction)
        aim = cp + direction * c.overshoot
        aim = jnp.where(first, aim, direction * jnp.maximum(direction * aim,
                                                            direction * memory.aim))
        landing = jnp.clip(aim, stance_x - c.max_backward, stance_x + c.max_forward)

        s = jnp.clip(memory.swing_time / c.swing_time, 0.0, 1.0)
        sx = jnp.clip(s / c.reach_share, 0.0, 1.0)
        x = start_x + sx * sx * (3.0 - 2.0 * sx) * (landing - start_x)
        z = legs.sole - 0.03 + (c.clearance + 0.03) * jnp.sin(np.pi * s)
        _, _, pitch = legs.pelvis(state.qpos)
        hip_x, hip_z = legs.hip_position(state.qpos)
        swing = jnp.stack(legs.reach(pitch, x - hip_x, z - hip_z))
        trunk = np.deg2rad(c.trunk_pitch_deg)
        right_leg = self._swing_and_stance(swing, angles, pitch, trunk, "r", "l")
        left_leg = self._swing_and_stance(swing, angles, pitch, trunk, "l", "r")
        target = jnp.where(swing_right, right_leg, left_leg)
        kp = jnp.where(swing_right, self._kp["r"], self._kp["l"])

        touched = jnp.where(swing_right, sensors.contacts.foot_r, sensors.contacts.foot_l)
        planted = memory.planted | (touched & (s >= 1.0))
        landed = jnp.where(memory.planted, memory.landed_pose, target)
        rear = jnp.stack(legs.reach(pitch, stance_x - hip_x, legs.sole - 0.01 - hip_z))
        held = jnp.where(swing_right, self._planted(landed, rear, angles, pitch, trunk, "r", "l"),
                         self._planted(landed, rear, angles, pitch, trunk, "l", "r"))
        # Planted, the ankles keep the COM over the feet (crouch-to-stand's feedback).
        offset = ankle_com_offset(sensors, c.ankle_com_gain, c.ankle_velocity_gain, 0.03)
        held = fused.add_at(held, self._ankles, offset)
        target = jnp.where(planted, held, target)
        kp = jnp.where(planted, self._planted_kp, kp)
        dt = self.model.dt
        memory = StepMemory(swing_right, direction, start_x, aim,
                            jnp.where(planted, memory.swing_time, memory.swing_time + dt),
                            planted, jnp.where(planted, memory.planted_time + dt, 0.0),
                            landed, memory.elapsed + dt)
        return Command(target, kp, self._kd, jnp.zeros_like(target)), memory

    def _swing_and_stance(self, swing, angles, pitch, trunk, swing_side, stance_side):
        """Joint targets with `swing` (hip, knee, ankle) on the swing leg; the stance hip
        turns the trunk toward `trunk` pitch and the stance foot stays level."""
        legs = self.legs
        target = fused.set_at(self._pose, self._leg[swing_side], swing)
        hip, knee = legs.hip[stance_side], legs.knee[stance_side]
        stance_hip = angles[hip] + pitch - trunk
        level = -(pitch + angles[hip] + angles[knee])
        stance = jnp.stack([stance_hip, self._pose[knee], level])
        return fused.set_at(target, self._leg[stance_side], stance)

    def _planted(self, landed, rear, angles, pitch, trunk, front_side, rear_side):
        """The front leg holds its landing posture, its hip turning the trunk toward `trunk`
        pitch; the rear foot keeps to the ground (`rear`: its leg's joint targets)."""
        hip = self.legs.hip[front_side]
        righted = angles[hip] + self.config.righting * (pitch - trunk)
        target = fused.set_at(landed, [hip], righted[None])
        return fused.set_at(target, self._leg[rear_side], rear)

    def nominal_state(self, model=None):
        model = model or self.model
        qpos, qvel = poses.standing_state(model)
        qvel = qvel.copy()
        qvel[0] = self.config.nominal_speed
        return qpos, qvel
