"""`supine-to-kneel`: from lying face up, roll backward over the shoulders onto the knees.

A planar figure cannot roll onto its front sideways, so it rolls back: hips and knees tuck
and the trunk curls (the body rocks onto its shoulders), the legs swing over the head
while the arms press the floor beside it, the hips extend to bring the knees down behind
the head, and the kneeling pose is taken on hands and knees. (The angles were found by a
random search in MuJoCo C from the lying state, then clipped to the joint ranges; they
are in the config. The landing blend, 0.25 s, came from `tools/tune_getup.py scan` over
the states in which this controller took over after push-recovery falls: with 0.42 s some
first rolls stalled upright on the shoulders and fell back; 0.2-0.3 s all rolled over.)

Pre-conditions: lying face up (pelvis facing within `max_face_angle_deg` of straight up),
  pelvis lower than `max_height`, nearly at rest (COM speed under `max_speed`).
Post-conditions: kneeling (`prone_to_kneel.kneeling`).
Expected performance: once the kneeling pose is being taken (the last phase), it is not
  flat on its back at rest again (pelvis facing up, lower than `fell_back_height`, COM
  slower than 0.1 m/s: the roll fell back, and a new bid starting it over at once beats
  waiting out the time limit), and the kneel comes within `time_limit` seconds.
Nominal state: lying face up at rest, arms by the sides (`poses.lying_state`).
"""

from __future__ import annotations

from dataclasses import dataclass


from controllers import poses
from controllers.prone_to_kneel import kneeling, lying_margin
from controllers.fsm import PoseController, PoseFSM
from mjx_compose.sensors import heading_frame


@dataclass(frozen=True)
class SupineToKneelConfig:
    max_face_angle_deg: float = 50.0
    max_height: float = 0.35  # m, pelvis
    max_speed: float = 0.3
    time_limit: float = 4.0
    fell_back_height: float = 0.17  # m, pelvis (0.12 lying flat; 0.24 curled on the shoulders)
    # The poses (degrees, in POSE_JOINTS order) and timings; the kneeling pose of
    # `poses.kneel_pose` follows and is held.
    tuck: tuple = (-138.0, 161.0, 40.0, 86.0, 30.0, 86.0, -14.0)
    over: tuple = (-165.0, 80.0, 40.0, 70.0, 120.0, 6.0, -6.0)
    push: tuple = (45.0, 140.0, 40.0, 111.0, 0.0, -45.0, -50.0)
    land: tuple = (-87.0, 156.0, 40.0, 59.0, 5.0, -45.0, -39.0)
    durations: tuple = (0.4, 0.4, 0.4, 0.6)  # s in tuck, over, push, land
    blends: tuple = (0.28, 0.28, 0.28, 0.25, 0.3)  # s to blend into each pose


POSE_JOINTS = ("hip", "knee", "ankle", "shoulder", "elbow", "waist", "neck")


def default_config() -> SupineToKneelConfig:
    return SupineToKneelConfig()


class SupineToKneel(PoseController):
    name = "supine-to-kneel"
    priority = 2.5  # below kneel-to-crouch, which takes the kneel it holds
    sustains = True  # holds the kneel until kneel-to-crouch bids

    @staticmethod
    def default_config():
        return default_config()

    def __init__(self, model, config=None):
        super().__init__(model, config)
        c = self.config
        choreography = [model.pose(dict(zip(POSE_JOINTS, p)))
                        for p in (c.tuck, c.over, c.push, c.land)]
        kp = model.per_joint(poses.GROUND_KP)
        kd = model.per_joint(poses.GROUND_KD)
        self.fsm = PoseFSM([*choreography, poses.kneel_pose(model)], kp, kd,
                           [*c.durations, 10.0], blend=list(c.blends))

    def pre(self, sensors, state):
        c = self.config
        return lying_margin(sensors, False, c.max_face_angle_deg, c.max_height, c.max_speed)

    def post(self, sensors, state, memory=None):
        return kneeling(heading_frame(self.model, sensors))

    def expected(self, sensors, state, memory):
        c = self.config
        flat_on_back = lying_margin(sensors, False, c.max_face_angle_deg, c.fell_back_height, 0.1)
        fell_back = (memory.phase == self.fsm.n - 1) & (flat_on_back > 0)
        return ~fell_back & (memory.elapsed < self.config.time_limit)

    def nominal_state(self, model=None):
        return poses.lying_state(model or self.model, face_down=False)
