"""Run one controller on one figure: the `mjx-compose run --controller` job."""

from __future__ import annotations

import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_compose.errors import UserError
from mjx_compose.model import Model, load_model
from mjx_compose.rollout import Push, simulate


def push_vector(model: Model, force: float, direction_deg: float) -> np.ndarray:
    """A horizontal force of `force` N toward `direction_deg` (0 = +x forward, 90 = left).
    The planar robot only feels its x component."""
    angle = math.radians(direction_deg)
    vec = np.array([math.cos(angle), 0.0 if model.planar else math.sin(angle), 0.0])
    return (force * vec).astype(np.float32)


def check_positive(name: str, value: float, allow_zero: bool = False) -> None:
    if not math.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        raise UserError(f"{name} must be a {'non-negative' if allow_zero else 'positive'} "
                        f"finite number, got {value}")


def run_controller(model_name: str, controller_name: str, seconds: float, force: float = 0.0,
                   direction_deg: float = 0.0, push_start: float = 0.5,
                   push_duration: float = 0.2) -> dict:
    from controllers import make_controller

    model = load_model(model_name)
    controller = make_controller(model_name, controller_name)
    check_positive("--seconds", seconds)
    check_positive("--push-force", force, allow_zero=True)
    check_positive("--push-start", push_start, allow_zero=True)
    check_positive("--push-duration", push_duration, allow_zero=True)
    nominal = controller.nominal_state(model)
    if nominal is None:
        raise UserError(f"controller {controller_name!r} has no nominal state to start from")
    qpos, qvel = nominal
    push = Push(jnp.asarray(push_vector(model, force, direction_deg)),
                jnp.float32(push_start), jnp.float32(push_start + push_duration))
    steps = int(round(seconds / model.dt))
    start = time.perf_counter()
    trace = jax.device_get(simulate(model, controller, qpos, qvel, steps, push))
    wall = time.perf_counter() - start
    return {
        "model": model_name, "controller": controller_name, "seconds": seconds,
        "push_force_n": force, "push_direction_deg": direction_deg,
        "upright": bool(trace.up[-1, 2] > 0.9 and trace.com_pos[-1, 2] > 0.8),
        "expected_held": bool(np.all(trace.expected)),
        "post": bool(trace.post[-1]),
        "finite": bool(np.all(trace.finite)),
        "final_com": [round(float(v), 4) for v in trace.com_pos[-1]],
        "wall_s": round(wall, 2),
    }
