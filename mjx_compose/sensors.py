"""The sensors of docs/paper.md, section II, computed once per step and shared by every controller.

`read(model, data)` returns a `Sensors` pytree. It reads MJCF `<sensor>` outputs
(`subtreecom`, `subtreelinvel`, `framelinvel`, `framexaxis`, `framezaxis`, and a `framepos`
at each end sphere of every contact geom) and derives the rest in JAX; only the two
accelerations come from `qfrc_constraint` and `qacc`. So MJX data, MuJoCo C data and a
`mujoco.rollout` sensordata array all give the same numbers. Works
under `jit` and `vmap`. Like MuJoCo's own sensors after `mj_step`, the values describe
the state at the start of the last step.

Conventions: world z is up; `*_margin` is the signed horizontal distance (m) of a point's
ground projection to the support polygon, positive inside. The planar robot's support
polygon is the interval of touching heel/toe x coordinates.

Ground: the floor (z = 0) and, on a model with props (`mjx_compose.scene`), the top of
each prop. A contact point's height is taken above the highest surface under it (one it
has not sunk more than `SINK` into: a point beside a stair's riser is over the step
below), and the COM's and the pelvis's heights above the ground under the COM, so a
figure standing on a landing reads as standing. Without props these are the heights
above z = 0, computed as before.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_compose import fused
from mjx_compose.model import CONTACT_PARTS, Model

GRAVITY = np.array([0.0, 0.0, -9.81], np.float32)
NO_SUPPORT_MARGIN = -1.0  # margin reported when no foot touches the ground
CONTACT_DISTANCE = 0.005  # m: a geom this close to the floor touches it (the pairs' margin)
SINK = 0.05  # m: a point this far below a surface's top is still on it
# Where `Sensors.ground_profile` samples the ground: these offsets (m) along x from the COM.
PROFILE_OFFSETS = np.round(np.arange(-0.8, 0.81, 0.1), 2).astype(np.float32)


class Contacts(NamedTuple):
    """True where that body part touches the ground (a contact geom within
    `CONTACT_DISTANCE` of the floor, as MuJoCo reports contacts within the pairs' margin)."""

    foot_l: jax.Array
    foot_r: jax.Array
    hand_l: jax.Array
    hand_r: jax.Array
    knee_l: jax.Array
    knee_r: jax.Array
    head: jax.Array
    pelvis: jax.Array
    torso: jax.Array
    thigh_l: jax.Array
    thigh_r: jax.Array


class Sensors(NamedTuple):
    com_pos: jax.Array  # (3,) m; z above the ground under the COM
    com_vel: jax.Array  # (3,) m/s
    com_acc: jax.Array  # (3,) m/s^2
    pelvis_pos: jax.Array  # (3,) pelvis centre of mass; z above the ground under the COM
    pelvis_vel: jax.Array
    pelvis_acc: jax.Array
    support_vertices: jax.Array  # (8, 3) ground points under both ends of heel_l, toe_l, heel_r, toe_r
    support_valid: jax.Array  # (8,) bool: that point touches the ground
    com_margin: jax.Array  # () m, positive inside the support polygon
    pelvis_margin: jax.Array  # () m
    contacts: Contacts
    facing: jax.Array  # (3,) pelvis x axis
    up: jax.Array  # (3,) pelvis z axis
    # (17,) m: the ground's height at `PROFILE_OFFSETS` from the COM along x, above the
    # ground under the COM (what the figure sees of a chair or stairs; zeros on a floor)
    ground_profile: jax.Array
    ground: jax.Array  # () m: the height of the ground under the COM (0 on a floor)


def _sensor_slice(model: Model, name: str) -> slice:
    import mujoco

    mj = model.mj_model
    i = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SENSOR, name)
    adr = int(mj.sensor_adr[i])
    return slice(adr, adr + int(mj.sensor_dim[i]))


def ground_height(model: Model, x, z):
    """The ground's height under points at (x, z): the highest prop top whose x extent holds
    x and that lies below z + `SINK`, else the floor's 0. Only for a model with props."""
    x0, x1, top = (jnp.asarray(column) for column in model.terrain.T)
    over = (x[..., None] >= x0) & (x[..., None] <= x1) & (z[..., None] >= top - SINK)
    return jnp.max(jnp.where(over, top, 0.0), axis=-1)


def point_heights(model: Model, sensordata, part: str):
    """Ground points under a part's contact-geom end spheres and their heights above the
    ground."""
    addresses, radii = model.contact_points[part]
    centres = fused.take(sensordata, addresses)  # (k, 3)
    bottom = centres[:, 2] - radii
    if not len(model.terrain):
        return jnp.where(np.array([False, False, True]), 0.0, centres), bottom
    ground = ground_height(model, centres[:, 0], bottom)
    return jnp.stack([centres[:, 0], centres[:, 1], ground], axis=1), bottom - ground


def contact_flags(model: Model, sensordata) -> Contacts:
    """Which parts touch the ground: a part touches when any of its end-sphere points is
    within `CONTACT_DISTANCE` of the floor. One gather and one reduction for all parts
    (not one per part): on the CPU each separate reduction is a kernel launch, and the
    supervisor pays for every launch each step. (Slices and elementwise ors instead: XLA
    then kept many of the shared intermediates in kernels of their own, 30 more.)"""
    z, radii, members = _contact_table(model)
    bottom = sensordata[z] - radii
    if len(model.terrain):
        bottom = bottom - ground_height(model, sensordata[z - 2], bottom)
    touching = bottom < CONTACT_DISTANCE
    padded = jnp.concatenate([touching, jnp.zeros(1, bool)])  # members pad with its index
    flags = jnp.any(padded[members], axis=-1)
    return Contacts(*(flags[i] for i in range(len(CONTACT_PARTS))))


@functools.cache
def _contact_table(model: Model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every part's points stacked: sensordata addresses of their heights, radii, and
    per part (CONTACT_PARTS order) the indices of its points, padded with len(points)."""
    tables = [model.contact_points[part] for part in CONTACT_PARTS]
    z = np.concatenate([addresses[:, 2] for addresses, _ in tables])
    radii = np.concatenate([r for _, r in tables])
    width = max(len(r) for _, r in tables)
    members = np.full((len(tables), width), len(z))
    start = 0
    for row, (_, r) in enumerate(tables):
        members[row, :len(r)] = np.arange(start, start + len(r))
        start += len(r)
    return z, radii, members


def interval_margin(x, points, valid):
    lo = fused.amin(jnp.where(valid, points[:, 0], jnp.inf))
    hi = fused.amax(jnp.where(valid, points[:, 0], -jnp.inf))
    return jnp.where(fused.any(valid), jnp.minimum(x[0] - lo, hi - x[0]), NO_SUPPORT_MARGIN)


def _segment_distance(p, a, b):
    ab = b - a
    t = jnp.clip(jnp.dot(p - a, ab) / jnp.maximum(jnp.dot(ab, ab), 1e-12), 0.0, 1.0)
    return jnp.linalg.norm(p - (a + t * ab))


def polygon_margin(p, points, valid, eps: float = 1e-6):
    """Signed distance of 2D point `p` to the convex hull of the valid `points` (a few points).

    Positive inside (distance to the nearest edge), negative outside (distance to
    the hull). A hull of one or two points, or of collinear points, has no inside.
    """
    n = points.shape[0]
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    inside_dist, outside_dist, edge_count = [], [], []
    for i, j in pairs:
        a, b = points[i], points[j]
        e = b - a
        normal = jnp.array([-e[1], e[0]]) / jnp.maximum(jnp.linalg.norm(e), 1e-9)
        others = [k for k in range(n) if k not in (i, j)]
        side = jnp.stack([jnp.dot(normal, points[k] - a) for k in others])
        other_valid = valid[jnp.array(others)]
        pos = jnp.all(jnp.where(other_valid, side >= -eps, True))
        neg = jnp.all(jnp.where(other_valid, side <= eps, True))
        strict = jnp.any(other_valid & (jnp.abs(side) > eps))
        is_edge = valid[i] & valid[j] & (pos | neg)
        orient = jnp.where(pos, 1.0, -1.0)
        d = orient * jnp.dot(normal, p - a)
        inside_dist.append(jnp.where(is_edge & strict, d, jnp.inf))
        outside_dist.append(jnp.where(valid[i] & valid[j], _segment_distance(p, a, b), jnp.inf))
        edge_count.append(is_edge & strict)
    point_dist = jnp.where(valid, jnp.linalg.norm(points - p, axis=1), jnp.inf)
    to_hull = jnp.minimum(jnp.min(jnp.stack(outside_dist)), jnp.min(point_dist))
    has_area = jnp.sum(jnp.stack(edge_count)) >= 3
    inner = jnp.min(jnp.stack(inside_dist))
    inside = has_area & (inner >= 0.0)
    margin = jnp.where(inside, inner, -to_hull)
    return jnp.where(jnp.any(valid), margin, NO_SUPPORT_MARGIN)


def support_margin(model: Model, point, vertices, valid):
    if model.planar:
        return interval_margin(point, vertices, valid)
    return polygon_margin(point[:2], vertices[:, :2], valid)


def support_centre(sensors: "Sensors") -> jax.Array:
    """Horizontal centre of the touching heel/toe points (the COM's own projection when
    no foot touches)."""
    valid = sensors.support_valid
    total = fused.sum(jnp.where(valid, sensors.support_vertices[:, :2].T, 0.0))
    centre = total / jnp.maximum(fused.sum(valid.astype(jnp.int32)), 1)
    return jnp.where(fused.any(valid), centre, sensors.com_pos[:2])


def feet_margin(model: Model, sensors: "Sensors") -> jax.Array:
    """The COM's margin to the whole feet (every heel/toe point, touching or not): unlike
    `com_margin` it does not jump when a heel or toe lifts for a moment."""
    everywhere = jnp.ones_like(sensors.support_valid)
    return support_margin(model, sensors.com_pos, sensors.support_vertices, everywhere)


def capture_point(sensors: "Sensors") -> jax.Array:
    """(2,) where the COM would come to rest over a point foot: the linear inverted
    pendulum's capture point, COM + its horizontal velocity / sqrt(g / COM height)."""
    omega = jnp.sqrt(-GRAVITY[2] / jnp.maximum(sensors.com_pos[2], 0.3))
    return sensors.com_pos[:2] + sensors.com_vel[:2] / omega


def capture_outside(model: Model, sensors: "Sensors") -> jax.Array:
    """How far (m) the capture point lies outside the whole feet, touching or not
    (negative: inside)."""
    point = jnp.concatenate([capture_point(sensors), jnp.zeros(1, jnp.float32)])
    everywhere = jnp.ones_like(sensors.support_valid)
    return -support_margin(model, point, sensors.support_vertices, everywhere)


def _translational_dofs(model: Model):
    # planar: root_x, root_z slides; skeleton: the free joint's world-frame translation.
    return (np.array([0, -1, 1]) if model.planar else np.array([0, 1, 2]))


def _root_linear(model: Model, generalized):
    idx = _translational_dofs(model)
    values = fused.take(generalized, np.maximum(idx, 0))
    return jnp.where(jnp.asarray(idx >= 0), values, 0.0)


def read(model: Model, data) -> Sensors:
    """All sensors of one figure from MJX or MuJoCo data (vmap for a batch)."""
    external = fused.sum(data.xfrc_applied[:, :3].T)
    # Root translation rows of the equations of motion: M a_com = m g + contact + applied.
    com_acc = GRAVITY + (_root_linear(model, data.qfrc_constraint) + external) / model.total_mass
    return from_sensordata(model, data.sensordata, com_acc, _root_linear(model, data.qacc))


def from_sensordata(model: Model, sensordata, com_acc, pelvis_acc) -> Sensors:
    """Sensors from the MJCF sensor outputs alone, given the two accelerations (which no
    MuJoCo sensor reports): the path for backends that return only `sensordata`."""
    get = lambda name: sensordata[_sensor_slice(model, name)]  # noqa: E731
    points, height = point_heights(model, sensordata, "support")
    valid = height < CONTACT_DISTANCE
    com_pos, pelvis_pos = get("com_pos"), get("pelvis_pos")
    profile = jnp.zeros(len(PROFILE_OFFSETS), jnp.float32)
    ground = jnp.zeros((), jnp.float32)
    if len(model.terrain):
        ground = ground_height(model, com_pos[0], com_pos[2])
        profile = ground_height(model, com_pos[0] + PROFILE_OFFSETS,
                                jnp.full(len(PROFILE_OFFSETS), com_pos[2])) - ground
        lift = jnp.stack([0.0, 0.0, ground]).astype(jnp.float32)
        com_pos, pelvis_pos = com_pos - lift, pelvis_pos - lift
    return Sensors(
        com_pos=com_pos,
        com_vel=get("com_vel"),
        com_acc=jnp.asarray(com_acc, jnp.float32),
        pelvis_pos=pelvis_pos,
        pelvis_vel=get("pelvis_vel"),
        pelvis_acc=jnp.asarray(pelvis_acc, jnp.float32),
        support_vertices=points,
        support_valid=valid,
        com_margin=support_margin(model, com_pos, points, valid),
        pelvis_margin=support_margin(model, pelvis_pos, points, valid),
        contacts=contact_flags(model, sensordata),
        facing=get("pelvis_facing"),
        up=get("pelvis_up"),
        ground_profile=profile,
        ground=jnp.asarray(ground, jnp.float32),
    )


def heading_frame(model: Model, sensors: Sensors) -> Sensors:
    """The sensors turned about the vertical so that the figure faces +x, as the planar
    robot always does: what a controller written in the sagittal plane reads on the
    skeleton. The heading is the horizontal direction square to the pelvis's lateral
    axis, which stays level whether the figure stands, kneels or lies face up or down.
    Positions turn about the world's origin (differences between them are what the
    controllers use); margins, contacts and the ground are unchanged. The planar
    robot's sensors come back as they are."""
    if model.planar:
        return sensors
    lateral = jnp.cross(sensors.up, sensors.facing)  # the pelvis's y axis
    forward = jnp.stack([lateral[1], -lateral[0]])
    norm = jnp.linalg.norm(forward)
    cos, sin = jnp.where(norm > 1e-6, forward / jnp.maximum(norm, 1e-6), jnp.array([1.0, 0.0]))

    def turn(v):
        x, y = v[..., 0], v[..., 1]
        return jnp.stack([cos * x + sin * y, cos * y - sin * x, v[..., 2]], axis=-1)

    return sensors._replace(
        com_pos=turn(sensors.com_pos), com_vel=turn(sensors.com_vel),
        com_acc=turn(sensors.com_acc), pelvis_pos=turn(sensors.pelvis_pos),
        pelvis_vel=turn(sensors.pelvis_vel), pelvis_acc=turn(sensors.pelvis_acc),
        support_vertices=turn(sensors.support_vertices), facing=turn(sensors.facing),
        up=turn(sensors.up))
