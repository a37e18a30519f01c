"""Scene props: boxes the figure stands, sits and falls on (a chair, a flight of stairs).

A `Scene` is data: axis-aligned boxes in the sagittal plane, wide across it. `with_scene`
(in `mjx_compose.model`) adds them to a model's MJCF as static geoms, each paired with
every contact geom of the figure (explicit pairs, as the floor is: no broad phase, and
box-sphere / box-capsule contacts, which MJX and MuJoCo C both handle), and gives the
model the terrain table that the sensors measure heights against: a body part touches
when it is within 5 mm of the surface below it, and the COM and pelvis heights are taken
above the ground under the COM.

Frames: x forward (the figure faces +x), z up; the floor is z = 0.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mjx_compose.errors import UserError

HALF_WIDTH = 0.6  # m: how far a prop reaches either side of the sagittal plane
PROP_RGBA = (0.55, 0.45, 0.35, 1.0)


class Box(NamedTuple):
    """An axis-aligned box from `x0` to `x1` and from `z0` to `z1` (m)."""

    name: str
    x0: float
    x1: float
    z0: float
    z1: float


class Scene(NamedTuple):
    """The props of a scenario; hashable, so a model with a scene is built once."""

    boxes: tuple[Box, ...] = ()

    def surfaces(self) -> np.ndarray:
        """(k, 3) float32: each box's x0, x1 and top, the terrain the sensors measure."""
        return np.array([(b.x0, b.x1, b.z1) for b in self.boxes], np.float32).reshape(-1, 3)

    def describe(self) -> str:
        return ", ".join(f"{b.name} x {b.x0:.2f}-{b.x1:.2f} m, top {b.z1:.2f} m"
                         for b in self.boxes) or "flat floor"


NO_SCENE = Scene()

SEAT_HEIGHT = 0.42  # m, the seat's top
SEAT_DEPTH = 0.42
SEAT_THICKNESS = 0.05
BACK_HEIGHT = 0.45  # m above the seat
BACK_THICKNESS = 0.04


def chair(front: float, seat_height: float = SEAT_HEIGHT, level: float = 0.0
          ) -> tuple[Box, ...]:
    """A chair facing +x with its seat's front edge at x = `front`, standing on ground
    `level` m high: the seat, and a back at its rear edge (the legs are left out: nothing
    touches them)."""
    if not (np.isfinite(front) and np.isfinite(seat_height)):
        raise UserError(f"chair: position and seat height must be numbers, got {front}, "
                        f"{seat_height}")
    if not 0.3 <= seat_height <= 0.7:
        raise UserError(f"chair seat height must be 0.3-0.7 m, got {seat_height}")
    rear, top = front - SEAT_DEPTH, level + seat_height
    return (Box("chair_seat", rear, front, top - SEAT_THICKNESS, top),
            Box("chair_back", rear - BACK_THICKNESS, rear, top, top + BACK_HEIGHT))


def stairs(top_edge: float, steps: int, rise: float, run: float = 0.3,
           landing: float = 4.0) -> tuple[Box, ...]:
    """A flight of `steps` steps down in +x: a landing (`landing` m long, `steps * rise`
    high) ending at x = `top_edge`, then each step `run` m deep and `rise` m lower, down
    to the floor."""
    if not (isinstance(steps, int) and 1 <= steps <= 12):
        raise UserError(f"stairs: 1-12 steps, got {steps}")
    if not (np.isfinite(rise) and 0.05 <= rise <= 0.25):
        raise UserError(f"stair height must be 0.05-0.25 m, got {rise}")
    if not (np.isfinite(run) and 0.2 <= run <= 0.6):
        raise UserError(f"stair depth must be 0.2-0.6 m, got {run}")
    if not np.isfinite(top_edge):
        raise UserError(f"stairs: position must be a number, got {top_edge}")
    height = steps * rise
    boxes = [Box("stairs_landing", top_edge - landing, top_edge, 0.0, height)]
    for k in range(1, steps):
        x0 = top_edge + (k - 1) * run
        boxes.append(Box(f"stairs_step{k}", x0, x0 + run, 0.0, height - k * rise))
    return tuple(boxes)


def figure_clear_of(scene: Scene, x_min: float, x_max: float, z_min: float) -> None:
    """Refuses a scene with a box inside the figure's space (x from `x_min` to `x_max`,
    above `z_min`): the figure would start inside the prop."""
    for b in scene.boxes:
        if b.x0 < x_max and b.x1 > x_min and b.z1 > z_min + 1e-6:
            raise UserError(f"{b.name} (x {b.x0:.2f}-{b.x1:.2f} m, top {b.z1:.2f} m) is "
                            f"inside the figure's space at the start (x {x_min:.2f}-"
                            f"{x_max:.2f} m)")
