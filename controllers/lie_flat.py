"""`lie-flat`: from lying rolled onto a side, spread the arms and legs until lying flat.

A limp fall leaves the skeleton resting rolled 30-60 degrees onto a shoulder and hip, face
down or face up, or on its side; neither get-up starts from there. Arms spread out to the
sides and legs apart (a star) make that rest unstable: the figure rolls flat onto its
front or back, whichever is nearer, and holds the star, whose wide base keeps it flat
(bringing the hands in to the shoulders instead rolls a face-down figure back onto its
side). The get-ups start from the star: prone-to-kneel's pike path and roll-over blend
out of it. The planar robot cannot roll; this is the skeleton's controller.

Pre-conditions: lying (pelvis lower than `max_height`), nearly at rest (COM speed under
  `max_speed`), the pelvis rolled more than `min_roll_deg` onto a side (its lateral axis
  that far from horizontal).
Post-conditions: flat (rolled less than `flat_roll_deg`) in the star, the COM slower than
  0.1 m/s, after `settle_time` s.
Expected performance: it lies flat within `time_limit` s, the figure on the ground all
  along (pelvis lower than `max_lying_height`) and rolled when it starts (not flat within
  its first `start_window` s): started standing, or already flat, it has nothing to do.
Nominal state: face down, rolled 45 degrees (the left side up), at rest (`rolled_state`).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from controllers import poses
from controllers.fsm import PoseController, PoseFSM
from controllers.margins import horizontal, soft_min


@dataclass(frozen=True)
class LieFlatConfig:
    max_height: float = 0.35  # m, pelvis
    max_lying_height: float = 0.5  # m, pelvis: higher, the figure is not lying
    start_window: float = 0.1  # s
    max_speed: float = 0.3  # m/s, COM
    min_roll_deg: float = 20.0
    flat_roll_deg: float = 10.0
    shoulder_abduction_deg: float = 80.0  # both arms out to the sides
    hip_abduction_deg: float = 30.0  # legs apart
    blend: float = 0.3  # s into the star
    settle_time: float = 0.8  # s
    time_limit: float = 3.0


def default_config() -> LieFlatConfig:
    return LieFlatConfig()


def roll(sensors) -> jnp.ndarray:
    """Sine of the pelvis's roll: the height of its lateral (left) axis, -1 to 1."""
    up, facing = sensors.up, sensors.facing
    return up[0] * facing[1] - up[1] * facing[0]


def star_pose(model, config: LieFlatConfig) -> np.ndarray:
    hip, shoulder = config.hip_abduction_deg, config.shoulder_abduction_deg
    return model.pose({}, hip_y_l=-hip, hip_y_r=-hip, shoulder_z_l=shoulder,
                      shoulder_z_r=shoulder)


def rolled_state(model, roll_deg: float = 45.0, face_down: bool = True
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Lying face down (or up) rolled `roll_deg` about the long axis, settled in the relaxed
    pose `default` lies in."""
    angles = model.pose({"hip": -20, "knee": 30, "elbow": 30, "waist": 10})
    pitch = np.pi / 2 if face_down else -np.pi / 2
    qpos = poses.placed_qpos(model, angles, pitch, roll=np.deg2rad(roll_deg))
    return poses.settled_state(model, qpos, angles, kp=25.0, kd=4.0)


class LieFlat(PoseController):
    name = "lie-flat"
    priority = 2.7  # above the get-ups, which must not start rolled onto a side

    @staticmethod
    def default_config():
        return default_config()

    def __init__(self, model, config=None):
        super().__init__(model, config)
        if model.planar:
            raise ValueError("lie-flat is the skeleton's: the planar robot cannot roll")
        c = self.config
        self.fsm = PoseFSM([star_pose(model, c)], model.per_joint(poses.GROUND_KP),
                           model.per_joint(poses.GROUND_KD), [np.inf], blend=c.blend)
        self._min_roll = float(np.sin(np.deg2rad(c.min_roll_deg)))
        self._flat_roll = float(np.sin(np.deg2rad(c.flat_roll_deg)))

    def pre(self, sensors, state):
        c = self.config
        return soft_min((jnp.abs(roll(sensors)) - self._min_roll) / 0.1,
                        (c.max_height - sensors.pelvis_pos[2]) / 0.1,
                        (c.max_speed - horizontal(sensors.com_vel)) / c.max_speed)

    def post(self, sensors, state, memory=None):
        return ((jnp.abs(roll(sensors)) < self._flat_roll)
                & (jnp.linalg.norm(sensors.com_vel) < 0.1)
                & (memory.elapsed > self.config.settle_time))

    def expected(self, sensors, state, memory):
        c = self.config
        flat_at_start = (memory.elapsed < c.start_window) & (jnp.abs(roll(sensors))
                                                             < self._flat_roll)
        return ((memory.elapsed < c.time_limit) & (sensors.pelvis_pos[2] < c.max_lying_height)
                & ~flat_at_start)

    def nominal_state(self, model=None):
        return rolled_state(model or self.model)
