"""`kip`: from lying face up, on command, the kip: an airborne rotation from the back that
plants the feet under the centre of mass (the skeleton's; the paper's Fig. 9).

The knees come to the chest and the hands to beside the head as the body rolls back onto
its shoulders (the tuck); the hips and the back extend at once, the legs whipping up and
forward while the arms push off the floor, so that the body leaves the ground rotating
forward (the kick); the legs fold under it to land (the land); then the squat
crouch-to-stand rises from (`poses.held_squat_pose`) is taken and held. The poses are
sagittal (both sides alike). (Their angles and timings were found by a (1+1) search in
MuJoCo C from lying starts, `tools/tune_supine_rise.py --controller kip`, docs/tuning.md.)

Pre-conditions: lying face up (pelvis facing within `max_face_angle_deg` of straight up),
  pelvis lower than `max_height`, nearly at rest (COM speed under `max_speed`).
Post-conditions: crouched on flat feet as crouch-to-stand starts (its pre-conditions).
Expected performance: after its first `start_window` s it is not flat on its back at rest
  again (the kip fell back), the pelvis is not rolled onto a side (less than
  `max_roll_deg`), and the crouch comes within `time_limit` s.
Nominal state: lying face up at rest, arms by the sides (`poses.lying_state`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers import poses
from controllers.crouch_to_stand import CrouchToStand
from controllers.fsm import PoseController, PoseFSM
from controllers.supine_to_crouch import KD, KP, SupineToCrouch


@dataclass(frozen=True)
class KipConfig:
    max_face_angle_deg: float = 50.0
    max_height: float = 0.35  # m, pelvis
    max_speed: float = 0.3  # m/s, COM
    max_roll_deg: float = 60.0
    start_window: float = 0.5  # s
    fell_back_height: float = 0.17  # m, pelvis (0.12 lying flat)
    time_limit: float = 4.0  # s
    # The poses (degrees, in POSE_JOINTS order) and timings; the held squat follows.
    tuck: tuple = (-150.0, 150.0, 0.0, 160.0, 110.0, 60.0, 40.0)
    kick: tuple = (0.0, 20.0, 20.0, 100.0, 0.0, -30.0, -30.0)
    land: tuple = (-130.0, 150.0, -40.0, 90.0, 0.0, 50.0, 20.0)
    durations: tuple = (0.5, 0.25, 0.4)  # s in the tuck, kick and land
    blends: tuple = (0.3, 0.1, 0.15, 0.3)  # s to blend into each, and into the squat


POSES = ("tuck", "kick", "land")
POSE_JOINTS = ("hip", "knee", "ankle", "shoulder", "elbow", "waist", "neck")


def default_config() -> KipConfig:
    return KipConfig()


class Kip(SupineToCrouch):
    """supine-to-crouch's conditions; its own poses, and only on command."""

    name = "kip"
    priority = 2.6
    voluntary = True

    @staticmethod
    def default_config():
        return default_config()

    def __init__(self, model, config=None):
        PoseController.__init__(self, model, config)
        c = self.config
        choreography = [model.pose(dict(zip(POSE_JOINTS, getattr(c, n)))) for n in POSES]
        self.fsm = PoseFSM([*choreography, poses.held_squat_pose(model)],
                           model.per_joint(KP), model.per_joint(KD),
                           [*c.durations, np.inf], blend=list(c.blends))
        self._crouched = CrouchToStand(model).pre
