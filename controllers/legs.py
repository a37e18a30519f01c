"""The planar robot's legs as two-link chains: where a hip or ankle is, and the joint angles
that put an ankle at a point with its sole level (the stepping controllers place feet in
the world frame, whatever the pelvis pitch).

Angles follow the model's hinges (all about +y): a segment's world angle is the sum of
the joint angles from the pelvis pitch down; 0 hangs straight down and a positive angle
swings its lower end backward. So hip flexion (thigh forward) is negative, knee flexion
positive, and a foot is level when pitch + hip + knee + ankle = 0.
"""

from __future__ import annotations

import jax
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


def quat_matrix(q) -> jax.Array:
    """Rotation matrix of a unit quaternion (w, x, y, z), MuJoCo's order."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return jnp.stack([
        jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)]),
        jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)]),
        jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])])


class SkeletonLegs:
    """The skeleton's legs: hip flexion (`hip_x`, about the pelvis's y axis, as the planar
    hinge), then ab/adduction (`hip_y`, about -x on the left and +x on the right, so
    abduction is negative on both sides), a knee and an ankle flexion hinge. The foot has
    no inversion joint, so a foot placed out to the side lands tilted by the abduction."""

    def __init__(self, model: Model):
        import mujoco

        mj = model.mj_model
        body = lambda name: mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, name)  # noqa: E731
        self.hip_offset = {s: np.asarray(mj.body_pos[body(f"thigh_{s}")], np.float32)
                           for s in "lr"}  # from the pelvis origin, in its frame
        self.thigh = float(-mj.body_pos[body("shank_l")][2])
        self.shank = float(-mj.body_pos[body("foot_l")][2])
        heel = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_GEOM, "heel_l_c")
        self.sole = float(-(mj.geom_pos[heel][2] - mj.geom_size[heel][0]))
        self.heel_x = float(mj.geom_pos[heel][0])
        self.hip_x = {s: model.actuator_index(f"hip_x_{s}") for s in "lr"}
        self.hip_y = {s: model.actuator_index(f"hip_y_{s}") for s in "lr"}
        self.knee = {s: model.actuator_index(f"knee_x_{s}") for s in "lr"}
        self.ankle = {s: model.actuator_index(f"ankle_x_{s}") for s in "lr"}
        self.joints = {s: np.array([self.hip_x[s], self.hip_y[s], self.knee[s], self.ankle[s]])
                       for s in "lr"}

    def hip_position(self, qpos, side: str) -> jax.Array:
        return qpos[:3] + quat_matrix(qpos[3:7]) @ self.hip_offset[side]

    @staticmethod
    def sensed_ankles(sensors) -> tuple[jax.Array, jax.Array]:
        """Left and right ankle (x, y) on the ground, from the sensed heel and toe points
        (`Sensors.support_vertices`: heel_l, toe_l, heel_r, toe_r, two points each)."""
        v = sensors.support_vertices[:, :2]

        def ankle(i):
            heel, toe = 0.5 * (v[i] + v[i + 1]), 0.5 * (v[i + 2] + v[i + 3])
            along = (toe - heel) / jnp.maximum(jnp.linalg.norm(toe - heel), 1e-6)
            return heel + 0.03 * along  # the heel capsule sits 3 cm behind the ankle
        return ankle(0), ankle(4)

    def reach(self, qpos, pitch, side: str, point) -> jax.Array:
        """(hip_x, hip_y, knee, ankle) that put the `side` ankle at world `point` (3,), the
        knee bending forward and the sole level in pitch; out of reach, as close as the
        leg goes."""
        l1, l2 = self.thigh, self.shank
        d = quat_matrix(qpos[3:7]).T @ (point - self.hip_position(qpos, side))
        length = jnp.clip(jnp.linalg.norm(d), 0.3, l1 + l2 - 1e-3)
        knee = np.pi - jnp.arccos(jnp.clip((l1 * l1 + l2 * l2 - length * length)
                                           / (2 * l1 * l2), -1, 1))
        ux, uz = -l2 * jnp.sin(knee), -l1 - l2 * jnp.cos(knee)  # ankle in the thigh's frame
        abduct = jnp.arcsin(jnp.clip(d[1] / -uz, -0.6, 0.6))  # toward +y
        hip = jnp.arctan2(d[0], d[2]) - jnp.arctan2(ux, uz * jnp.cos(abduct))
        hip = jnp.arctan2(jnp.sin(hip), jnp.cos(hip))
        hip_y = -abduct if side == "l" else abduct
        return jnp.stack([hip, hip_y, knee, -(pitch + hip + knee)])
