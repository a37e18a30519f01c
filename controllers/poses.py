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


def standing_pose(model: Model) -> np.ndarray:
    """Straight legs, ankles dorsiflexed by the equilibrium lean, arms hanging."""
    return model.pose({"ankle": -np.rad2deg(EQUILIBRIUM_LEAN), "elbow": 10, "shoulder": 5})


def standing_state(model: Model) -> tuple[np.ndarray, np.ndarray]:
    """At rest in the standing pose, leaning forward by the equilibrium angle, feet flat."""
    qpos = standing_qpos(model, standing_pose(model), pitch=EQUILIBRIUM_LEAN)
    return qpos, np.zeros(model.mj_model.nv)


def scaled(gains: dict[str, float], factor: float, only=None) -> dict[str, float]:
    return {k: v * factor if only is None or k in only else v for k, v in gains.items()}
