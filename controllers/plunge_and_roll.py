"""`plunge-and-roll`: dive forward onto the hands and roll over the shoulders onto the
back (voluntary), on flat ground or down a flight of stairs.

A pose machine: the figure crouches and leans, arms forward (`gather`); the legs drive
it forward and up into a dive, arms reaching ahead (`dive`); once a hand or the head
touches (or the dive has lasted `dive_seconds`) it tucks, chin and knees in, so the
body rolls over the shoulders (`tuck`); once past upside down (the pelvis's up axis
pointing backward) it opens into lying face up (`open`), where supine-to-kneel, then
the rest of the automatic repertoire, takes over.

Pre-conditions: standing (both feet down, the pelvis above `min_height` relative to the
  ground, within `max_tilt_deg` of vertical, the COM inside the support and slower than
  `max_speed`).
Post-conditions: lying face up, low and slow (supine-to-kneel's pre-conditions with
  `done_speed`).
Expected performance: the roll keeps turning forward (the pelvis never pitches more than
  `max_back_tilt_deg` backward of upright, which a fall onto the back would), and lies
  face up within `time_limit` seconds.
Nominal state: standing at the equilibrium lean, at rest, the toes `TOP_GAP` m behind the
  top edge of a flight of stairs (`stairs_scene()`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers import poses
from controllers.fsm import PoseController, PoseFSM
from controllers.margins import standing_margin
from controllers.prone_to_kneel import lying_margin
from mjx_compose.scene import Scene, stairs

TOES = 0.21  # m: the toes ahead of the ankles, standing
TOP_GAP = 0.05  # m: the toes this far behind the top edge in the nominal state
STAIR_STEPS, STAIR_RISE = 4, 0.15


def stairs_scene(ankle_x: float = 0.0, steps: int = STAIR_STEPS, rise: float = STAIR_RISE
                 ) -> Scene:
    """The nominal scene: the figure on a landing whose top edge is `TOP_GAP` ahead of its
    toes, `steps` steps of `rise` m down to the floor."""
    return Scene(stairs(ankle_x + TOES + TOP_GAP, steps, rise))


@dataclass(frozen=True)
class PlungeAndRollConfig:
    min_height: float = 0.85  # m, pelvis above the ground
    max_tilt_deg: float = 20.0
    max_speed: float = 0.3  # m/s
    done_face_angle_deg: float = 50.0
    done_height: float = 0.35  # m, pelvis
    done_speed: float = 0.3  # m/s (supine-to-kneel starts below this)
    max_back_tilt_deg: float = 60.0
    time_limit: float = 4.0
    # Poses (degrees, in POSE_JOINTS order) and timings, from `tools/tune_plunge.py`
    # (random searches over plunges on flat ground and stairs, then over whole stunts).
    gather: tuple = (-46.7, 41.2, -31.0, 68.5, 3.9, 14.9, -7.2)
    dive: tuple = (-83.9, 11.2, 39.8, 144.8, 0.6, 44.7, 22.4)
    tuck: tuple = (-130.7, 165.0, 49.1, 148.7, 68.8, 90.0, 75.1)
    open: tuple = (6.1, 2.5, 37.4, 18.8, 6.2, 6.5, 9.9)
    gather_seconds: float = 0.972
    dive_seconds: float = 0.985  # at most: the tuck starts once a hand or the head touches
    tuck_seconds: float = 1.2  # at most: the figure opens once past upside down
    blends: tuple = (0.318, 0.114, 0.082, 0.327)  # s to blend into each pose
    gain_scale: float = 1.0  # on the standing gains while gathering and diving


POSE_JOINTS = ("hip", "knee", "ankle", "shoulder", "elbow", "waist", "neck")
GATHER, DIVE, TUCK, OPEN = range(4)


def default_config() -> PlungeAndRollConfig:
    return PlungeAndRollConfig()


def standing_on(model, scene: Scene):
    """`poses.standing_state` on the ground under the ankles (x = 0) of `scene`."""
    qpos, qvel = poses.standing_state(model)
    surfaces = scene.surfaces()
    under = [top for x0, x1, top in surfaces if x0 <= 0.0 <= x1]
    qpos = qpos.copy()
    qpos[1] += max(under, default=0.0)
    return qpos, qvel


class PlungeAndRoll(PoseController):
    name = "plunge-and-roll"
    priority = 6.0
    voluntary = True

    @staticmethod
    def default_config():
        return default_config()

    def __init__(self, model, config=None):
        super().__init__(model, config)
        c = self.config
        pose = lambda p: model.pose(dict(zip(POSE_JOINTS, p)))  # noqa: E731
        standing_kp = model.per_joint(poses.scaled(poses.STAND_KP, c.gain_scale))
        standing_kd = model.per_joint(poses.STAND_KD)
        ground_kp = model.per_joint(poses.GROUND_KP)
        ground_kd = model.per_joint(poses.GROUND_KD)
        touched = lambda s, _state: (s.contacts.hand_l | s.contacts.hand_r  # noqa: E731
                                     | s.contacts.head)
        past_inverted = lambda s, _state: s.up[0] < -0.3  # noqa: E731
        self.fsm = PoseFSM(
            [pose(c.gather), pose(c.dive), pose(c.tuck), pose(c.open)],
            np.stack([standing_kp, standing_kp, ground_kp, ground_kp]),
            np.stack([standing_kd, standing_kd, ground_kd, ground_kd]),
            [c.gather_seconds, c.dive_seconds, c.tuck_seconds, 1e6], blend=list(c.blends),
            advance_when=[None, touched, past_inverted, None])

    def pre(self, sensors, state):
        c = self.config
        return standing_margin(sensors, c.min_height, c.max_tilt_deg, c.max_speed)

    def post(self, sensors, state, memory=None):
        c = self.config
        return lying_margin(sensors, False, c.done_face_angle_deg, c.done_height,
                            c.done_speed) > 0

    def expected(self, sensors, state, memory):
        c = self.config
        # Before the tuck the figure must not tip backward (a fall onto its back).
        back = (sensors.up[0] < -np.sin(np.deg2rad(c.max_back_tilt_deg))) \
            & (memory.phase < TUCK)
        return ~back & (memory.elapsed < c.time_limit)

    def nominal_state(self, model=None):
        return standing_on(model or self.model, stairs_scene())

    def nominal_scene(self):
        return stairs_scene()
