"""`kneel-to-crouch`: from hands and knees, sit back over the feet and rise into a squat.

Phases: the toes tuck under; the hips and knees flex fully so the pelvis sits back over
the heels while the arms push; the knees lift and the ankles dorsiflex onto flat feet;
then the squat of `poses.crouch_pose` is held. (The angles were found by a random search
in MuJoCo C from two kneeling states, `poses.kneel_state` and where prone-to-kneel ends.)

Pre-conditions: kneeling (`prone_to_kneel.kneeling`: a knee and a hand down, pelvis
  0.4-0.7 m high and pitched 45-85 degrees forward, nearly at rest).
Post-conditions (`squatting`): both feet down, COM inside their support by 1 cm, no
  knee, pelvis or torso on the ground (hands may touch), pelvis between 0.3 and 0.8 m,
  COM slower than 0.3 m/s.
Expected performance: the head and torso stay off the ground, the figure does not roll
  onto its back, and the squat comes within `time_limit` seconds.
Nominal state: `poses.kneel_state`, on hands and knees at rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp

from controllers import poses
from controllers.prone_to_kneel import kneeling
from mjx_compose.controller import PoseController, PoseFSM, both_feet_down, sign_margin


@dataclass(frozen=True)
class KneelToCrouchConfig:
    time_limit: float = 3.5


def default_config() -> KneelToCrouchConfig:
    return KneelToCrouchConfig()


def squatting(sensors) -> jnp.ndarray:
    c = sensors.contacts
    h = sensors.pelvis_pos[2]
    off_ground = ~(c.knee_l | c.knee_r | c.pelvis | c.torso)
    return (both_feet_down(sensors) & (sensors.com_margin > 0.01) & off_ground & (h > 0.3)
            & (h < 0.8) & (jnp.linalg.norm(sensors.com_vel[:2]) < 0.3))


class KneelToCrouch(PoseController):
    name = "kneel-to-crouch"
    priority = 3.0

    @staticmethod
    def default_config():
        return default_config()

    def __init__(self, model, config=None):
        super().__init__(model, config)
        tuck = model.pose({"hip": -95, "knee": 56, "ankle": 33, "shoulder": 57, "elbow": 1,
                           "waist": 3})
        sit_back = model.pose({"hip": -165, "knee": 153, "ankle": -44, "shoulder": 104,
                               "elbow": 29, "waist": -14})
        squat = model.pose({"hip": -151, "knee": 156, "ankle": -45, "shoulder": 16, "elbow": 48,
                            "waist": -5})
        kp = model.per_joint(dict(poses.GROUND_KP, ankle=150))
        kd = model.per_joint(dict(poses.GROUND_KD, ankle=12))
        self.fsm = PoseFSM([tuck, sit_back, squat, poses.crouch_pose(model)], kp, kd,
                           [0.3, 0.6, 0.5, 10.0], blend=[0.25, 0.5, 0.4, 0.4])

    def pre(self, sensors, state):
        return sign_margin(kneeling(sensors))

    def post(self, sensors, state):
        return squatting(sensors)

    def expected(self, sensors, state, memory):
        c = sensors.contacts
        return ~c.head & ~c.torso & (sensors.facing[2] < 0.5) & (memory.elapsed
                                                                  < self.config.time_limit)

    def nominal_state(self, model=None):
        return poses.kneel_state(model or self.model)
