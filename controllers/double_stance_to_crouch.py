"""`double-stance-to-crouch`: from a split stance (after a protective step), gather the feet
under the body into the squat that crouch-to-stand rises from.

The lead foot is the one nearer the capture point (where the body is heading). First the
weight goes onto it: the hip's target moves down to `hip_height` while a COM feedback
nudges it so that the centre of mass follows a smooth path to over the lead foot, both
feet held where they were by leg inverse kinematics (`legs.PlanarLegs`), so the legs push
the body there as a closed chain. Then the trailing foot lifts and swings beside the lead
one, placed in the world frame from where the hip is; last, the joints blend into
`poses.crouch_pose`. From late in the shift on, the ankles hold the COM over the feet
(crouch-to-stand's feedback). Its priority is above balance's: balance's stiff standing
pose cannot close a split, it drags the feet.

Pre-conditions: both feet down and at least `min_split` m apart (ankle to ankle), pelvis
  between `min_height` and `max_height`, within `max_tilt_deg` of vertical, COM slower
  than `max_speed` horizontally and no farther than 5 cm outside the feet, the capture
  point no farther than `max_outside` beyond them (else another step is needed).
Post-conditions: squatting with the feet together: both feet down, ankles within
  `together` m, COM inside their support by 1 cm, pelvis between 0.3 and 0.85 m, COM
  slower than `settled_speed` (crouch-to-stand's pre-conditions then hold).
Expected performance: only the feet touch the ground (hands may), the pelvis stays within
  `max_tilt_deg` + 15 deg of vertical and above 0.35 m, and the squat comes within
  `settle_limit` s of the end of the crouch blend.
Nominal state: a split stance as a forward protective step lands in (`split_state`):
  right foot 0.55 m ahead of the left, hip over the middle, at rest.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from controllers import poses
from controllers.legs import PlanarLegs
from controllers.protective_step import capture_point, feet_extent
from mjx_compose import fused
from mjx_compose.controller import Controller
from mjx_compose.model import PART_GEOMS, SUPPORT_GEOMS
from controllers.margins import (ankle_com_offset, both_feet_down, horizontal, sign_margin,
                                 soft_min, upright_margin)
from mjx_compose.physics import Command, joint_angles


@dataclass(frozen=True)
class DoubleStanceToCrouchConfig:
    min_split: float = 0.2  # m
    min_height: float = 0.6  # m, pelvis
    max_height: float = 1.1
    max_tilt_deg: float = 35.0
    max_speed: float = 1.2  # m/s
    max_outside: float = 0.05  # m: capture point beyond the feet
    catch_time: float = 1.36  # s: weight onto the lead foot
    gather_time: float = 0.405  # s: trailing foot swings beside it
    crouch_time: float = 0.8  # s: blend into the squat
    hip_height: float = 0.8  # m above the floor while gathering
    trunk_pitch_deg: float = 2.0
    clearance: float = 0.069  # m: trailing ankle lift at mid-swing
    com_gain: float = 1.5  # m of hip target offset per m of COM error
    com_damping: float = 0.5  # m per m/s
    ankle_com_gain: float = 1.369  # crouch-to-stand's ankle feedback
    ankle_velocity_gain: float = 0.3
    com_ahead: float = 0.03
    together: float = 0.1  # m
    settled_speed: float = 0.2
    settle_limit: float = 1.0  # s


def default_config() -> DoubleStanceToCrouchConfig:
    return DoubleStanceToCrouchConfig()


class GatherMemory(NamedTuple):
    lead_right: jax.Array  # bool: the right foot leads
    feet: jax.Array  # (2,) left and right ankle x at activation
    hip_height_start: jax.Array  # hip z at activation
    com_start: jax.Array  # COM x at activation
    crouch_start: jax.Array  # joint targets when the crouch blend began
    elapsed: jax.Array


class DoubleStanceToCrouch(Controller):
    name = "double-stance-to-crouch"
    priority = 5.5  # above balance: balance's standing pose cannot close a split
    # A sample ends (crouched, or failing its expected performance: a knee, the trunk, the
    # head or a thigh touching) while the figure is on its feet and, at most, its hands.
    sampled_contacts = SUPPORT_GEOMS + PART_GEOMS["hand_l"] + PART_GEOMS["hand_r"]

    @staticmethod
    def default_config():
        return default_config()

    def __init__(self, model, config=None):
        super().__init__(model, config)
        self.legs = PlanarLegs(model)
        self._crouch = jnp.asarray(poses.crouch_pose(model), jnp.float32)
        self._stand = jnp.asarray(poses.standing_pose(model), jnp.float32)
        self._kp = jnp.asarray(model.per_joint(poses.STAND_KP))
        self._kd = jnp.asarray(model.per_joint(poses.STAND_KD))
        legs = self.legs
        self._side = {s: np.array([legs.hip[s], legs.knee[s], legs.ankle[s]]) for s in "lr"}
        self._ankles = np.array(model.flexion_indices("ankle"))
        c = self.config
        self._blend_time = c.catch_time + c.gather_time + c.crouch_time

    def init_memory(self, joint_angles=None):
        zero = jnp.zeros((), jnp.float32)
        return GatherMemory(jnp.zeros((), bool), jnp.zeros(2, jnp.float32), zero, zero,
                            jnp.zeros(self.model.nu, jnp.float32), zero)

    def pre(self, sensors, state):
        c = self.config
        left, right = self.legs.sensed_ankles_x(sensors)
        h = sensors.pelvis_pos[2]
        # Both from the feet's extent (one reduction, shared with protective-step's): the
        # COM's margin to the whole feet, and how far the capture point lies beyond them.
        heel, toe = feet_extent(sensors)
        x, cp = sensors.com_pos[0], capture_point(sensors)
        within_feet = jnp.minimum(x - heel, toe - x)
        outside = jnp.maximum(cp - toe, heel - cp)
        return soft_min(sign_margin(both_feet_down(sensors)),
                        (jnp.abs(right - left) - c.min_split) / 0.05,
                        (h - c.min_height) / 0.1, (c.max_height - h) / 0.1,
                        upright_margin(sensors, c.max_tilt_deg),
                        (c.max_speed - horizontal(sensors.com_vel)) / c.max_speed,
                        (within_feet + 0.05) / 0.05, (c.max_outside - outside) / 0.05)

    def post(self, sensors, state, memory=None):
        c = self.config
        left, right = self.legs.sensed_ankles_x(sensors)
        h = sensors.pelvis_pos[2]
        return (both_feet_down(sensors) & (jnp.abs(right - left) < c.together)
                & (sensors.com_margin > 0.01) & (h > 0.3) & (h < 0.85)
                & (jnp.linalg.norm(sensors.com_vel) < c.settled_speed))

    def expected(self, sensors, state, memory):
        c, contacts = self.config, sensors.contacts
        others = (contacts.knee_l | contacts.knee_r | contacts.head | contacts.pelvis
                  | contacts.torso | contacts.thigh_l | contacts.thigh_r)
        return (~others & (upright_margin(sensors, c.max_tilt_deg + 15.0) > 0)
                & (sensors.pelvis_pos[2] > 0.35)
                & (memory.elapsed < self._blend_time + c.settle_limit))

    def act(self, sensors, state, memory, t):
        c, legs = self.config, self.legs
        angles = joint_angles(self.model, state.qpos)
        first = memory.elapsed == 0.0
        left, right = legs.ankles_x(state.qpos, angles)
        cp = capture_point(sensors)
        lead_right = jnp.where(first, jnp.abs(right - cp) < jnp.abs(left - cp), memory.lead_right)
        feet = jnp.where(first, jnp.stack([left, right]), memory.feet)
        hip_now = jnp.stack(legs.hip_position(state.qpos))
        hip_z0 = jnp.where(first, hip_now[1], memory.hip_height_start)
        lead_x = jnp.where(lead_right, feet[1], feet[0])
        trail_x = jnp.where(lead_right, feet[0], feet[1])

        # The COM follows a smooth path to over the lead foot while the hip goes down: the
        # hip's target is nudged by the COM's error, and the legs reach from it to both feet
        # where they were, so they push the body there as a closed chain.
        shift = jnp.clip(memory.elapsed / c.catch_time, 0.0, 1.0)
        shift = shift * shift * (3.0 - 2.0 * shift)
        com_start = jnp.where(first, sensors.com_pos[0], memory.com_start)
        centre = lead_x + 0.5 * (legs.toe_x + legs.heel_x)
        com_goal = com_start + shift * (centre + c.com_ahead - com_start)
        nudge = jnp.clip(c.com_gain * (com_goal - sensors.com_pos[0])
                         - c.com_damping * sensors.com_vel[0], -0.15, 0.15)
        hip = jnp.stack([hip_now[0] + nudge,
                         hip_z0 + shift * (legs.sole + c.hip_height - hip_z0)])
        s = jnp.clip((memory.elapsed - c.catch_time) / c.gather_time, 0.0, 1.0)
        ease = s * s * (3.0 - 2.0 * s)
        ground = legs.sole - 0.01
        trail_target = (trail_x + ease * (lead_x - trail_x),
                        ground + c.clearance * jnp.sin(np.pi * s))
        pitch = np.deg2rad(c.trunk_pitch_deg)
        lead = jnp.stack(legs.reach(pitch, lead_x - hip[0], ground - hip[1]))
        # The trailing foot is placed from where the hip is, not where it is nudged to.
        trail = jnp.stack(legs.reach(pitch, trail_target[0] - hip_now[0],
                                     trail_target[1] - hip[1]))
        target = fused.set_at(self._stand, self._side["l"], jnp.where(lead_right, trail, lead))
        target = fused.set_at(target, self._side["r"], jnp.where(lead_right, lead, trail))

        crouching = memory.elapsed - c.catch_time - c.gather_time
        start = jnp.where(crouching <= 0.0, target, memory.crouch_start)
        alpha = jnp.clip(crouching / c.crouch_time, 0.0, 1.0)
        target = jnp.where(crouching > 0.0, start + alpha * (self._crouch - start), target)
        offset = ankle_com_offset(sensors, c.ankle_com_gain, c.ankle_velocity_gain, c.com_ahead)
        # The ankles hold the COM over the feet once the weight is on the lead foot.
        gain = jnp.clip((memory.elapsed - c.catch_time) / 0.2 + 1.0, 0.0, 1.0)
        target = fused.add_at(target, self._ankles, gain * offset)
        memory = GatherMemory(lead_right, feet, hip_z0, com_start, start,
                              memory.elapsed + self.model.dt)
        return Command(target, self._kp, self._kd, jnp.zeros_like(target)), memory

    def nominal_state(self, model=None):
        return split_state(model or self.model)


def split_state(model, split: float = 0.55) -> tuple[np.ndarray, np.ndarray]:
    """At rest in a split stance: right foot `split` m ahead of the left, hip over the
    middle, knees slightly bent, trunk upright, feet flat on the floor."""
    from mjx_compose.physics import standing_qpos

    legs = PlanarLegs(model)
    pitch = np.deg2rad(5.0)
    hip = (0.0, legs.sole + float(np.sqrt((legs.thigh + legs.shank - 0.05) ** 2
                                          - (split / 2) ** 2)))
    angles = np.array(poses.standing_pose(model), np.float64)
    for side, x in (("l", -split / 2), ("r", split / 2)):
        h, k, a = (float(v) for v in legs.reach(pitch, x - hip[0], legs.sole - hip[1]))
        angles[[legs.hip[side], legs.knee[side], legs.ankle[side]]] = h, k, a
    qpos = standing_qpos(model, angles, pitch=pitch)
    return qpos, np.zeros(model.mj_model.nv)
