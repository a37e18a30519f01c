"""`sit-to-crouch`: from sitting on a chair, lean forward and lift off into a squat on flat
feet, where crouch-to-stand takes over (voluntary).

A pose machine: the trunk and arms swing forward and the knees fold so the feet come
under the body (`lean`, until the COM is over the feet), then the hips and knees push the
pelvis off the seat (`lift`) into a squat that the ankles keep over the feet (`squat`).

Pre-conditions: seated (`stand_to_sit.on_seat`: the pelvis or both thighs on the seat), both
  feet on the floor, the trunk within `max_tilt_deg` of vertical, settled: the COM slower
  than `max_speed` and the pelvis turning slower than `max_pitch_rate`.
Post-conditions: crouched: both feet down, off the seat, no knee, head or torso down, the COM
  inside their support by `crouched_margin` and slower than `crouched_speed`, the pelvis
  within `crouched_tilt_deg` of vertical and turning slower than `crouched_pitch_rate`, and
  `min_height`-`max_height` m above the floor
  (crouch-to-stand's pre-conditions hold).
Expected performance: no knee, head or torso down (the hands may push on the seat), the
  pelvis within `max_lean_deg` of vertical, a foot down once squatting, and crouched
  within `time_limit`.
Nominal state: `stand_to_sit`'s seated state: settled on the chair of `chair_scene()`.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from controllers import poses
from controllers.fsm import PoseController, PoseFSM
from controllers.margins import (ankle_com_offset, both_feet_down, horizontal, sign_margin,
                                 soft_min, upright_margin)
from controllers.stand_to_sit import on_seat
from mjx_compose import fused


@dataclass(frozen=True)
class SitToCrouchConfig:
    max_tilt_deg: float = 35.0
    max_speed: float = 0.02  # m/s: settled on the seat
    max_pitch_rate: float = 0.05  # rad/s
    # The lean and lift poses (degrees of flexion, `Model.pose`), how long each blends in,
    # and the gains (a share of the standing ones); `tools/tune_sit.py` searched them.
    lean_hip: float = -122.573
    lean_knee: float = 99.278
    lean_ankle: float = -16.176
    lean_waist: float = 47.242
    lean_shoulder: float = 57.839
    lift_hip: float = -126.593
    lift_knee: float = 104.13
    lift_ankle: float = -27.138
    lift_waist: float = 25.766
    lift_shoulder: float = 65.795
    lean_seconds: float = 0.632
    lift_seconds: float = 0.749
    gain_scale: float = 0.973
    over_feet: float = -0.009  # m: the lean ends once the COM is this far inside the feet
    crouched_margin: float = 0.02  # m
    crouched_speed: float = 0.15  # m/s
    crouched_pitch_rate: float = 0.5  # rad/s: the trunk has stopped swinging forward
    crouched_tilt_deg: float = 55.0  # the pelvis this near vertical (crouch-to-stand: 60)
    min_height: float = 0.35  # m, pelvis above the floor
    max_height: float = 0.8
    max_lean_deg: float = 70.0
    time_limit: float = 3.0
    ankle_com_gain: float = 1.5
    ankle_velocity_gain: float = 0.3
    com_ahead: float = 0.03


def default_config() -> SitToCrouchConfig:
    return SitToCrouchConfig()


LEAN, LIFT, SQUAT = 0, 1, 2
POSE_JOINTS = ("hip", "knee", "ankle", "waist", "shoulder")


def phase_pose(model, config: SitToCrouchConfig, phase: str) -> np.ndarray:
    """The `lean` or `lift` pose of `config` (elbows slightly bent)."""
    degrees = {j: getattr(config, f"{phase}_{j}") for j in POSE_JOINTS}
    return model.pose({**degrees, "elbow": 10 if phase == "lean" else 15})


class SitToCrouch(PoseController):
    name = "sit-to-crouch"
    priority = 3.5  # below crouch-to-stand, which takes the squat it holds
    voluntary = True
    sustains = True  # holds the squat until crouch-to-stand bids

    @staticmethod
    def default_config():
        return default_config()

    def __init__(self, model, config=None):
        super().__init__(model, config)
        c = self.config
        kp = model.per_joint(poses.scaled(poses.STAND_KP, c.gain_scale))
        kd = model.per_joint(poses.STAND_KD)
        over_feet = lambda sensors, state: sensors.com_margin > c.over_feet  # noqa: E731
        self.fsm = PoseFSM([phase_pose(model, c, "lean"), phase_pose(model, c, "lift"),
                            poses.crouch_pose(model)],
                           kp, kd, [c.lean_seconds * 2, c.lift_seconds, 1e6],
                           blend=[c.lean_seconds, c.lift_seconds, 0.4],
                           advance_when=[over_feet, None, None])
        self._ankles = np.array(model.flexion_indices("ankle"))
        # The pelvis's pitch rate: the planar robot's pitch joint; the skeleton's free
        # joint turning about the pelvis's lateral (y) axis, in the pelvis's frame.
        self._pitch_dof = 2 if model.planar else 4

    def _pitch_rate(self, state):
        return state.qvel[self._pitch_dof]

    def pre(self, sensors, state):
        c = self.config
        return soft_min(sign_margin(on_seat(sensors)), sign_margin(both_feet_down(sensors)),
                        upright_margin(sensors, c.max_tilt_deg),
                        (c.max_speed - horizontal(sensors.com_vel)) / c.max_speed,
                        (c.max_pitch_rate - jnp.abs(self._pitch_rate(state))) / c.max_pitch_rate)

    def post(self, sensors, state, memory=None):
        c = self.config
        h = sensors.pelvis_pos[2]
        return (both_feet_down(sensors) & ~_others(sensors) & ~on_seat(sensors)
                & (sensors.com_margin > c.crouched_margin)
                & (horizontal(sensors.com_vel) < c.crouched_speed)
                & (jnp.abs(self._pitch_rate(state)) < c.crouched_pitch_rate)
                & (upright_margin(sensors, c.crouched_tilt_deg) > 0)
                & (h > c.min_height) & (h < c.max_height))

    def expected(self, sensors, state, memory):
        c, contacts = self.config, sensors.contacts
        return (~_others(sensors) & (upright_margin(sensors, c.max_lean_deg) > 0)
                & ((memory.phase < SQUAT) | contacts.foot_l | contacts.foot_r)
                & (memory.elapsed < c.time_limit))

    def adjust(self, command, sensors, state, memory):
        c = self.config
        offset = ankle_com_offset(sensors, c.ankle_com_gain, c.ankle_velocity_gain, c.com_ahead)
        offset = jnp.where(memory.phase == SQUAT, offset, 0.0)
        return command._replace(target=fused.add_at(command.target, self._ankles, offset))

    def nominal_state(self, model=None):
        from controllers.stand_to_sit import seated_state

        return seated_state(model or self.model)

    def nominal_scene(self):
        from controllers.stand_to_sit import chair_scene

        return chair_scene()

    def sample_scenes(self):
        from controllers.stand_to_sit import chair_scenes

        return chair_scenes()


def _others(sensors):
    """Knees, head or torso down (the hands may push on the seat)."""
    c = sensors.contacts
    return c.knee_l | c.knee_r | c.head | c.torso
