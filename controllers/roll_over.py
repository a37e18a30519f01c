"""`roll-over`: from lying face up, roll sideways onto the front (the skeleton's).

The skeleton's trunk touches the ground through spheres and a capsule along its long axis,
so it rolls easily once its limbs let it. It rolls toward the side it already lies tilted
to (the near side; the right when it lies exactly flat): the far leg lifts and swings
across and the far arm reaches overhead while the trunk twists toward the near side (the
reach); the far foot plants across the body and the far arm comes down over it, which
carries the figure onto its near side (the push); the trunk keeps twisting until the chest
faces the floor (the over). It lands face down with the arms overhead and the thighs
apart, a wide base that keeps it flat instead of rocking back onto its side; the elbows
bend (face down and overhead, that lifts the hands off the floor) and the hands come in
beside the shoulders: the start of prone-to-kneel's hands path. (Brought in from out to
the sides instead, the hands stay pinned to the floor by friction, and prone-to-kneel
takes its pike path.) The planar robot cannot roll: it gets up from its back with
supine-to-kneel.

Pre-conditions: lying face up (pelvis facing within `max_face_angle_deg` of straight up),
  pelvis lower than `max_height`, nearly at rest (COM speed under `max_speed`).
Post-conditions: lying face down (pelvis facing within `face_down_deg` of straight down),
  low and slower than 0.1 m/s, with the hands in beside the shoulders for `hands_in_hold`
  s: the start of prone-to-kneel's hands path.
Expected performance: it lies face down with the hands in within `time_limit` s, the
  figure on the ground all along (pelvis lower than `max_lying_height`) and not face down
  within its first `start_window` s (started there, it has nothing to do).
Nominal state: lying face up at rest, arms by the sides (`poses.lying_state`).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from controllers import poses
from controllers.fsm import PoseController, PoseFSM
from controllers.lie_flat import roll
from controllers.prone_to_kneel import lying_margin


@dataclass(frozen=True)
class RollOverConfig:
    max_face_angle_deg: float = 50.0
    max_height: float = 0.35  # m, pelvis
    max_lying_height: float = 0.5  # m, pelvis: higher, the figure is not lying
    start_window: float = 0.1  # s
    max_speed: float = 0.3  # m/s, COM
    face_down_deg: float = 30.0
    time_limit: float = 6.0  # s: the roll and the hands in take about 4.9
    # The roll's poses (degrees, in ROLL_JOINTS order, "near" the side it rolls onto) and
    # timings, found by a (1+1) search in MuJoCo C from lying face up flat and tilted 2-5
    # degrees toward the near side, arms by the sides and in the star (docs/tuning.md).
    reach: tuple = (85, -36, 76, -67, -37, 102, 160, 9, -18, -59, 41, 55, 20, -45, 16)
    push: tuple = (75, -88, 4, 18, 20, 3, 134, 23, 39, -28, 46, 10, -13, -21, 52)
    over: tuple = (8, -52, 2, 27, -60, 80, 145, 51, 45, -60, 13, 55, 41, -45, 44)
    durations: tuple = (0.37, 1.42, 0.82)  # s in the reach, push and over
    blends: tuple = (0.68, 0.36, 0.1)  # s to blend into each
    # Then face down, the thighs apart: the arms reach overhead as it lands, the elbows
    # bend, and the hands come in beside the shoulders (shoulder flexion, elbow flexion,
    # shoulder abduction in degrees; s in each and to blend into each). Hands in with the
    # arms abducted 15-30 degrees, or the thighs 15 apart, kneel-to-crouch later fell
    # sideways on most of the tuning starts (docs/tuning.md).
    land_arms: tuple = (150, 0, 30)
    bend_arms: tuple = poses.FACE_DOWN_BEND_ARMS
    hands_in_arms: tuple = poses.FACE_DOWN_HANDS_IN_ARMS
    thighs_apart_deg: float = poses.FACE_DOWN_THIGHS_APART_DEG
    face_down_durations: tuple = (1.0, 0.6)  # s in the land and bend (hands in: held)
    face_down_blends: tuple = (0.5, 0.4, 0.6)
    hands_in_hold: float = 0.6  # s


ROLL_JOINTS = ("shoulder_y_near", "shoulder_z_near", "elbow_y_near", "hip_x_near",
               "hip_y_near", "knee_x_near", "shoulder_y_far", "shoulder_z_far", "hip_x_far",
               "hip_y_far", "knee_x_far", "waist_z", "waist_y", "waist_x", "neck_z")
# Turning about the long axis: mirrored to the other side, these change sign. (The limbs'
# joints are mirrored in the model, so a sided angle keeps its sign on the other side.)
TWIST_JOINTS = ("waist_z", "waist_y", "neck_z")


def default_config() -> RollOverConfig:
    return RollOverConfig()


def side_pose(model, degrees: tuple, near: str) -> np.ndarray:
    """A roll pose with `near` ("l" or "r") the side the figure rolls onto."""
    far = "l" if near == "r" else "r"
    sign = 1.0 if near == "r" else -1.0
    angles = {}
    for joint, value in zip(ROLL_JOINTS, degrees):
        name = joint.replace("_near", f"_{near}").replace("_far", f"_{far}")
        angles[name] = sign * value if joint in TWIST_JOINTS else value
    return model.pose({}, **angles)


class RollOver(PoseController):
    name = "roll-over"
    priority = 2.6  # below lie-flat (rolled onto a side), above the get-ups
    time_limit = RollOverConfig.time_limit  # s alone (sampled): longer than the sampler's 4

    @staticmethod
    def default_config():
        return default_config()

    def __init__(self, model, config=None):
        super().__init__(model, config)
        if model.planar:
            raise ValueError("roll-over is the skeleton's: the planar robot cannot roll")
        c = self.config
        face_down = [poses.face_down_pose(model, arms, c.thighs_apart_deg)
                     for arms in (c.land_arms, c.bend_arms, c.hands_in_arms)]
        paths = [[side_pose(model, p, near) for p in (c.reach, c.push, c.over)] + face_down
                 for near in "rl"]
        per_path = len(paths[0])
        durations = [*c.durations, *c.face_down_durations, np.inf]
        blends = [*c.blends, *c.face_down_blends]
        self.fsm = PoseFSM([*paths[0], *paths[1]], model.per_joint(poses.GROUND_KP),
                           model.per_joint(poses.GROUND_KD), durations * 2, blend=blends * 2)
        self.left_path = per_path  # the first phase of the roll onto the left side
        self.last_phases = np.array([per_path - 1, 2 * per_path - 1], np.int32)
        self._face_down = float(np.cos(np.deg2rad(c.face_down_deg)))

    def act(self, sensors, state, memory, t):
        # The side is chosen on the first step: toward the side it lies tilted to
        # (roll < 0: the left side lower).
        first = memory.elapsed == 0
        side = jnp.where(roll(sensors) < 0, self.left_path, 0).astype(jnp.int32)
        memory = memory._replace(phase=jnp.where(first, side, memory.phase))
        return super().act(sensors, state, memory, t)

    def pre(self, sensors, state):
        c = self.config
        return lying_margin(sensors, False, c.max_face_angle_deg, c.max_height, c.max_speed)

    def post(self, sensors, state, memory=None):
        c = self.config
        hands_in = (jnp.any(memory.phase == self.last_phases)
                    & (memory.phase_time > c.hands_in_hold))
        return ((sensors.facing[2] < -self._face_down) & (sensors.pelvis_pos[2] < c.max_height)
                & (jnp.linalg.norm(sensors.com_vel) < 0.1) & hands_in)

    def expected(self, sensors, state, memory):
        c = self.config
        face_down_at_start = (memory.elapsed < c.start_window) & (sensors.facing[2]
                                                                  < -self._face_down)
        return ((memory.elapsed < c.time_limit) & (sensors.pelvis_pos[2] < c.max_lying_height)
                & ~face_down_at_start)

    def nominal_state(self, model=None):
        return poses.lying_state(model or self.model, face_down=False)
