"""Poses and gains shared by the controllers, written once for both figures."""

from __future__ import annotations

import numpy as np

from mjx_compose.model import Model
from mjx_compose.physics import standing_qpos

EQUILIBRIUM_LEAN = 0.06  # rad: the paper's balance equilibrium ankle angle

# Joint stiffness (N m / rad) and damping (N m s / rad) for a firm stance.
STAND_KP = {"waist": 500, "neck": 200, "head": 80, "shoulder": 60, "elbow": 40, "wrist": 20,
            "hip": 800, "knee": 800, "ankle": 600}
STAND_KD = {"waist": 40, "neck": 12, "head": 4, "shoulder": 5, "elbow": 3, "wrist": 1,
            "hip": 60, "knee": 60, "ankle": 40}
# Gains for getting up off the ground (the get-up searches ran with these, per-controller
# overrides noted where they differ). The skeleton's wrists carry its weight on the hands.
GROUND_KP = {"waist": 300, "neck": 100, "head": 40, "shoulder": 120, "elbow": 90, "wrist": 40,
             "hip": 300, "knee": 300, "ankle": 60}
GROUND_KD = {"waist": 30, "neck": 8, "head": 3, "shoulder": 10, "elbow": 8, "wrist": 3,
             "hip": 25, "knee": 25, "ankle": 5}


def standing_pose(model: Model) -> np.ndarray:
    """Straight legs, ankles dorsiflexed by the equilibrium lean, arms hanging."""
    return model.pose({"ankle": -np.rad2deg(EQUILIBRIUM_LEAN), "elbow": 10, "shoulder": 5})


def standing_state(model: Model) -> tuple[np.ndarray, np.ndarray]:
    """At rest in the standing pose, leaning forward by the equilibrium angle, feet flat."""
    qpos = standing_qpos(model, standing_pose(model), pitch=EQUILIBRIUM_LEAN)
    return qpos, np.zeros(model.mj_model.nv)


def scaled(gains: dict[str, float], factor: float, only=None) -> dict[str, float]:
    return {k: v * factor if only is None or k in only else v for k, v in gains.items()}


def crouch_pose(model: Model) -> np.ndarray:
    """Squatting on flat feet, trunk forward, arms reaching ahead for balance."""
    return model.pose({"hip": -115, "knee": 130, "ankle": -30, "waist": 25, "shoulder": 60,
                       "elbow": 20})


def flat_feet_qpos(model: Model, angles: np.ndarray, ankle_search_deg=(-45.0, 10.0)) -> np.ndarray:
    """Generalized positions with both feet flat on the floor and the COM over their centre:
    the ankle angle (both sides) is searched, the pelvis pitch keeps the feet level."""
    import mujoco

    mj, data = model.mj_model, mujoco.MjData(model.mj_model)
    ankles = model.flexion_indices("ankle")
    hip, knee = model.flexion_indices("hip")[0], model.flexion_indices("knee")[0]

    def place(ankle):
        a = np.array(angles, np.float64)
        a[ankles] = ankle
        qpos = standing_qpos(model, a, pitch=-(a[hip] + a[knee] + ankle))
        data.qpos[:] = qpos
        mujoco.mj_kinematics(mj, data)
        mujoco.mj_comPos(mj, data)
        feet = data.geom_xpos[model.support_geoms, 0].mean()
        return qpos, abs(data.subtree_com[model.pelvis_body, 0] - feet - 0.03)

    grid = np.deg2rad(np.arange(*ankle_search_deg, 0.25))
    best = min(grid, key=lambda a: place(a)[1])
    return place(best)[0]


def crouch_state(model: Model) -> tuple[np.ndarray, np.ndarray]:
    return flat_feet_qpos(model, crouch_pose(model)), np.zeros(model.mj_model.nv)


def held_squat_pose(model: Model) -> np.ndarray:
    """The squat kneel-to-crouch hands over to crouch-to-stand in: the median of the 129
    hand-overs in 300 push-recovery runs (seeds 0-99 of each band, manual pre-conditions),
    whose pelvis stood 0.38-0.39 m high and knees 142-145 degrees flexed. It is lower and
    more folded than `crouch_pose`, kneel-to-crouch's target, which its ground gains do not
    hold up under the body's weight."""
    return model.pose({"hip": -124.7, "knee": 143.9, "ankle": -43.25, "waist": 34.2,
                       "shoulder": 69.7, "elbow": 29.3, "neck": 9.6, "head": 15.4})


def held_squat_state(model: Model) -> tuple[np.ndarray, np.ndarray]:
    return flat_feet_qpos(model, held_squat_pose(model)), np.zeros(model.mj_model.nv)


def placed_qpos(model: Model, angles: np.ndarray, pitch: float, clearance: float = 0.002,
                roll: float = 0.0):
    """The figure pitched by `pitch` (rad; +pi/2 lies face down, -pi/2 face up), then (the
    skeleton) rolled by `roll` about its own long axis, with its lowest contact geom
    `clearance` m above the floor."""
    import mujoco

    mj, data = model.mj_model, mujoco.MjData(model.mj_model)
    qpos = mj.qpos0.copy()
    qpos[model.actuated_qpos] = angles
    if model.planar:
        qpos[2] = pitch
    else:  # about the y axis, the figure still facing +x
        mujoco.mju_mulQuat(qpos[3:7], [np.cos(pitch / 2), 0.0, np.sin(pitch / 2), 0.0],
                           [np.cos(roll / 2), 0.0, 0.0, np.sin(roll / 2)])
    height = 1 if model.planar else 2
    data.qpos[:] = qpos
    mujoco.mj_kinematics(mj, data)
    mujoco.mj_collision(mj, data)
    geoms = [mj.pair_geom2[i] if mj.pair_geom1[i] == 0 else mj.pair_geom1[i]
             for i in range(mj.npair)]
    lowest = min(_geom_bottom(mj, data, g) for g in geoms)
    qpos[height] += clearance - lowest
    return qpos


def _geom_bottom(mj, data, g) -> float:
    import mujoco

    radius = mj.geom_size[g, 0]
    if int(mj.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_CAPSULE):
        axis = data.geom_xmat[g].reshape(3, 3)[:, 2]
        half = mj.geom_size[g, 1]
        return data.geom_xpos[g, 2] - abs(axis[2]) * half - radius
    return data.geom_xpos[g, 2] - radius


def settled_state(model: Model, qpos: np.ndarray, angles: np.ndarray, kp: float = 150.0,
                  kd: float = 15.0, seconds: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    """Lets the figure come to rest from `qpos` (MuJoCo C) with PD servos holding `angles`:
    a physically consistent resting state (on the ground, at rest) to start controllers from."""
    import mujoco

    mj, data = model.mj_model, mujoco.MjData(model.mj_model)
    data.qpos[:] = qpos
    limit = model.torque_limit
    for _ in range(int(round(seconds / model.dt))):
        q, qd = data.qpos[model.actuated_qpos], data.qvel[model.actuated_dofs]
        data.ctrl[:] = np.clip(kp * (angles - q) - kd * qd, -limit, limit)
        mujoco.mj_step(mj, data)
    return data.qpos.copy(), np.zeros(mj.nv)


def prone_pose(model: Model) -> np.ndarray:
    """Face down, hands near the shoulders, legs straight."""
    return model.pose({"shoulder": 40, "elbow": 100, "ankle": 40})


def supine_pose(model: Model) -> np.ndarray:
    """Face up, arms by the sides, legs straight."""
    return model.pose({"shoulder": 10, "elbow": 10, "ankle": 30})


def kneel_pose(model: Model) -> np.ndarray:
    """On hands and knees: thighs and arms near vertical, insteps on the floor."""
    return model.pose({"hip": -80, "knee": 95, "ankle": 45, "shoulder": 75, "elbow": 20,
                       "neck": -20})


def lying_state(model: Model, face_down: bool) -> tuple[np.ndarray, np.ndarray]:
    angles = prone_pose(model) if face_down else supine_pose(model)
    qpos = placed_qpos(model, angles, np.pi / 2 if face_down else -np.pi / 2)
    return settled_state(model, qpos, angles)


def kneel_state(model: Model) -> tuple[np.ndarray, np.ndarray]:
    """On hands and knees at rest, the pelvis pitched about 70 degrees forward (placed at
    78 and settled), as prone-to-kneel leaves the figure."""
    angles = kneel_pose(model)
    return settled_state(model, placed_qpos(model, angles, np.deg2rad(78)), angles,
                         kp=400.0, kd=30.0)


# Face down, the arms' last two moves as roll-over ends them and as prone-to-kneel's
# overhead path starts (shoulder flexion, elbow flexion, shoulder abduction; degrees): the
# elbows bend (lifting the hands off the floor), then the hands come in by the shoulders.
FACE_DOWN_BEND_ARMS = (150, 110, 30)
FACE_DOWN_HANDS_IN_ARMS = (40, 100, 0)
FACE_DOWN_THIGHS_APART_DEG = 30.0


def face_down_pose(model: Model, arms: tuple, thighs_apart_deg: float) -> np.ndarray:
    """The skeleton lying face down: legs straight and apart, the arms as `arms` says
    (shoulder flexion, elbow flexion, shoulder abduction; degrees, both sides)."""
    shoulder, elbow, abduction = arms
    hip = -thighs_apart_deg  # abduction is hip_y < 0 on both sides
    return model.pose({"shoulder": shoulder, "elbow": elbow, "ankle": 40},
                      shoulder_z_l=abduction, shoulder_z_r=abduction, hip_y_l=hip, hip_y_r=hip)
