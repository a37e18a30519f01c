"""Kernels with SVC's meanings, evaluated in float32 tiles so memory stays bounded."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

KERNELS = ("linear", "poly", "rbf")


class KernelParams(NamedTuple):
    """A kernel as data: `kind` is static, the numbers may be traced (and differentiated)."""

    kind: str
    gamma: jax.Array | float = 1.0
    degree: int = 3
    coef0: jax.Array | float = 0.0


def resolve_gamma(gamma, x: np.ndarray) -> float:
    """SVC's gamma: 'scale' = 1 / (d * var(X)), 'auto' = 1 / d, or a positive number."""
    d = x.shape[1]
    if gamma == "scale":
        var = float(np.var(x))
        return 1.0 / (d * var) if var > 0 else 1.0
    if gamma == "auto":
        return 1.0 / d
    if isinstance(gamma, str) or not np.isfinite(gamma) or gamma <= 0:
        raise ValueError(f"gamma must be 'scale', 'auto' or a positive number, got {gamma!r}")
    return float(gamma)


def kernel_matrix(params: KernelParams, a: jax.Array, b: jax.Array) -> jax.Array:
    """K(a_i, b_j) for all pairs, shape (len(a), len(b))."""
    dot = a @ b.T
    if params.kind == "linear":
        return dot
    if params.kind == "poly":
        return (params.gamma * dot + params.coef0) ** params.degree
    if params.kind == "rbf":
        sq = jnp.sum(a * a, 1)[:, None] + jnp.sum(b * b, 1)[None, :] - 2.0 * dot
        return jnp.exp(-params.gamma * jnp.maximum(sq, 0.0))
    raise ValueError(f"unknown kernel {params.kind!r}; known: {', '.join(KERNELS)}")


def kernel_row(params: KernelParams, points: jax.Array, x: jax.Array,
               points_sq: jax.Array | None = None) -> jax.Array:
    """K(point_j, x) for one feature vector x, as a matrix-vector product: XLA's CPU
    backend turns the equivalent 1-row matrix product into a multiply-reduce that ran
    several times slower. `points_sq` (sum of squares per point) may be precomputed."""
    dot = points @ x
    if params.kind == "linear":
        return dot
    if params.kind == "poly":
        return (params.gamma * dot + params.coef0) ** params.degree
    if params.kind == "rbf":
        if points_sq is None:
            points_sq = jnp.sum(points * points, 1)
        return jnp.exp(-params.gamma * jnp.maximum(points_sq - 2.0 * dot + x @ x, 0.0))
    raise ValueError(f"unknown kernel {params.kind!r}; known: {', '.join(KERNELS)}")


def kernel_diagonal(params: KernelParams, a: jax.Array) -> jax.Array:
    sq = jnp.sum(a * a, 1)
    if params.kind == "linear":
        return sq
    if params.kind == "poly":
        return (params.gamma * sq + params.coef0) ** params.degree
    return jnp.ones(a.shape[0], a.dtype)


def tiled_kernel_apply(params: KernelParams, queries: jax.Array, points: jax.Array,
                       weights: jax.Array, tile: int = 2048) -> jax.Array:
    """sum_j weights_j K(query_i, point_j) for every query, `tile` queries at a time."""
    n = queries.shape[0]
    pad = (-n) % tile
    padded = jnp.pad(queries, ((0, pad), (0, 0))).reshape(-1, tile, queries.shape[1])
    out = jax.lax.map(lambda q: kernel_matrix(params, q, points) @ weights, padded)
    return out.reshape(-1)[:n]
