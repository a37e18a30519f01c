"""`supine-to-kneel`: from lying face up, roll backward over the shoulders onto the knees.

A planar figure cannot roll onto its front sideways, so it rolls back: hips and knees tuck
and the trunk curls (the body rocks onto its shoulders), the legs swing over the head
while the arms press the floor beside it, the hips extend to bring the knees down behind
the head, and the kneeling pose is taken on hands and knees. (The angles were found by a
random search in MuJoCo C from the lying state, then clipped to the joint ranges.)

Pre-conditions: lying face up (pelvis facing within `max_face_angle_deg` of straight up),
  pelvis lower than `max_height`, nearly at rest (COM speed under `max_speed`).
Post-conditions: kneeling (`prone_to_kneel.kneeling`).
Expected performance: the kneel comes within `time_limit` seconds.
Nominal state: lying face up at rest, arms by the sides (`poses.lying_state`).
"""

from __future__ import annotations

from dataclasses import dataclass


from controllers import poses
from controllers.prone_to_kneel import kneeling, lying_margin
from mjx_compose.controller import PoseController, PoseFSM


@dataclass(frozen=True)
class SupineToKneelConfig:
    max_face_angle_deg: float = 50.0
    max_height: float = 0.35  # m, pelvis
    max_speed: float = 0.3
    time_limit: float = 4.0


def default_config() -> SupineToKneelConfig:
    return SupineToKneelConfig()


class SupineToKneel(PoseController):
    name = "supine-to-kneel"
    priority = 3.0

    @staticmethod
    def default_config():
        return default_config()

    def __init__(self, model, config=None):
        super().__init__(model, config)
        tuck = model.pose({"shoulder": 86, "elbow": 30, "waist": 86, "hip": -138, "knee": 161,
                           "neck": -14, "ankle": 40})
        over = model.pose({"shoulder": 70, "elbow": 120, "waist": 6, "hip": -165, "knee": 80,
                           "neck": -6, "ankle": 40})
        push = model.pose({"shoulder": 111, "elbow": 0, "waist": -45, "hip": 45, "knee": 140,
                           "neck": -50, "ankle": 40})
        land = model.pose({"shoulder": 59, "elbow": 5, "waist": -45, "hip": -87, "knee": 156,
                           "neck": -39, "ankle": 40})
        kp = model.per_joint(poses.GROUND_KP)
        kd = model.per_joint(poses.GROUND_KD)
        durations = [0.4, 0.4, 0.4, 0.6, 10.0]
        self.fsm = PoseFSM([tuck, over, push, land, poses.kneel_pose(model)], kp, kd, durations,
                           blend=[0.28, 0.28, 0.28, 0.42, 0.3])

    def pre(self, sensors, state):
        c = self.config
        return lying_margin(sensors, False, c.max_face_angle_deg, c.max_height, c.max_speed)

    def post(self, sensors, state):
        return kneeling(sensors)

    def expected(self, sensors, state, memory):
        return memory.elapsed < self.config.time_limit

    def nominal_state(self, model=None):
        return poses.lying_state(model or self.model, face_down=False)
