"""`default`: what the figure does when no other controller is active (docs/paper.md, section III).

Standing (pelvis up vector within `slant_threshold_deg` of vertical): hold the upright
pose with moderate stiffness and loose arms. Leaning past the threshold: treat the
figure as lying and relax into a comfortable, slightly flexed pose with low gains.

Pre-conditions: always hold (margin `always_margin`); it wins only when nobody else bids.
Post-conditions: none (it never finishes). Expected performance: never fails.
Nominal state: standing upright at the equilibrium lean, at rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from controllers import poses
from mjx_compose.controller import Controller
from mjx_compose.physics import Command


@dataclass(frozen=True)
class DefaultConfig:
    slant_threshold_deg: float = 40.0
    stand_stiffness: float = 0.6  # fraction of the firm-stance gains
    arm_stiffness: float = 0.2  # arms loose
    relax_kp: float = 25.0
    relax_kd: float = 4.0
    always_margin: float = 1e-3


def default_config() -> DefaultConfig:
    return DefaultConfig()


class DefaultController(Controller):
    name = "default"
    priority = 0.0
    voluntary = False

    @staticmethod
    def default_config():
        return default_config()

    def __init__(self, model, config=None):
        super().__init__(model, config)
        c = self.config
        arms = ("shoulder", "elbow", "wrist")
        kp = poses.scaled(poses.scaled(poses.STAND_KP, c.stand_stiffness), c.arm_stiffness, arms)
        kd = poses.scaled(poses.scaled(poses.STAND_KD, c.stand_stiffness), c.arm_stiffness, arms)
        self._stand = jnp.asarray(poses.standing_pose(model), jnp.float32)
        self._stand_kp = jnp.asarray(model.per_joint(kp))
        self._stand_kd = jnp.asarray(model.per_joint(kd))
        relaxed = model.pose({"hip": -20, "knee": 30, "elbow": 30, "waist": 10})
        self._relaxed = jnp.asarray(relaxed, jnp.float32)
        self._cos_slant = float(np.cos(np.deg2rad(c.slant_threshold_deg)))

    def lying(self, sensors) -> jnp.ndarray:
        return sensors.up[2] < self._cos_slant

    def pre(self, sensors, state):
        return jnp.asarray(self.config.always_margin, jnp.float32)

    def act(self, sensors, state, memory, t):
        lying = self.lying(sensors)
        c = self.config
        target = jnp.where(lying, self._relaxed, self._stand)
        kp = jnp.where(lying, c.relax_kp, self._stand_kp)
        kd = jnp.where(lying, c.relax_kd, self._stand_kd)
        return Command(target, kp, kd, jnp.zeros_like(target)), memory

    def nominal_state(self, model=None):
        return poses.standing_state(model or self.model)
