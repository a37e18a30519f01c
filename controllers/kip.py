"""`kip`: from lying face up, on command, the kip: the body rolls back onto its shoulders,
kicks up into the air and turns over forward to land on its feet under the centre of mass
(the skeleton's; the paper's Fig. 9).

The knees and hips fold the legs over the face and the hands come to beside the head, so
the figure rolls back onto its upper back (the tuck); once the pelvis has rolled back past
`kick_up_z` the hips and back extend at once, the legs whipping up while the arms push off
the floor (the kick), which throws the body up over its head and turns it forward; once it
is off the ground with the pelvis above `fold_height`, the legs fold in under it (the
fold) and the squat crouch-to-stand rises from (`poses.held_squat_pose`) is taken to land
in and held. The poses are sagittal (both sides alike), played in the figure's heading
frame, each phase with its own gains (the kick's and the fold's stiffer: the torques
saturate). (Their angles, timings and gains were found by a (1+1) search in MuJoCo C from
lying starts, `tools/tune_kip.py`, docs/tuning.md.)

Pre-conditions: lying face up (pelvis facing within `max_face_angle_deg` of straight up),
  pelvis lower than `max_height`, nearly at rest (COM speed under `max_speed`).
Post-conditions: crouched on flat feet as crouch-to-stand starts (both feet down, the COM
  inside their support, pelvis between 0.3 and 0.85 m, within 60 degrees of upright,
  COM slower than 0.5 m/s): crouch-to-stand's pre-conditions.
Expected performance: the figure leaves the ground (no part touching for `min_flight` s)
  before the squat is taken; after that flight only the feet and hands touch down (it
  landed on its feet, not on its seat or back); the pelvis is not rolled onto a side (less
  than `max_roll_deg`); the crouch comes within `time_limit` s.
Nominal state: lying face up at rest, arms by the sides (`poses.lying_state`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from controllers import poses
from controllers.crouch_to_stand import CrouchToStand
from controllers.fsm import FSMMemory, PoseController, PoseFSM
from controllers.lie_flat import roll
from controllers.prone_to_kneel import lying_margin
from controllers.supine_to_crouch import KD, KP


@dataclass(frozen=True)
class KipConfig:
    max_face_angle_deg: float = 20.0  # flat on the back (lie-flat lays a rolled figure so)
    max_height: float = 0.35  # m, pelvis
    max_speed: float = 0.3  # m/s, COM
    max_roll_deg: float = 60.0
    min_flight: float = 0.1  # s off the ground: it flew (the kick may hop off for less)
    time_limit: float = 4.0  # s
    # The poses (degrees, in POSE_JOINTS order), how long each lasts at most, the seconds
    # to blend into each (and into the squat), and each one's gains as multiples of KP
    # (KD by the square root).
    tuck: tuple = (-160.0, 105.9, -0.2, 160.0, 101.2, 67.7, 54.4)
    kick: tuple = (40.0, 0.0, 11.9, 154.2, 6.6, -40.0, -33.0)
    fold: tuple = (-146.6, 160.0, -30.2, 58.8, 1.9, 85.0, 12.0)
    durations: tuple = (1.071, 0.593, 0.157)  # s
    blends: tuple = (0.425, 0.14, 0.142, 0.3)  # s
    gains: tuple = (1.52, 1.77, 1.51, 1.0)
    # The kick starts once the pelvis's up axis points this far down (rolled back onto
    # the shoulders), the fold once off the ground with the pelvis this high (m).
    kick_up_z: float = -0.87
    fold_height: float = 0.9


POSES = ("tuck", "kick", "fold")
POSE_JOINTS = ("hip", "knee", "ankle", "shoulder", "elbow", "waist", "neck")
TUCK, KICK, FOLD, SQUAT = range(4)


class KipMemory(NamedTuple):
    pose: FSMMemory
    airborne: jax.Array  # s with no part touching the ground, now
    flew: jax.Array  # bool: off the ground `min_flight` s since the kick began


def default_config() -> KipConfig:
    return KipConfig()


def touching(sensors) -> jax.Array:
    """Whether any body part touches the ground."""
    return jnp.any(jnp.stack(list(sensors.contacts)))


class Kip(PoseController):
    name = "kip"
    priority = 2.6  # as roll-over's, which bids on the same lying states unasked
    voluntary = True

    @staticmethod
    def default_config():
        return default_config()

    def __init__(self, model, config=None):
        super().__init__(model, config)
        c = self.config
        choreography = [model.pose(dict(zip(POSE_JOINTS, getattr(c, n)))) for n in POSES]
        gains = np.asarray(c.gains, np.float32)[:, None]
        rolled_back = lambda s, _state: s.up[2] < c.kick_up_z  # noqa: E731
        high_in_the_air = lambda s, _state: (~touching(s)  # noqa: E731
                                             & (s.pelvis_pos[2] > c.fold_height))
        self.fsm = PoseFSM([*choreography, poses.held_squat_pose(model)],
                           gains * model.per_joint(KP), np.sqrt(gains) * model.per_joint(KD),
                           [*c.durations, np.inf], blend=list(c.blends),
                           advance_when=[rolled_back, high_in_the_air, None, None])
        self._crouched = CrouchToStand(model).pre

    def init_memory(self, joint_angles=None):
        return KipMemory(super().init_memory(joint_angles), jnp.zeros((), jnp.float32),
                         jnp.zeros((), bool))

    def act(self, sensors, state, memory: KipMemory, t):
        command, pose = super().act(sensors, state, memory.pose, t)
        airborne = jnp.where(touching(sensors), 0.0, memory.airborne + self.model.dt)
        flew = memory.flew | ((pose.phase >= KICK) & (airborne >= self.config.min_flight))
        return command, KipMemory(pose, airborne, flew)

    def pre(self, sensors, state):
        c = self.config
        return lying_margin(sensors, False, c.max_face_angle_deg, c.max_height, c.max_speed)

    def post(self, sensors, state, memory=None):
        return self._crouched(sensors, state) > 0

    def expected(self, sensors, state, memory: KipMemory):
        c, contacts = self.config, sensors.contacts
        on_hands_and_feet = ~(contacts.knee_l | contacts.knee_r | contacts.head
                              | contacts.pelvis | contacts.torso | contacts.thigh_l
                              | contacts.thigh_r)
        landed_on_feet = ~memory.flew | on_hands_and_feet
        took_off = memory.flew | (memory.pose.phase < SQUAT)
        upright_roll = jnp.abs(roll(sensors)) < np.sin(np.deg2rad(c.max_roll_deg))
        return landed_on_feet & took_off & upright_roll & (memory.pose.elapsed < c.time_limit)

    def nominal_state(self, model=None):
        return poses.lying_state(model or self.model, face_down=False)
