"""Moving a captured state from the props it was captured among into another scene.

A hand-over state captured in one layout (a chair 0.17 m behind the heels, stairs of
five 0.13 m steps) is sampled in its controller's own scene (`Controller.nominal_scene`:
one chair, one flight of stairs, or the flat floor). The state moves horizontally so that
it keeps its place relative to the scene's anchor, the target scene's first prop (the
seat, the landing), where the capturing layout has a prop of that name; and vertically so
that the parts touching the ground keep their height above it (within
`SUPPORT_TOLERANCE`). A state that cannot keep
all of its supports (a figure sitting, moved to a scene without the chair; lying across
two steps, moved to the floor) or that would sink into a prop of the target scene has no
place there: `reframe` returns None.
"""

from __future__ import annotations

import functools

import mujoco
import numpy as np

from mjx_compose.model import CONTACT_PARTS, Model
from mjx_compose.sensors import CONTACT_DISTANCE, SINK

SUPPORT_DISTANCE = 0.02  # m: a contact point this close to the ground below it rests on it
# m: how far the supports' vertical shifts may disagree (seats 0.40-0.43 m high against
# the nominal chair's 0.42 m); the figure is lifted by the largest, so that no support
# sinks in, and drops at most this far onto the others.
SUPPORT_TOLERANCE = 0.025


def terrain_height(terrain: np.ndarray, x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """The ground's height under points at (x, z), as `sensors.ground_height` takes it:
    the highest prop top whose x extent holds x and that lies below z + `SINK`, else 0."""
    x, z = np.asarray(x, np.float64)[..., None], np.asarray(z, np.float64)[..., None]
    if not len(terrain):
        return np.zeros(x.shape[:-1])
    x0, x1, top = terrain.T
    over = (x >= x0) & (x <= x1) & (z >= top - SINK)
    return np.max(np.where(over, top, 0.0), axis=-1)


def anchor_shift(source: Model, target: Model) -> float:
    """How far (m, along x) a state moves from `source`'s props to `target`'s: the
    target's first prop's front edge to where the source has that prop; 0 without one."""
    if target.scene is None or not target.scene.boxes or source.scene is None:
        return 0.0
    anchor = target.scene.boxes[0]
    for box in source.scene.boxes:
        if box.name == anchor.name:
            return float(anchor.x1 - box.x1)
    return 0.0


def nearest_scene(source: Model, targets) -> int:
    """Which of `targets` (models of the same figure among other props) has the props
    most like `source`'s: the least summed difference, over the props both name, of
    their height above the ground under them and their width; the first on a tie (a
    source without those props: the first)."""
    def misfit(target: Model) -> float:
        if target.scene is None or source.scene is None:
            return 0.0
        mine = {b.name: b for b in source.scene.boxes}
        return sum(abs(_rise(source.scene, mine[b.name]) - _rise(target.scene, b))
                   + abs((mine[b.name].x1 - mine[b.name].x0) - (b.x1 - b.x0))
                   for b in target.scene.boxes if b.name in mine)

    costs = [misfit(t) for t in targets]
    return int(np.argmin(np.round(costs, 6)))


def _rise(scene, box) -> float:
    """How high `box`'s top is above what it stands on (another prop under its middle,
    or the floor)."""
    middle = 0.5 * (box.x0 + box.x1)
    under = [b.z1 for b in scene.boxes if b is not box and b.x0 <= middle <= b.x1
             and b.z1 <= box.z0 + 1e-6]
    return box.z1 - max(under, default=0.0)


def reframe(source: Model, target: Model, qpos, qvel):
    """(qpos, qvel) of a state captured on `source` moved onto `target` (the same figure,
    other props), or None where it has no place there (module docstring)."""
    qpos = np.array(qpos, np.float64)
    if source.scene == target.scene:
        return qpos, np.array(qvel, np.float64)
    x, bottom = _contact_points(source, qpos)
    dx = anchor_shift(source, target)
    ground = terrain_height(source.terrain, x, bottom)
    resting = bottom - ground < SUPPORT_DISTANCE
    if not np.any(resting):  # in the air: keep the height above the ground under the points
        resting = bottom <= np.min(bottom)
    new_ground = _nearest_surface(target, x + dx, ground)
    shifts = (new_ground - ground)[resting]
    if np.ptp(shifts) > SUPPORT_TOLERANCE:
        return None
    dz = float(np.max(shifts))
    lifted = bottom + dz - terrain_height(target.terrain, x + dx, bottom + dz)
    if np.min(lifted) < -CONTACT_DISTANCE:
        return None
    qpos[0] += dx
    qpos[1 if source.planar else 2] += dz
    return qpos, np.array(qvel, np.float64)


def _nearest_surface(model: Model, x: np.ndarray, height: np.ndarray) -> np.ndarray:
    """Of the surfaces over each x (the floor and every prop's top), the one nearest in
    height to `height`: where a point resting at that height would rest in `model`."""
    surfaces = np.zeros((len(x), 1))
    if len(model.terrain):
        x0, x1, top = model.terrain.T
        over = (x[:, None] >= x0) & (x[:, None] <= x1)
        surfaces = np.concatenate([surfaces, np.where(over, top, np.inf)], axis=1)
    pick = np.argmin(np.abs(surfaces - height[:, None]), axis=1)
    return surfaces[np.arange(len(x)), pick]


def _contact_points(model: Model, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x and the lowest z of every contact-geom end sphere of the figure at `qpos`."""
    data = _data(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model.mj_model, data)
    mujoco.mj_sensorPos(model.mj_model, data)
    xs, bottoms = [], []
    for part in CONTACT_PARTS:
        addresses, radii = model.contact_points[part]
        centres = data.sensordata[np.asarray(addresses)].reshape(-1, 3)
        xs.append(centres[:, 0])
        bottoms.append(centres[:, 2] - np.asarray(radii))
    return np.concatenate(xs), np.concatenate(bottoms)


@functools.cache
def _data(model: Model) -> mujoco.MjData:
    return mujoco.MjData(model.mj_model)
