"""`fall`: the protective arm reaction of docs/paper.md, section III, for either direction.

When balance is lost the fall direction is read once (where the COM is heading relative
to the feet) and kept. Falling forward, the arms point at the ground just ahead in the
world frame (whatever the trunk's pitch), the head comes up and hips and knees bend, so
the hands absorb the impact and the figure lands on hands and knees (the forward angles
came from a search in MuJoCo C over 300-500 N pushes). On hands and knees it blends into
`FallConfig.landing` (knees tucked, arms reaching on); if it settles there in a kneel the
fall is over kneeling and kneel-to-crouch takes over at once, otherwise it goes down onto
its chest and prone-to-kneel gets it up. (The landing pose was searched through the
supervisor on push-recovery runs, `tools/tune_fall_landing.py`; see the README for what
it changed.) Falling backward, the figure sits down (hips and knees flex, chin tucked)
with the arms reaching back, so the pelvis and hands land first and the head is spared.
The skeleton does the same in its heading frame (`sensors.heading_frame`) for a push from
any direction: falling forward or to a side it also twists the waist and neck toward the
fall (the angle between where it faces and where the COM heads, read once, at most
`max_twist_deg`), so its arms reach where it is going and the hands land first; falling
backward it sits down.

Pre-conditions: not balanced (COM ground projection `min_outside` m outside the support,
  or the pelvis tilted past `min_tilt_deg`), pelvis higher than `min_height` (still
  falling), vertical COM speed under `max_fall_speed`, hips and hands not on the ground.
Post-conditions: down and stopped: hands, knees, pelvis or torso on the ground and the COM
  slower than `rest_speed` (after a backward fall, also lying: pelvis and trunk within
  `lie_angle_deg` of face up; on hands and knees, also kneeling as kneel-to-crouch
  needs, `prone_to_kneel.kneeling`), or the head touches the ground.
Expected performance: the fall keeps its direction (the trunk does not lean back past
  vertical against it; on the skeleton, against the fall's first horizontal direction in
  the world), ground contact comes within `contact_time` seconds, and after
  landing on hands and knees the kneel settles within `kneel_time` seconds.
Nominal state: standing at the equilibrium lean, tipping forward at 0.6 m/s (a push).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from controllers import poses
from controllers.prone_to_kneel import kneeling
from mjx_compose import fused
from mjx_compose.controller import Controller
from controllers.margins import soft_min
from mjx_compose.physics import Command
from mjx_compose.sensors import heading_frame, support_centre


@dataclass(frozen=True)
class FallConfig:
    min_outside: float = 0.03  # m
    min_tilt_deg: float = 25.0
    min_height: float = 0.6  # m, pelvis
    max_fall_speed: float = 2.5  # m/s
    rest_speed: float = 0.3
    contact_time: float = 3.0
    lie_angle_deg: float = 35.0
    seated_height: float = 0.4  # m, pelvis
    nominal_speed: float = 0.6
    # Falling forward: the arms reach `forward_reach_deg` ahead of straight down (in the
    # world, whatever the trunk's pitch), so the hands meet the ground first.
    forward_reach_deg: float = 34.0
    forward_elbow_deg: float = 67.0
    forward_waist_deg: float = 26.0
    forward_hip_deg: float = -61.0
    forward_knee_deg: float = 108.0
    forward_ankle_deg: float = 8.0
    shoulder_kp: float = 183.0  # found by a search over pushes of 300-500 N
    # Landed forward on hands and knees, the figure blends into `landing` over
    # `landing_blend` s; a kneel that has not settled within `kneel_time` s of landing is
    # a failed fall.
    landing_blend: float = 0.3
    kneel_time: float = 1.5
    # deg: hip, knee, ankle, shoulder, elbow, waist (searched: tools/tune_fall_landing.py)
    landing: tuple = (-83.6, 123.7, 8.1, 125.2, 11.1, -2.4)
    # The skeleton (3D): falling forward or sideways it twists the waist and neck toward
    # the fall (at most `max_twist_deg` each), so the arms reach where it is going.
    max_twist_deg: float = 50.0
    # A fall within this of where the figure faces is a forward one (it turns and reaches);
    # at 90 the backward-sideways falls sat down and landed head first (docs/tuning.md).
    forward_within_deg: float = 120.0


LANDING_JOINTS = ("hip", "knee", "ankle", "shoulder", "elbow", "waist")


def default_config() -> FallConfig:
    return FallConfig()


class FallMemory(NamedTuple):
    direction: jax.Array  # +1 forward, -1 backward, 0 not yet read
    elapsed: jax.Array
    seated: jax.Array  # the pelvis has come down to `seated_height`
    on_all_fours: jax.Array  # s since a forward fall landed on hands and knees
    turn: jax.Array  # rad: the twist toward the fall, read with `direction` (skeleton)
    heading: jax.Array  # (2,) the fall's horizontal direction in the world


class Fall(Controller):
    name = "fall"
    priority = 2.0

    @staticmethod
    def default_config():
        return default_config()

    def __init__(self, model, config=None):
        super().__init__(model, config)
        c = self.config
        forward = model.pose({"elbow": c.forward_elbow_deg, "waist": c.forward_waist_deg,
                              "neck": -25, "hip": c.forward_hip_deg, "knee": c.forward_knee_deg,
                              "ankle": c.forward_ankle_deg})
        self._shoulders = np.array(model.flexion_indices("shoulder"))
        self._waist = model.flexion_indices("waist")[0]
        backward = model.pose({"shoulder": -60, "elbow": 10, "waist": 40, "neck": 50,
                               "hip": -80, "knee": 80})
        lie_back = model.pose({"shoulder": 90, "elbow": 30, "waist": -45, "neck": 50,
                               "hip": -10, "knee": 20})
        self._poses = jnp.asarray(np.stack([backward, forward, lie_back]), jnp.float32)
        self._twist = (np.array([], np.int64) if model.planar else
                       np.array([model.actuator_index(n) for n in ("waist_z", "neck_z")]))
        landing = dict(zip(LANDING_JOINTS, c.landing))
        self._landing = jnp.asarray(model.pose({**landing, "neck": -20}), jnp.float32)
        self._kp = jnp.asarray(model.per_joint({"waist": 200, "neck": 100, "head": 40,
                                                "shoulder": c.shoulder_kp, "elbow": 70, "hip": 200,
                                                "knee": 150, "ankle": 60}))
        self._kd = jnp.asarray(model.per_joint({"waist": 20, "neck": 8, "head": 3,
                                                "shoulder": 8, "elbow": 6, "hip": 20,
                                                "knee": 15, "ankle": 5}))

    def init_memory(self, joint_angles=None):
        zero = jnp.zeros((), jnp.float32)
        return FallMemory(zero, zero, jnp.zeros((), bool), zero, zero,
                          jnp.zeros(2, jnp.float32))

    @staticmethod
    def _ahead(sensors) -> jax.Array:
        """Where the COM is heading relative to the feet, horizontally (m)."""
        return sensors.com_pos[:2] - support_centre(sensors) + 0.3 * sensors.com_vel[:2]

    def _read_fall(self, sensors, turned):
        """(direction, twist, world heading): forward (+1) or backward (-1) relative to the
        figure, the twist toward a forward fall (0 backward: it sits down), and the fall's
        horizontal direction in the world."""
        ahead, world = self._ahead(turned), self._ahead(sensors)
        angle = jnp.arctan2(ahead[1], ahead[0])  # 0 or pi on the planar robot
        direction = jnp.where(jnp.abs(angle) <= np.deg2rad(self.config.forward_within_deg),
                              1.0, -1.0)
        limit = np.deg2rad(self.config.max_twist_deg)
        twist = jnp.where(direction > 0, jnp.clip(angle, -limit, limit), 0.0)
        heading = world / jnp.maximum(jnp.linalg.norm(world), 1e-6)
        return direction, twist, heading

    def pre(self, sensors, state):
        c, contacts = self.config, sensors.contacts
        tilt = jnp.arccos(jnp.clip(sensors.up[2], -1.0, 1.0))
        unbalanced = jnp.maximum((-sensors.com_margin - c.min_outside) / 0.05,
                                 (tilt - np.deg2rad(c.min_tilt_deg)) / 0.2)
        down = contacts.pelvis | contacts.hand_l | contacts.hand_r
        return soft_min(unbalanced, (sensors.pelvis_pos[2] - c.min_height) / 0.1,
                        (c.max_fall_speed + sensors.com_vel[2]) / c.max_fall_speed,
                        jnp.where(down, -1.0, 1.0))

    def act(self, sensors, state, memory, t):
        turned = heading_frame(self.model, sensors)
        first = memory.direction == 0.0
        direction, twist, heading = self._read_fall(sensors, turned)
        direction = jnp.where(first, direction, memory.direction)
        twist = jnp.where(first, twist, memory.turn)
        heading = jnp.where(first, heading, memory.heading)
        sensors = turned
        reach = self._trunk_pitch(sensors, state) + np.deg2rad(self.config.forward_reach_deg)
        forward = fused.set_at(self._poses[1], self._shoulders, jnp.clip(reach, 0.0, 2.6))
        if len(self._twist):
            forward = fused.set_at(forward, self._twist, jnp.stack([twist, twist]))
        dt = self.model.dt
        on_all_fours = jnp.where((direction > 0) & ((memory.on_all_fours > 0)
                                                    | self._on_all_fours(sensors)),
                                 memory.on_all_fours + dt, 0.0)
        alpha = jnp.clip(on_all_fours / self.config.landing_blend, 0.0, 1.0)
        forward = forward + alpha * (self._landing - forward)
        seated = memory.seated | (sensors.pelvis_pos[2] < self.config.seated_height)
        backward = jnp.where(seated, self._poses[2], self._poses[0])
        target = jnp.where(direction > 0, forward, backward)
        command = Command(target, self._kp, self._kd, jnp.zeros_like(target))
        return command, FallMemory(direction, memory.elapsed + dt, seated, on_all_fours,
                                   twist, heading)

    @staticmethod
    def _on_all_fours(sensors):
        c = sensors.contacts
        return (c.knee_l | c.knee_r) & (c.hand_l | c.hand_r) & ~c.torso & ~c.head

    def _trunk_pitch(self, sensors, state):
        return jnp.arctan2(sensors.up[0], sensors.up[2]) + state.qpos[
            self.model.actuated_qpos[self._waist]]

    def _landed(self, sensors):
        c = sensors.contacts
        return c.hand_l | c.hand_r | c.knee_l | c.knee_r | c.pelvis | c.torso | c.head

    def post(self, sensors, state, memory=None):
        c = self.config
        sensors = heading_frame(self.model, sensors)
        # Backward falls are over once lying face up: pelvis (its x axis is `facing`) and
        # trunk both within `lie_angle_deg` of it; sitting folded forward is not over.
        trunk_pitch = self._trunk_pitch(sensors, state)
        lying_back = ((sensors.facing[2] > np.cos(np.deg2rad(c.lie_angle_deg)))
                      & (trunk_pitch < -np.deg2rad(90.0 - c.lie_angle_deg)))
        forward = sensors.up[0] > 0.0
        # On hands and knees the fall is over once the kneel has settled, not on the way.
        settling = self._on_all_fours(sensors) & ~kneeling(sensors)
        return ((self._landed(sensors) & (jnp.linalg.norm(sensors.com_vel) < c.rest_speed)
                 & (forward | lying_back) & ~settling) | sensors.contacts.head)

    def expected(self, sensors, state, memory):
        # The trunk's lean (the pelvis up vector) must not turn against the fall.
        if self.model.planar:
            keeps_direction = memory.direction * sensors.up[0] > -0.1
        else:
            keeps_direction = jnp.dot(sensors.up[:2], memory.heading) > -0.1
        in_time = self._landed(sensors) | (memory.elapsed < self.config.contact_time)
        kneels_in_time = memory.on_all_fours < self.config.kneel_time
        return (keeps_direction | (memory.direction == 0.0)) & in_time & kneels_in_time

    def nominal_state(self, model=None):
        model = model or self.model
        qpos, qvel = poses.standing_state(model)
        qvel = qvel.copy()
        qvel[0] = self.config.nominal_speed  # root x velocity
        return qpos, qvel
