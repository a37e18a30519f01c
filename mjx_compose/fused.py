"""Indexing with static indices, and reductions over a few elements, written so that XLA
fuses them.

On the CPU every gather, scatter and reduction in a program becomes a kernel of its own,
and a launch costs about 1-2.5 us whatever its size; a supervisor tick is a few dozen
such tiny kernels, so they, not the arithmetic, set much of what a step costs. A slice,
unlike a gather with constant indices, fuses into the kernel that reads it; so does an
elementwise chain, unlike a reduction. Results equal jnp's exactly (`sum` adds in the
order XLA's CPU reduction does). All work under `jit` and `vmap` (on the last axis).
Use the reductions where measured: over inputs that many consumers share (the contact
flags) XLA keeps the chain's intermediates in kernels of their own, and the count goes up.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def _runs(indices: np.ndarray) -> list[np.ndarray]:
    """Consecutive ascending runs of a flat index array."""
    return np.split(indices, np.flatnonzero(np.diff(indices) != 1) + 1)


def take(x: jax.Array, indices) -> jax.Array:
    """`x[..., indices]` for static integer `indices` of any shape, as slices."""
    indices = np.asarray(indices)
    parts = [x[..., run[0]:run[-1] + 1] for run in _runs(indices.ravel())]
    flat = parts[0] if len(parts) == 1 else jnp.concatenate(parts, axis=-1)
    return flat.reshape(x.shape[:-1] + indices.shape)


def place(values: jax.Array, indices, size: int) -> jax.Array:
    """Zeros of length `size` with `values` at the static, distinct `indices`
    (`zeros.at[..., indices].set(values)`), as one concatenation."""
    indices = np.asarray(indices).ravel()
    order = np.argsort(indices)
    values = take(values, order)
    zeros = lambda n: jnp.zeros(values.shape[:-1] + (n,), values.dtype)  # noqa: E731
    parts, at, start = [], 0, 0
    for run in _runs(indices[order]):
        if run[0] > at:
            parts.append(zeros(run[0] - at))
        parts.append(values[..., start:start + len(run)])
        at, start = run[-1] + 1, start + len(run)
    if at < size:
        parts.append(zeros(size - at))
    return jnp.concatenate(parts, axis=-1)


def add_at(x: jax.Array, indices, values) -> jax.Array:
    """`x.at[..., indices].add(values)` for static, distinct `indices`."""
    indices = np.asarray(indices).ravel()
    values = jnp.broadcast_to(jnp.asarray(values, x.dtype), x.shape[:-1] + indices.shape)
    return x + place(values, indices, x.shape[-1])


def set_at(x: jax.Array, indices, values) -> jax.Array:
    """`x.at[..., indices].set(values)` for static, distinct `indices`."""
    indices = np.asarray(indices).ravel()
    mask = np.zeros(x.shape[-1], bool)
    mask[indices] = True
    values = jnp.broadcast_to(jnp.asarray(values, x.dtype), x.shape[:-1] + indices.shape)
    return jnp.where(mask, place(values, indices, x.shape[-1]), x)


def _tree(op, x: jax.Array) -> jax.Array:
    parts = [x[..., i] for i in range(x.shape[-1])]
    while len(parts) > 1:
        parts = [op(a, b) for a, b in zip(parts[0::2], parts[1::2])] + parts[len(parts) & ~1:]
    return parts[0]


def sum(x: jax.Array) -> jax.Array:  # noqa: A001  (jnp's name, on purpose)
    """`jnp.sum(x, axis=-1)` as a chain of elementwise additions, in the order XLA's CPU
    reduction adds a few elements (so the result is the same, bit for bit: tested)."""
    out = x[..., 0]
    for i in range(1, x.shape[-1]):
        out = out + x[..., i]
    return out


def all(x: jax.Array) -> jax.Array:  # noqa: A001
    """`jnp.all(x, axis=-1)` as a tree of elementwise ands."""
    return _tree(jnp.logical_and, x)


def amin(x: jax.Array) -> jax.Array:
    """`jnp.min(x, axis=-1)` as a tree of elementwise minima (exactly equal)."""
    return _tree(jnp.minimum, x)


def amax(x: jax.Array) -> jax.Array:
    """`jnp.max(x, axis=-1)` as a tree of elementwise maxima (exactly equal)."""
    return _tree(jnp.maximum, x)


def any(x: jax.Array) -> jax.Array:  # noqa: A001  (jnp's name, on purpose)
    """`jnp.any(x, axis=-1)` as a tree of elementwise ors."""
    return _tree(jnp.logical_or, x)
