"""The planar robot's legs as two-link chains: where a hip or ankle is, and the joint angles
that put an ankle at a point with its sole level (the stepping controllers place feet in
the world frame, whatever the pelvis pitch).

Angles follow the model's hinges (all about +y): a segment's world angle is the sum of
the joint angles from the pelvis pitch down; 0 hangs straight down and a positive angle
swings its lower end backward. So hip flexion (thigh forward) is negative, knee flexion
positive, and a foot is level when pitch + hip + knee + ankle = 0.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from mjx_compose.model import Model


class PlanarLegs:
    def __init__(self, model: Model):
        import mujoco

        mj = model.mj_model
        body = lambda name: mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, name)  # noqa: E731
        self.pelvis_origin = np.asarray(mj.body_pos[body("pelvis")][[0, 2]], np.float32)
        self.hip_offset = float(mj.body_pos[body("thigh_l")][2])  # below the pelvis origin
        self.thigh = float(-mj.body_pos[body("shank_l")][2])
        self.shank = float(-mj.body_pos[body("foot_l")][2])
        heel = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_GEOM, "heel_l_c")
        # Ankle height above the floor when the foot stands flat.
        self.sole = float(-(mj.geom_pos[heel][2] - mj.geom_size[heel][0]))
        toe = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_GEOM, "toe_l_c")
        self.heel_x = float(mj.geom_pos[heel][0])  # heel and toe from the ankle, along the foot
        self.toe_x = float(mj.geom_pos[toe][0])
        self.hip = {s: model.actuator_index(f"hip_{s}") for s in "lr"}
        self.knee = {s: model.actuator_index(f"knee_{s}") for s in "lr"}
        self.ankle = {s: model.actuator_index(f"ankle_{s}") for s in "lr"}

    def pelvis(self, qpos):
        """(x, z, pitch) of the pelvis frame from the planar root joints."""
        return (qpos[0] + self.pelvis_origin[0], qpos[1] + self.pelvis_origin[1], qpos[2])

    def hip_position(self, qpos):
        x, z, pitch = self.pelvis(qpos)
        return x + self.hip_offset * jnp.sin(pitch), z + self.hip_offset * jnp.cos(pitch)

    def ankle_position(self, qpos, angles, side: str):
        _, _, pitch = self.pelvis(qpos)
        hx, hz = self.hip_position(qpos)
        thigh = pitch + angles[self.hip[side]]
        shank = thigh + angles[self.knee[side]]
        return (hx - self.thigh * jnp.sin(thigh) - self.shank * jnp.sin(shank),
                hz - self.thigh * jnp.cos(thigh) - self.shank * jnp.cos(shank))

    def ankles_x(self, qpos, angles):
        """Left and right ankle x from the joint angles."""
        return (self.ankle_position(qpos, angles, "l")[0],
                self.ankle_position(qpos, angles, "r")[0])

    def sensed_ankles_x(self, sensors):
        """Left and right ankle x from the sensed heel points (`Sensors.support_vertices`
        lists heel_l, toe_l, heel_r, toe_r, two points each)."""
        v = sensors.support_vertices
        return v[0, 0] - self.heel_x, v[4, 0] - self.heel_x

    def reach(self, pitch, dx, dz):
        """(hip, knee, ankle) joint angles that put the ankle at (dx, dz) from the hip with
        the sole level, the knee bending forward; out of reach, as close as the leg goes."""
        l1, l2 = self.thigh, self.shank
        d = jnp.clip(jnp.sqrt(dx * dx + dz * dz), 0.25, l1 + l2 - 1e-3)
        knee = np.pi - jnp.arccos(jnp.clip((l1 * l1 + l2 * l2 - d * d) / (2 * l1 * l2), -1, 1))
        beta = jnp.arccos(jnp.clip((l1 * l1 + d * d - l2 * l2) / (2 * l1 * d), -1, 1))
        thigh = jnp.arctan2(-dx, -dz) - beta
        return thigh - pitch, knee, -(thigh + knee)
