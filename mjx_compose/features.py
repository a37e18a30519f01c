"""The feature vector a learned pre-condition reads (docs/design.md, "Features"): the
same function in the MJX sampler, in the dataset's `feature_names` and in the supervisor.

Generalized positions without the horizontal root position, generalized velocities, the
COM offset from the support polygon's centre, the COM velocity, the COM's support margin
and the pelvis up vector. The root's orientation is given one value per orientation (a
planar pitch in [-pi, pi), a quaternion with qw >= 0), so a figure that rolled over reads
as one that did not. On a model with props the root's height is taken above the
ground under the COM (`Sensors.ground`: the highest surface below the COM there), as the
sensors take theirs, so a pre-condition learned on the floor reads a figure on a landing
as on the floor, standing or crouched; without props it is the height above z = 0."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from mjx_compose import sensors as sensing
from mjx_compose.model import Model


def _horizontal_root_qpos(model: Model) -> int:
    """How many leading qpos entries are the root's horizontal position (x; x and y)."""
    return 1 if model.planar else 2


def feature_names(model: Model) -> list[str]:
    """One name per entry of `features`, prefixed `qpos:` and `qvel:` for the state."""
    mj = model.mj_model
    drop = _horizontal_root_qpos(model)
    if model.planar:
        qpos_names = model.dof_names[drop:]
    else:
        qpos_names = ["root_z", "root_qw", "root_qx", "root_qy", "root_qz"] + model.dof_names[6:]
    assert len(qpos_names) == mj.nq - drop
    return ([f"qpos:{n}" for n in qpos_names] + [f"qvel:{n}" for n in model.dof_names]
            + ["com_offset_x", "com_offset_y", "com_vel_x", "com_vel_y", "com_vel_z",
               "com_margin", "up_x", "up_y", "up_z"])


def _canonical_root_orientation(model: Model, qpos: jax.Array) -> jax.Array:
    """One value per orientation: the planar root's pitch wrapped into [-pi, pi) (a
    figure that rolled over once carries 2 pi more than one that did not), the 3D root's
    quaternion with qw >= 0 (q and -q are the same rotation). `qpos` without the
    horizontal root position: its entry 1 is the pitch, or 1-4 the quaternion."""
    if model.planar:
        return qpos.at[1].set(jnp.mod(qpos[1] + jnp.pi, 2 * jnp.pi) - jnp.pi)
    quat = qpos[1:5]
    return qpos.at[1:5].set(jnp.where(quat[0] < 0, -quat, quat))


def features(model: Model, data, obs: sensing.Sensors) -> jax.Array:
    """The feature vector of one state (`data` has `qpos`, `qvel`; `obs` its sensors)."""
    keep = np.arange(_horizontal_root_qpos(model), model.mj_model.nq)
    qpos = jnp.asarray(data.qpos)[keep]
    if len(model.terrain):  # the root's z, the first entry kept, above that ground
        qpos = qpos.at[0].add(-obs.ground)
    qpos = _canonical_root_orientation(model, qpos)
    centre = sensing.support_centre(obs)
    return jnp.concatenate([qpos, data.qvel, obs.com_pos[:2] - centre,
                            obs.com_vel, obs.com_margin[None], obs.up])
