"""`supine-to-crouch`: from lying face up, sit up and come onto the feet in a squat, without
rolling over (the skeleton's; the paper's Fig. 8).

The trunk curls up while the hips and knees tuck the feet in toward the pelvis and the
arms swing forward (the curl); the trunk leans on over the thighs (the sit); the arms
reach on and the hips close so the weight rocks forward over the feet (the rock); then
the squat crouch-to-stand rises from (`poses.held_squat_pose`) is taken and held. The
poses are sagittal (both sides alike) and played in the figure's heading frame; the
pelvis's roll steers the thighs and arms sideways all along (`FrontalBalance`), which
keeps a figure that starts turning onto its side sitting square. (Their
angles and timings were found by a (1+1) search in MuJoCo C from lying starts,
`tools/tune_supine_rise.py`, docs/tuning.md.)

Pre-conditions: lying face up (pelvis facing within `max_face_angle_deg` of straight up),
  pelvis lower than `max_height`, nearly at rest (COM speed under `max_speed`).
Post-conditions: crouched on flat feet as crouch-to-stand starts (both feet down, the COM
  inside their support, pelvis between 0.3 and 0.85 m, within 60 degrees of upright,
  COM slower than 0.5 m/s): crouch-to-stand's pre-conditions.
Expected performance: once the squat is being taken (the last phase) it is not flat on
  its back at rest again (the rise fell back; earlier, sitting up, the pelvis still lies
  face up and slows for a moment), the pelvis is not rolled onto a side (less than
  `max_roll_deg`), and the crouch comes within `time_limit` s.
Nominal state: lying face up at rest, arms by the sides (`poses.lying_state`).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from controllers import poses
from controllers.crouch_to_stand import CrouchToStand
from controllers.frontal import FrontalBalance, FrontalConfig
from controllers.fsm import PoseController, PoseFSM
from controllers.lie_flat import roll
from controllers.prone_to_kneel import lying_margin


@dataclass(frozen=True)
class SupineToCrouchConfig:
    max_face_angle_deg: float = 50.0
    max_height: float = 0.35  # m, pelvis
    max_speed: float = 0.3  # m/s, COM
    max_roll_deg: float = 60.0
    fell_back_height: float = 0.17  # m, pelvis (0.12 lying flat)
    time_limit: float = 4.0  # s
    # The poses (degrees, in POSE_JOINTS order) and timings; the held squat follows.
    curl: tuple = (-20.0, 100.0, 0.0, 90.0, 0.0, 85.0, 40.0)
    sit: tuple = (-150.0, 160.0, -40.0, 120.0, 0.0, 80.0, 20.0)
    rock: tuple = (-160.0, 160.0, -45.0, 160.0, 0.0, 85.0, 40.0)
    durations: tuple = (0.5, 0.4, 0.6)  # s in the curl, sit and rock
    blends: tuple = (0.2, 0.2, 0.2, 0.4)  # s to blend into each, and into the squat
    # The pelvis's roll steers the thighs and arms in every phase (controllers/frontal.py;
    # degrees per unit sine of the roll, the other way from the kneel's: docs/tuning.md).
    frontal: FrontalConfig = FrontalConfig(hip_spread_deg=0.0, hip_gain_deg=-80.0,
                                           shoulder_gain_deg=-150.0)


POSES = ("curl", "sit", "rock")
POSE_JOINTS = ("hip", "knee", "ankle", "shoulder", "elbow", "waist", "neck")
# The ground gains, the ankles stiffer to hold the squat on flat feet (kneel-to-crouch's).
KP = dict(poses.GROUND_KP, ankle=150, knee=600, hip=500, waist=500)
KD = dict(poses.GROUND_KD, ankle=12)


def default_config() -> SupineToCrouchConfig:
    return SupineToCrouchConfig()


class SupineToCrouch(PoseController):
    name = "supine-to-crouch"
    priority = 2.6  # as roll-over, which it stands in for

    @staticmethod
    def default_config():
        return default_config()

    def __init__(self, model, config=None):
        super().__init__(model, config)
        c = self.config
        choreography = [model.pose(dict(zip(POSE_JOINTS, getattr(c, n)))) for n in POSES]
        self.frontal = FrontalBalance(model, c.frontal, spread_phases=(),
                                      steered_phases=range(len(POSES) + 1))
        self.fsm = PoseFSM([*choreography, poses.held_squat_pose(model)],
                           model.per_joint(KP), model.per_joint(KD),
                           [*c.durations, np.inf], blend=list(c.blends))
        self._crouched = CrouchToStand(model).pre

    def adjust(self, command, sensors, state, memory):
        return self.frontal.adjust(command, sensors, memory.phase)

    def pre(self, sensors, state):
        c = self.config
        return lying_margin(sensors, False, c.max_face_angle_deg, c.max_height, c.max_speed)

    def post(self, sensors, state, memory=None):
        return self._crouched(sensors, state) > 0

    def expected(self, sensors, state, memory):
        c = self.config
        flat_on_back = lying_margin(sensors, False, c.max_face_angle_deg, c.fell_back_height, 0.1)
        fell_back = (memory.phase == self.fsm.n - 1) & (flat_on_back > 0)
        upright_roll = jnp.abs(roll(sensors)) < np.sin(np.deg2rad(c.max_roll_deg))
        return ~fell_back & upright_roll & (memory.elapsed < c.time_limit)

    def nominal_state(self, model=None):
        return poses.lying_state(model or self.model, face_down=False)
