"""Margin helpers the controllers share: a pre-condition is a margin, > 0 where it holds."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from mjx_compose.sensors import Sensors, support_centre


def soft_min(*margins) -> jax.Array:
    """Margin of a conjunction: the smallest of the individual margins."""
    out = jnp.asarray(margins[0], jnp.float32)
    for m in margins[1:]:
        out = jnp.minimum(out, jnp.asarray(m, jnp.float32))
    return out


def upright_margin(sensors: Sensors, max_tilt_deg: float) -> jax.Array:
    """Positive while the pelvis up vector is within `max_tilt_deg` of vertical (normalized)."""
    cos_limit = np.cos(np.deg2rad(max_tilt_deg))
    return (sensors.up[2] - cos_limit) / (1.0 - cos_limit)


def horizontal(v: jax.Array) -> jax.Array:
    return jnp.linalg.norm(v[:2])


def both_feet_down(sensors: Sensors) -> jax.Array:
    return sensors.contacts.foot_l & sensors.contacts.foot_r


def ankle_com_offset(sensors: Sensors, com_gain: float, velocity_gain: float, com_ahead: float,
                     limit: float = 0.3) -> jax.Array:
    """Ankle target offset (rad, planar) that keeps the COM `com_ahead` m in front of the
    feet's centre: proportional to its offset from there and to its forward velocity."""
    error = sensors.com_pos[0] - support_centre(sensors)[0] - com_ahead
    return jnp.clip(com_gain * error + velocity_gain * sensors.com_vel[0], -limit, limit)


def standing_margin(sensors: Sensors, min_height: float, max_tilt_deg: float,
                    max_speed: float) -> jax.Array:
    """Standing still: both feet down, the pelvis above `min_height` over the ground,
    within `max_tilt_deg` of vertical, the COM inside the support and slower than
    `max_speed`."""
    return soft_min(sign_margin(both_feet_down(sensors)),
                    (sensors.pelvis_pos[2] - min_height) / 0.1,
                    upright_margin(sensors, max_tilt_deg),
                    sensors.com_margin / 0.03,
                    (max_speed - horizontal(sensors.com_vel)) / max_speed)


def sign_margin(flag, scale: float = 1.0) -> jax.Array:
    """A boolean condition as a margin: +scale when it holds, -scale when not."""
    return jnp.where(flag, scale, -scale).astype(jnp.float32)
