"""`stand-to-sit`: sit down on a chair behind the figure (voluntary).

A pose machine: the knees and hips bend and the trunk and arms reach forward while the
ankles keep the COM over the feet (`lower`), then the hips go back and down until the
pelvis is on the seat (`sit`), and the figure settles upright on it (`seated`, held for
as long as it stays active: it `sustains`, so it keeps the figure seated until the user
asks for another controller).

Pre-conditions: standing (both feet down, the pelvis above `min_height` relative to the
  ground, within `max_tilt_deg` of vertical, the COM inside the support and slower than
  `max_speed`) with a seat behind: the ground profile (`Sensors.ground_profile`) shows a
  surface `min_seat`-`max_seat` m high `seat_behind` m behind the COM and the floor right
  behind the heels (no seat edge under the feet); the skeleton also faces the way the
  props do (+x) within `max_heading_deg`, since its ground profile runs along x.
Post-conditions: seated: the pelvis or both thighs on the seat, both feet on the floor, the trunk within
  `seated_tilt_deg` of vertical, the COM slower than `seated_speed`.
Expected performance: nothing but the feet, the pelvis and the thighs touches anything,
  the pelvis within 50 deg of vertical, and seated within `time_limit`.
Nominal state: standing at the equilibrium lean, at rest, its heels `SEAT_GAP` m in front
  of the seat (the scene `chair_scene()` places the chair there).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from controllers import poses
from controllers.fsm import PoseController, PoseFSM
from controllers.margins import (ankle_com_offset, both_feet_down, horizontal, soft_min,
                                 standing_margin, upright_margin)
from mjx_compose import fused
from mjx_compose.scene import SEAT_HEIGHT, Scene, chair
from mjx_compose.sensors import PROFILE_OFFSETS

SEAT_GAP = 0.2  # m: the seat's front edge this far behind the ankles in the nominal state
# Seat heights (m) the chair controllers are sampled on: the stunt's range (0.40-0.43) by
# the centimetre, the nominal 0.42 first. Rising from a seat 1.5 cm lower than the chair
# it is sampled on (the feet lifted off the floor) fails where it succeeds in place.
SAMPLED_SEATS = (SEAT_HEIGHT, 0.40, 0.41, 0.43)


def chair_scene(ankle_x: float = 0.0, seat_height: float | None = None) -> Scene:
    """The nominal scene: a chair whose seat's front edge is `SEAT_GAP` behind `ankle_x`."""
    if seat_height is None:
        return Scene(chair(ankle_x - SEAT_GAP))
    return Scene(chair(ankle_x - SEAT_GAP, seat_height))


def chair_scenes() -> tuple[Scene, ...]:
    """`chair_scene()` with each of the `SAMPLED_SEATS` heights."""
    return tuple(chair_scene(seat_height=h) for h in SAMPLED_SEATS)


@dataclass(frozen=True)
class StandToSitConfig:
    min_height: float = 0.85  # m, pelvis above the ground
    max_tilt_deg: float = 20.0
    max_speed: float = 0.3  # m/s
    min_seat: float = 0.35  # m: seat height range
    max_seat: float = 0.6
    seat_behind: float = 0.5  # m: where, behind the COM, the seat must be
    max_heading_deg: float = 15.0  # the skeleton: its heading off +x (the props' axis)
    lower_seconds: float = 0.8
    sit_seconds: float = 0.7
    settle_seconds: float = 0.4  # the blend into the seated pose
    seated_tilt_deg: float = 30.0
    seated_speed: float = 0.1
    time_limit: float = 3.0
    ankle_com_gain: float = 1.5
    ankle_velocity_gain: float = 0.3


def default_config() -> StandToSitConfig:
    return StandToSitConfig()


LOWER = 0


def on_seat(sensors):
    """The pelvis or both thighs rest on something (the seat)."""
    c = sensors.contacts
    return c.pelvis | (c.thigh_l & c.thigh_r)


def lower_pose(model):
    return model.pose({"hip": -70, "knee": 75, "ankle": -5, "waist": 30, "shoulder": 70,
                       "elbow": 10})


def sit_pose(model):
    return model.pose({"hip": -95, "knee": 95, "ankle": 0, "waist": 25, "shoulder": 60,
                       "elbow": 20})


def seated_pose(model):
    return model.pose({"hip": -90, "knee": 90, "ankle": 0, "waist": 5, "shoulder": 15,
                       "elbow": 40})


def heading_margin(sensors, max_heading_deg: float) -> jax.Array:
    """Positive while the figure's heading (square to the pelvis's lateral axis, as
    `sensors.heading_frame` turns it) is within `max_heading_deg` of +x (normalized)."""
    lateral = jnp.cross(sensors.up, sensors.facing)
    forward_x = lateral[1] / jnp.maximum(jnp.linalg.norm(lateral[:2]), 1e-6)
    cos_limit = np.cos(np.deg2rad(max_heading_deg))
    return (forward_x - cos_limit) / (1.0 - cos_limit)


def seated_state(model) -> tuple[np.ndarray, np.ndarray]:
    """Sitting at rest on the chair of `chair_scene()`: the seated pose with the feet flat
    at x = 0, settled onto the seat (MuJoCo C, the servos holding the pose)."""
    from mjx_compose.model import with_scene
    from mjx_compose.physics import standing_qpos

    angles = seated_pose(model)
    scene = with_scene(model.name, chair_scene())
    qpos = standing_qpos(scene, angles, pitch=0.0, clearance=-0.01)
    return poses.settled_state(scene, qpos, angles, kp=400.0, kd=30.0, seconds=1.0)


class StandToSit(PoseController):
    name = "stand-to-sit"
    priority = 6.0
    voluntary = True
    sustains = True

    @staticmethod
    def default_config():
        return default_config()

    def __init__(self, model, config=None):
        super().__init__(model, config)
        c = self.config
        kp = model.per_joint(poses.scaled(poses.STAND_KP, 0.6))
        kd = model.per_joint(poses.STAND_KD)
        self.fsm = PoseFSM([lower_pose(model), sit_pose(model), seated_pose(model)], kp, kd,
                           [c.lower_seconds, c.sit_seconds, 1e6],
                           blend=[c.lower_seconds, c.sit_seconds, c.settle_seconds])
        self._ankles = np.array(model.flexion_indices("ankle"))
        self._seat_at = int(np.argmin(np.abs(PROFILE_OFFSETS + c.seat_behind)))
        self._under_feet = np.flatnonzero(np.abs(PROFILE_OFFSETS) <= 0.1)

    def pre(self, sensors, state):
        c = self.config
        seat = sensors.ground_profile[self._seat_at]
        clear = fused.amax(jnp.abs(fused.take(sensors.ground_profile, self._under_feet)))
        margins = [standing_margin(sensors, c.min_height, c.max_tilt_deg, c.max_speed),
                   (seat - c.min_seat) / 0.05, (c.max_seat - seat) / 0.05,
                   (0.02 - clear) / 0.02]
        if not self.model.planar:
            margins.append(heading_margin(sensors, c.max_heading_deg))
        return soft_min(*margins)

    def post(self, sensors, state, memory=None):
        c = self.config
        return (on_seat(sensors) & both_feet_down(sensors)
                & (upright_margin(sensors, c.seated_tilt_deg) > 0)
                & (horizontal(sensors.com_vel) < c.seated_speed))

    def expected(self, sensors, state, memory):
        contacts = sensors.contacts
        others = (contacts.hand_l | contacts.hand_r | contacts.knee_l | contacts.knee_r
                  | contacts.head | contacts.torso)
        seated = on_seat(sensors) | (memory.elapsed < self.config.time_limit)
        return ~others & (upright_margin(sensors, 50.0) > 0) & seated

    def adjust(self, command, sensors, state, memory):
        c = self.config
        offset = ankle_com_offset(sensors, c.ankle_com_gain, c.ankle_velocity_gain, 0.0)
        offset = jnp.where(memory.phase == LOWER, offset, 0.0)
        return command._replace(target=fused.add_at(command.target, self._ankles, offset))

    def nominal_state(self, model=None):
        return poses.standing_state(model or self.model)

    def nominal_scene(self):
        return chair_scene()

    def sample_scenes(self):
        return chair_scenes()
