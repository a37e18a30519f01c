"""`prone-to-kneel`: from lying face down, push up onto hands and knees.

Its paths through the poses, chosen when it takes over:
- hands ready (the shoulders flexed, or the elbows bent): hands come under the shoulders
  with bent elbows; the arms push the chest up; hips and knees flex to draw the knees
  under the pelvis; then the kneeling pose is held.
- the skeleton's arms overhead (mean shoulder flexion above `overhead_above_deg`), as a
  forward fall leaves it, where friction pins the hands to the floor when they are drawn
  in: the elbows bend first (face down and overhead, that lifts the hands), the hands come
  in beside the shoulders (as roll-over ends), then the hands path.
- straight arms along the body (`arms_down_below_deg`, `elbows_straight_below_deg`), as a
  limp fall leaves them, where the first path drives the hands into the floor and stalls:
  the hips pike up, which lifts the chest and frees the arms; the knees gather under the
  pelvis; the hands come under the shoulders; the arms push the chest up onto the knees;
  then the kneeling pose is held.

Pre-conditions: lying face down (pelvis facing within `max_face_angle_deg` of straight
  down), pelvis lower than `max_height`, nearly at rest (COM speed under `max_speed`).
Post-conditions (`kneeling`): a knee and a hand on the ground, head and torso off it,
  pelvis between 0.4 and 0.7 m, pelvis pitched forward between 45 and 85 degrees, COM
  higher than 0.36 m and slower than 0.1 m/s.
Expected performance: the pelvis does not roll onto its back (facing stays downward of
  horizontal) or onto a side (rolled less than `max_roll_deg`: the skeleton's pike path
  can topple sideways, and lie-flat then gets it flat at once instead of at the time
  limit), and the kneel is reached within `time_limit` seconds (`pike_time_limit` on the
  pike path; on the skeleton the overhead phases' time more).
Nominal state: lying prone at rest, hands near the shoulders (`poses.lying_state`).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from controllers import poses
from controllers.frontal import FrontalBalance, FrontalConfig
from controllers.fsm import PoseController, PoseFSM
from controllers.lie_flat import roll
from controllers.margins import horizontal, soft_min
from mjx_compose.sensors import heading_frame


@dataclass(frozen=True)
class ProneToKneelConfig:
    max_face_angle_deg: float = 35.0
    max_height: float = 0.35  # m, pelvis
    max_speed: float = 0.3
    max_roll_deg: float = 60.0
    time_limit: float = 4.0
    pike_time_limit: float = 5.5  # s: the pike path reaches the kneel in about 4.7
    # The pike path is for straight arms along the body (a limp fall: shoulders about -3,
    # elbows about 20 degrees); bent elbows (after `fall`: about 120) put the hands by the
    # shoulders already.
    arms_down_below_deg: float = 20.0  # mean shoulder flexion
    elbows_straight_below_deg: float = 60.0  # mean elbow flexion
    # The pike path's poses (degrees, in POSE_JOINTS order) and timings, found by a (1+1)
    # search (MuJoCo C, from 20 prone states left by limp falls; `tools/tune_pike_path.py`,
    # docs/tuning.md); the kneeling pose follows and is held.
    pike: tuple = (-74, 4, 27, 111, 66, 88)
    gather: tuple = (-95, 157, -26, 87, 7, 61)
    hands_under: tuple = (-71, 153, 36, 26, 95, 24)
    push_onto_knees: tuple = (-87, 165, -33, 86, 15, 5)
    pike_durations: tuple = (0.52, 0.87, 1.45, 1.08)  # s in each
    pike_blends: tuple = (0.1, 0.63, 0.11, 0.59, 0.4)  # s to blend into each, and the kneel
    # The skeleton's hands path from the push up to the kneel: thighs and arms spread, the
    # roll steering them (controllers/frontal.py; docs/tuning.md).
    frontal: FrontalConfig = FrontalConfig(hip_spread_deg=20.0, shoulder_spread_deg=15.0)
    # The skeleton's overhead path: bend the elbows, bring the hands in (shoulder flexion,
    # elbow flexion, shoulder abduction in degrees; roll-over's last two poses), s in each.
    overhead_above_deg: float = 110.0
    overhead_arms: tuple = (poses.FACE_DOWN_BEND_ARMS, poses.FACE_DOWN_HANDS_IN_ARMS)
    overhead_thighs_apart_deg: float = poses.FACE_DOWN_THIGHS_APART_DEG
    overhead_durations: tuple = (0.6, 0.6)
    overhead_blends: tuple = (0.4, 0.6)


PIKE_POSES = ("pike", "gather", "hands_under", "push_onto_knees")
POSE_JOINTS = ("hip", "knee", "ankle", "shoulder", "elbow", "waist")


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


# m: the chest up (0.49 at `poses.kneel_state`; 0.32 in the pike path's early kneel, the
# chest low on bent arms). 0.42 cut off kneel-to-crouch's retries from lower kneels.
KNEEL_MIN_COM_HEIGHT = 0.36


def kneeling(sensors) -> jnp.ndarray:
    """On hands and knees with the head and chest up, slow: the kneel that kneel-to-crouch
    starts from (sensors in the heading frame, `heading_frame`). The pike path passes
    through kneels with the head down and then with the chest low on bent arms; from
    either kneel-to-crouch topples at once."""
    c = sensors.contacts
    pitch_ok = (sensors.up[0] > np.sin(np.deg2rad(45))) & (sensors.up[2] > np.cos(np.deg2rad(85)))
    h = sensors.pelvis_pos[2]
    return ((c.knee_l | c.knee_r) & (c.hand_l | c.hand_r) & ~c.head & ~c.torso & pitch_ok
            & (h > 0.4) & (h < 0.7) & (sensors.com_pos[2] > KNEEL_MIN_COM_HEIGHT)
            & (jnp.linalg.norm(sensors.com_vel) < 0.1))


class ProneToKneel(PoseController):
    name = "prone-to-kneel"
    priority = 2.5  # below kneel-to-crouch, which takes the kneel it holds
    sustains = True  # holds the kneel until kneel-to-crouch bids
    time_limit = 6.0  # s alone (sampled): the pike path needs longer than the sampler's 4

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
        c = self.config
        pike_path = [model.pose(dict(zip(POSE_JOINTS, getattr(c, n)))) for n in PIKE_POSES]
        kp = model.per_joint(dict(poses.GROUND_KP, knee=250))
        kd = model.per_joint(dict(poses.GROUND_KD, knee=20))
        # The planar robot has no shoulder abduction: its overhead phases are never entered.
        overhead = ([np.zeros(model.nu)] * 2 if model.planar else
                    [poses.face_down_pose(model, arms, c.overhead_thighs_apart_deg)
                     for arms in c.overhead_arms])
        # The hands path's push, knees and kneel are spread and steered (not yet the pike's).
        self.frontal = FrontalBalance(model, c.frontal, spread_phases=(3, 4, 5),
                                      steered_phases=(3, 4, 5))
        path = self.frontal.spread([*overhead, hands, push, knees, kneel, *pike_path, kneel])
        self.fsm = PoseFSM(path, kp, kd,
                           [*c.overhead_durations, 0.4, 0.6, 0.8, np.inf, *c.pike_durations,
                            10.0],
                           blend=[*c.overhead_blends, 0.3, 0.5, 0.6, 0.3, *c.pike_blends])
        self.hands_phase, self.pike_phase = 2, 6  # the first poses of those paths
        self._overhead_above = np.inf if model.planar else c.overhead_above_deg
        self._hands_time_limit = c.time_limit + (0.0 if model.planar
                                                 else sum(c.overhead_durations))
        self._shoulders = np.asarray(model.flexion_indices("shoulder"))
        self._elbows = np.asarray(model.flexion_indices("elbow"))

    def init_memory(self, joint_angles=None):
        if joint_angles is None:
            joint_angles = jnp.zeros(self.model.nu, jnp.float32)
        angles = jnp.rad2deg(jnp.asarray(joint_angles))
        shoulders = jnp.mean(angles[self._shoulders])
        arms_down = ((shoulders < self.config.arms_down_below_deg)
                     & (jnp.mean(angles[self._elbows]) < self.config.elbows_straight_below_deg))
        first = jnp.where(arms_down, self.pike_phase,
                          jnp.where(shoulders > self._overhead_above, 0, self.hands_phase))
        return self.fsm.init_memory(joint_angles, first)

    def adjust(self, command, sensors, state, memory):
        return self.frontal.adjust(command, sensors, memory.phase)

    def pre(self, sensors, state):
        c = self.config
        return lying_margin(sensors, True, c.max_face_angle_deg, c.max_height, c.max_speed)

    def post(self, sensors, state, memory=None):
        return kneeling(heading_frame(self.model, sensors))

    def expected(self, sensors, state, memory):
        c = self.config
        limit = jnp.where(memory.phase >= self.pike_phase, c.pike_time_limit,
                          self._hands_time_limit)
        upright_roll = jnp.abs(roll(sensors)) < np.sin(np.deg2rad(c.max_roll_deg))
        return (sensors.facing[2] < 0.2) & upright_roll & (memory.elapsed < limit)

    def nominal_state(self, model=None):
        return poses.lying_state(model or self.model, face_down=True)
