"""`kneel-to-crouch`: from hands and knees, sit back over the feet and rise into a squat.

Phases: the toes tuck under; the hips and knees flex fully so the pelvis sits back over
the heels while the arms push; the knees lift and the ankles dorsiflex onto flat feet;
then the squat of `poses.crouch_pose` is held. Once the feet are flat (the last two
phases) the ankles keep the centre of mass over them (crouch-to-stand's feedback), so the
squat settles instead of sitting back. (The angles and timings, in the config, were found
by a random search through this controller, run by the supervisor, from the kneeling
states that prone-to-kneel and supine-to-kneel end in after push-recovery falls:
`tools/tune_getup.py`, docs/tuning.md.)

Pre-conditions: kneeling (`prone_to_kneel.kneeling`: a knee and a hand down, head and
  torso up, pelvis 0.4-0.7 m high and pitched 45-85 degrees forward, COM above 0.36 m,
  nearly at rest).
Post-conditions (`squatting`): both feet down, COM inside their support by 1 cm, no
  knee, pelvis or torso on the ground (hands may touch), pelvis between `min_squat_height`
  and 0.8 m, COM slower than `settled_speed` (a squat crouch-to-stand can rise from: one
  lower or still moving back made it hop off its feet).
Expected performance: the head and torso stay off the ground, the figure does not roll
  onto its back, it is not back on hands and knees (`kneeling`) once the squat phase has
  begun (the sit-back failed: a new bid starts it over at once), and the squat comes
  within `time_limit` seconds.
Nominal state: `poses.kneel_state`, on hands and knees at rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from controllers import poses
from controllers.frontal import FrontalBalance, FrontalConfig
from controllers.fsm import PoseController, PoseFSM
from controllers.margins import ankle_com_offset, both_feet_down, sign_margin
from controllers.prone_to_kneel import kneeling
from mjx_compose import fused
from mjx_compose.sensors import heading_frame


@dataclass(frozen=True)
class KneelToCrouchConfig:
    time_limit: float = 3.5
    # m, pelvis. A kneel that settles into a deeper squat with the hands down (0.36 m)
    # is one crouch-to-stand rises from; at 0.38 it timed out as a failure.
    min_squat_height: float = 0.34
    settled_speed: float = 0.2  # m/s
    ankle_com_gain: float = 1.5  # rad per m of COM offset from the feet
    ankle_velocity_gain: float = 0.3
    com_ahead: float = 0.03  # m
    # The poses (degrees, in POSE_JOINTS order) and timings the search found; the squat
    # of `poses.crouch_pose` follows and is held.
    tuck: tuple = (-91.9, 69.4, 30.2, 48.0, 6.1, 31.5)
    sit_back: tuple = (-163.8, 152.5, -45.0, 106.8, 17.4, -4.5)
    squat: tuple = (-135.5, 165.0, -30.3, 22.0, 51.2, -22.6)
    durations: tuple = (0.321, 0.623, 0.409)  # s in tuck, sit_back, squat
    blends: tuple = (0.266, 0.321, 0.463, 0.375)  # s to blend into each pose
    # The skeleton plays the search's previous result (tuck, sit_back, squat, durations,
    # blends): the search ran on the planar robot, and the skeleton's get-up was
    # measured on this one.
    skeleton_path: tuple = ((-91.9, 73.5, 28.6, 58.2, 6.1, 31.5),
                            (-161.1, 151.4, -43.5, 106.8, 12.7, -4.5),
                            (-135.5, 162.0, -37.3, 22.0, 50.1, -22.6),
                            (0.333, 0.58, 0.409), (0.266, 0.34, 0.51, 0.38))
    # The skeleton: the thighs stay spread in the tuck and the sit-back, and the roll
    # steers thighs and arms until the squat is held (controllers/frontal.py).
    frontal: FrontalConfig = FrontalConfig(hip_gain_deg=120.0)


POSE_JOINTS = ("hip", "knee", "ankle", "shoulder", "elbow", "waist")


def default_config() -> KneelToCrouchConfig:
    return KneelToCrouchConfig()


def squatting(sensors, min_height: float = 0.38, max_speed: float = 0.2) -> jnp.ndarray:
    c = sensors.contacts
    h = sensors.pelvis_pos[2]
    off_ground = ~(c.knee_l | c.knee_r | c.pelvis | c.torso)
    return (both_feet_down(sensors) & (sensors.com_margin > 0.01) & off_ground
            & (h > min_height) & (h < 0.8) & (jnp.linalg.norm(sensors.com_vel[:2]) < max_speed))


class KneelToCrouch(PoseController):
    name = "kneel-to-crouch"
    priority = 3.0
    sustains = True  # holds the squat until crouch-to-stand bids
    # The squat is where crouch-to-stand takes over, not a pose to rest in: held alone it
    # sits back within about 0.1 s (from the chain's hand-over states, 92% of starts hold
    # it 0.05 s, 2% hold it 0.25 s).
    settle_seconds = 0.05

    @staticmethod
    def default_config():
        return default_config()

    def __init__(self, model, config=None):
        super().__init__(model, config)
        c = self.config
        *angles, durations, blends = (
            (c.tuck, c.sit_back, c.squat, c.durations, c.blends) if model.planar
            else c.skeleton_path)
        tuck, sit_back, squat = (model.pose(dict(zip(POSE_JOINTS, p))) for p in angles)
        kp = model.per_joint(dict(poses.GROUND_KP, ankle=150))
        kd = model.per_joint(dict(poses.GROUND_KD, ankle=12))
        self.frontal = FrontalBalance(model, c.frontal, spread_phases=(0, 1),
                                      steered_phases=(0, 1, 2, 3))
        path = self.frontal.spread([tuck, sit_back, squat, poses.crouch_pose(model)])
        self.fsm = PoseFSM(path, kp, kd, [*durations, 10.0], blend=list(blends))
        self._ankles = np.array(model.flexion_indices("ankle"))

    def pre(self, sensors, state):
        return sign_margin(kneeling(heading_frame(self.model, sensors)))

    def post(self, sensors, state, memory=None):
        return squatting(sensors, self.config.min_squat_height, self.config.settled_speed)

    def adjust(self, command, sensors, state, memory):
        c = self.config
        offset = ankle_com_offset(sensors, c.ankle_com_gain, c.ankle_velocity_gain, c.com_ahead)
        feet_flat = memory.phase >= 2
        command = command._replace(target=jnp.where(
            feet_flat, fused.add_at(command.target, self._ankles, offset), command.target))
        return self.frontal.adjust(command, sensors, memory.phase)

    def expected(self, sensors, state, memory):
        c = sensors.contacts
        # Back on hands and knees once the squat is under way: the sit-back failed, and
        # starting over (a new bid) beats waiting out the time limit.
        knelt_again = (memory.phase >= 3) & kneeling(heading_frame(self.model, sensors))
        return (~c.head & ~c.torso & (sensors.facing[2] < 0.5) & ~knelt_again
                & (memory.elapsed < self.config.time_limit))

    def nominal_state(self, model=None):
        return poses.kneel_state(model or self.model)
