"""Frontal-plane balance on hands and knees, for the skeleton's sagittal pose controllers.

The get-up's poses are sagittal: played exactly, they keep a figure that starts exactly
symmetric upright, but a lying figure rolled by even a degree falls onto its side as the
knees come under the pelvis (the roll doubled about every 0.1 s), for the figure rests on
two narrow columns, arms and thighs, that sway sideways together. Two changes hold it:
- the thighs and the arms spread out to the sides (abducted) in the poses that kneel, a
  wider base;
- the pelvis's roll steers the limbs: rolling toward one side, that side's thigh and arm
  reach further out and the other side's come in (degrees per unit sine of the roll).
The planar figure has neither the joints nor the roll; for it this changes nothing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import jax.numpy as jnp
import numpy as np

from controllers.lie_flat import roll
from mjx_compose import fused
from mjx_compose.physics import Command


@dataclass(frozen=True)
class FrontalConfig:
    hip_spread_deg: float = 20.0  # thighs out to the sides in the spread poses
    shoulder_spread_deg: float = 0.0  # arms out to the sides in the spread poses
    hip_gain_deg: float = 60.0  # per unit sine of the pelvis's roll
    shoulder_gain_deg: float = 60.0


class FrontalBalance:
    """Spreads some poses of a `PoseFSM` and steers the limbs by the roll in some phases."""

    def __init__(self, model, config: FrontalConfig, spread_phases: Sequence[int],
                 steered_phases: Sequence[int]):
        self.enabled = not model.planar
        self.config = config
        self.spread_phases = tuple(spread_phases)
        self.steered_phases = np.asarray(steered_phases, np.int32)
        if self.enabled:
            self._hips = np.array([model.actuator_index(f"hip_y_{s}") for s in "lr"])
            self._shoulders = np.array([model.actuator_index(f"shoulder_z_{s}") for s in "lr"])

    def spread(self, poses: Sequence[np.ndarray]) -> list[np.ndarray]:
        """The poses with the spread phases' thighs and arms abducted. Abduction is
        hip_y < 0 and shoulder_z > 0 on both sides (the joints' axes are mirrored)."""
        poses = [np.array(p, np.float64) for p in poses]
        if not self.enabled:
            return poses
        c = self.config
        for phase in self.spread_phases:
            poses[phase][self._hips] -= np.deg2rad(c.hip_spread_deg)
            poses[phase][self._shoulders] += np.deg2rad(c.shoulder_spread_deg)
        return poses

    def adjust(self, command: Command, sensors, phase) -> Command:
        """Rolling right (roll > 0: the left side up), the right thigh and arm abduct and
        the left ones adduct, in the steered phases."""
        if not self.enabled:
            return command
        c = self.config
        steered = jnp.any(phase == self.steered_phases)
        r = jnp.where(steered, roll(sensors), 0.0)
        hips = np.deg2rad(c.hip_gain_deg) * r
        shoulders = np.deg2rad(c.shoulder_gain_deg) * r
        target = fused.add_at(command.target, self._hips, jnp.stack([hips, -hips]))
        target = fused.add_at(target, self._shoulders, jnp.stack([-shoulders, shoulders]))
        return command._replace(target=target)
