"""A run as one picture: the figure drawn at chosen moments over its props, side on,
each pose in the colour of the controller that had it, with a legend (PNG, via Pillow).

    draw_strobe(model, poses, path)   # poses: [(qpos, controller name)]
    draw_strobe(model, filmstrip(model, poses), path)   # a motion in place, side by side

The figure is its contact capsules and spheres projected onto the sagittal (x-z) plane,
drawn from MuJoCo C kinematics; the props are the scene's boxes. No OpenGL needed.
"""

from __future__ import annotations

import pathlib
from typing import Sequence

import mujoco
import numpy as np

PALETTE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
           (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207),
           (57, 59, 121), (173, 73, 74), (99, 121, 57))
PROP_COLOUR, FLOOR_COLOUR = (190, 170, 140), (120, 120, 120)


def _segments(model, qpos: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Each figure geom as (end a, end b, radius) in the x-z plane (a sphere: a = b)."""
    mj, data = model.mj_model, mujoco.MjData(model.mj_model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(mj, data)
    out = []
    for g in range(mj.ngeom):
        if mj.geom_bodyid[g] == 0:  # the floor and the props
            continue
        centre, radius = data.geom_xpos[g], float(mj.geom_size[g, 0])
        if mj.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
            axis = data.geom_xmat[g].reshape(3, 3)[:, 2] * mj.geom_size[g, 1]
            out.append((centre[[0, 2]] - axis[[0, 2]], centre[[0, 2]] + axis[[0, 2]], radius))
        elif mj.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE:
            out.append((centre[[0, 2]], centre[[0, 2]], radius))
    return out


def draw_strobe(model, poses: Sequence[tuple[np.ndarray, str]], path, width: int = 1600,
                title: str = "") -> pathlib.Path:
    from PIL import Image, ImageDraw

    frames = [(_segments(model, q), name) for q, name in poses]
    boxes = model.scene.boxes if model.scene is not None else ()
    xs = [p[0] for segs, _ in frames for a, b, _ in segs for p in (a, b)]
    zs = [p[1] for segs, _ in frames for a, b, _ in segs for p in (a, b)]
    x0, x1 = min(xs + [b.x0 for b in boxes if b.x1 > min(xs)]) - 0.3, max(xs) + 0.3
    z1 = max(zs + [b.z1 for b in boxes]) + 0.2
    scale = width / (x1 - x0)
    legend = list(dict.fromkeys(name for _, name in frames))
    height = int((z1 + 0.15) * scale) + 30 + 22 * ((len(legend) + 3) // 4)
    image = Image.new("RGB", (width, height), "white")
    draw = ImageDraw.Draw(image)
    px = lambda x, z: (float((x - x0) * scale), float((z1 - z) * scale) + 24)  # noqa: E731
    for b in boxes:
        draw.rectangle([px(max(b.x0, x0), b.z1), px(min(b.x1, x1), b.z0)], fill=PROP_COLOUR)
    draw.line([px(x0, 0.0), px(x1, 0.0)], fill=FLOOR_COLOUR, width=3)
    colours = {name: PALETTE[i % len(PALETTE)] for i, name in enumerate(legend)}
    for segs, name in frames:  # each pose on its own layer, half transparent
        layer = Image.new("RGBA", image.size, (0, 0, 0, 0))
        pen = ImageDraw.Draw(layer)
        colour = (*colours[name], 150)
        for a, b, r in segs:
            w = max(2, int(r * scale))
            pen.line([px(*a), px(*b)], fill=colour, width=w)
            for end in (a, b):
                cx, cy = px(*end)
                pen.ellipse([cx - w / 2, cy - w / 2, cx + w / 2, cy + w / 2], fill=colour)
        image.paste(Image.alpha_composite(image.convert("RGBA"), layer).convert("RGB"))
    draw.text((8, 4), title, fill="black")
    top = int((z1 + 0.15) * scale) + 30
    for i, name in enumerate(legend):
        x, y = 10 + (i % 4) * (width // 4), top + 22 * (i // 4)
        draw.rectangle([x, y + 3, x + 14, y + 15], fill=colours[name])
        draw.text((x + 20, y + 2), name, fill="black")
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    image.save(path)
    return path


def filmstrip(model, poses: Sequence[tuple[np.ndarray, str]], spacing: float = 1.0,
              yaw: float = 0.0) -> list[tuple[np.ndarray, str]]:
    """The poses side by side, `spacing` m apart along x, for a motion that stays in place
    (a strobe would draw them on top of each other); a skeleton turned by `yaw` (rad) to
    be seen side on."""
    from mjx_compose.physics import turned

    out = []
    for i, (qpos, name) in enumerate(poses):
        q = np.array(qpos, np.float64) if model.planar else turned(model, qpos, yaw)
        q[0] = i * spacing
        if not model.planar:
            q[1] = 0.0
        out.append((q, name))
    return out


def key_poses(qpos: np.ndarray, active: np.ndarray, names: Sequence[str],
              change: float = 2.0) -> list[tuple[np.ndarray, str]]:
    """The poses worth drawing: the first step of each controller's turn, and every step
    whose generalized position has moved by `change` (rad and m, Euclidean) from the last
    pose drawn."""
    picked, last = [], None
    for i in range(len(qpos)):
        turn = i == 0 or active[i] != active[i - 1]
        if turn or np.linalg.norm(qpos[i] - last) >= change:
            picked.append((qpos[i], names[int(active[i])]))
            last = qpos[i]
    return picked
