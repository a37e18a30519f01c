"""`prone-to-kneel`: from lying face down, push up onto hands and knees.

Phases: hands come under the shoulders with bent elbows; the arms push the chest up;
hips and knees flex to draw the knees under the pelvis; then the kneeling pose is held.

Pre-conditions: lying face down (pelvis facing within `max_face_angle_deg` of straight
  down), pelvis lower than `max_height`, nearly at rest (COM speed under `max_speed`).
Post-conditions (`kneeling`): a knee and a hand on the ground, pelvis between 0.4 and
  0.7 m, pelvis pitched forward between 45 and 85 degrees, COM slower than 0.1 m/s.
Expected performance: the pelvis does not roll onto its back (facing stays downward of
  horizontal) and the kneel is reached within `time_limit` seconds.
Nominal state: lying prone at rest, hands near the shoulders (`poses.lying_state`).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from controllers import poses
from controllers.fsm import PoseController, PoseFSM
from controllers.margins import horizontal, soft_min
from mjx_compose.sensors import heading_frame


@dataclass(frozen=True)
class ProneToKneelConfig:
    max_face_angle_deg: float = 35.0
    max_height: float = 0.35  # m, pelvis
    max_speed: float = 0.3
    time_limit: float = 4.0


def default_config() -> ProneToKneelConfig:
    return ProneToKneelConfig()


def lying_margin(sensors, face_down: bool, max_face_angle_deg: float, max_height: float,
                 max_speed: float) -> jnp.ndarray:
    """Lying face down (or up), low and nearly at rest, as a margin."""
    cos_face = np.cos(np.deg2rad(max_face_angle_deg))
    facing_up = -sensors.facing[2] if face_down else sensors.facing[2]
    return soft_min((facing_up - cos_face) / (1 - cos_face),
                    (max_height - sensors.pelvis_pos[2]) / 0.1,
                    (max_speed - horizontal(sensors.com_vel)) / max_speed)


def kneeling(sensors) -> jnp.ndarray:
    """On hands and knees, slow: the kneel that kneel-to-crouch starts from (sensors in
    the heading frame, `heading_frame`)."""
    c = sensors.contacts
    pitch_ok = (sensors.up[0] > np.sin(np.deg2rad(45))) & (sensors.up[2] > np.cos(np.deg2rad(85)))
    h = sensors.pelvis_pos[2]
    return ((c.knee_l | c.knee_r) & (c.hand_l | c.hand_r) & pitch_ok & (h > 0.4) & (h < 0.7)
            & (jnp.linalg.norm(sensors.com_vel) < 0.1))


class ProneToKneel(PoseController):
    name = "prone-to-kneel"
    priority = 2.5  # below kneel-to-crouch, which takes the kneel it holds
    sustains = True  # holds the kneel until kneel-to-crouch bids

    @staticmethod
    def default_config():
        return default_config()

    def __init__(self, model, config=None):
        super().__init__(model, config)
        # Found by a random search over these angles (MuJoCo C, from several prone starts).
        hands = model.pose({"shoulder": 56, "elbow": 64, "ankle": 40})
        push = model.pose({"shoulder": 104, "elbow": 0, "waist": 39, "ankle": 40})
        knees = model.pose({"shoulder": 23, "elbow": 79, "waist": 48, "hip": -111, "knee": 96,
                            "ankle": 45})
        kneel = poses.kneel_pose(model)
        kp = model.per_joint(dict(poses.GROUND_KP, knee=250))
        kd = model.per_joint(dict(poses.GROUND_KD, knee=20))
        self.fsm = PoseFSM([hands, push, knees, kneel], kp, kd, [0.4, 0.6, 0.8, 10.0],
                           blend=[0.3, 0.5, 0.6, 0.3])

    def pre(self, sensors, state):
        c = self.config
        return lying_margin(sensors, True, c.max_face_angle_deg, c.max_height, c.max_speed)

    def post(self, sensors, state, memory=None):
        return kneeling(heading_frame(self.model, sensors))

    def expected(self, sensors, state, memory):
        return (sensors.facing[2] < 0.2) & (memory.elapsed < self.config.time_limit)

    def nominal_state(self, model=None):
        return poses.lying_state(model or self.model, face_down=True)
