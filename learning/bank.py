"""The supervisor's `MarginBank` (`mjx_compose.supervisor.learned`) for learned SVM
pre-conditions: every machine evaluated in one batched product."""

from __future__ import annotations

from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from mjx_compose import fused


class SVMBank:
    """Learned pre-conditions as margins of the sampler's feature vector `x`: each SVM's
    decision value minus its operating threshold (`values`), and whether `x` lies within
    `domain_limit` standard deviations of its training data in every feature (`inside`;
    outside, an RBF machine far from every sample says nothing about the controller).

    The two halves run in different programs. `inside` needs only small constants (one
    pair of bounds per machine), so it joins the tick. `values` holds the support vectors,
    far larger than `SMALL_BUFFER`: it runs in a program of its own, written to stay within
    the eight kernels that XLA's CPU runtime runs on the calling thread whatever their
    buffer sizes (the demo's two RBF machines and the bid take eight). For that the
    machines are evaluated together, their support vectors padded into one batch (padding
    weighted 0), with every sum written as a product."""

    def __init__(self, learned: Sequence, domain_limit: float):
        self.count = len(learned)
        self.bounds = [(np.asarray(m.feature_mean - domain_limit * m.feature_scale, np.float32),
                        np.asarray(m.feature_mean + domain_limit * m.feature_scale, np.float32))
                       for m in learned]
        width = max(len(m.dual_coef) for m in learned)
        points = np.zeros((self.count, width, learned[0].n_features), np.float32)
        weights = np.zeros((self.count * width, self.count), np.float32)  # m's coefficients
        for i, m in enumerate(learned):
            points[i, :len(m.dual_coef)] = m.support_vectors
            weights[i * width:i * width + len(m.dual_coef), i] = m.dual_coef
        stack = lambda key: np.asarray([getattr(m, key) for m in learned], np.float32)  # noqa
        kernel = lambda key: np.asarray([getattr(m.kernel, key) for m in learned],  # noqa
                                        np.float32)[:, None]
        self.mean, self.scale = stack("feature_mean"), stack("feature_scale")
        self.bias = np.asarray([m.intercept - m.threshold for m in learned], np.float32)
        self.gamma, self.coef0 = kernel("gamma"), kernel("coef0")
        kinds = np.asarray([m.kernel.kind for m in learned])[:, None]
        degrees = np.asarray([m.kernel.degree for m in learned])[:, None]
        self.rbf = kinds == "rbf"
        self.poly = {int(d): (kinds == "poly") & (degrees == d)
                     for d in np.unique(degrees[kinds == "poly"])}
        self.points, self.points_sq = points, np.sum(points * points, -1)
        self.weights = weights

    def inside(self, x) -> jax.Array:
        """(M,) bool: `x` within each machine's training region."""
        return jnp.stack([fused.all((x > lo) & (x < hi)) for lo, hi in self.bounds])

    def values(self, x) -> jax.Array:
        """(M,) each machine's decision value minus its threshold."""
        z = (jnp.asarray(x, jnp.float32) - self.mean) / self.scale  # (M, d)
        dot = jnp.einsum("msd,md->ms", self.points, z)
        k = dot  # linear
        for degree, rows in self.poly.items():
            k = jnp.where(rows, (self.gamma * dot + self.coef0) ** degree, k)
        if self.rbf.any():
            z_sq = jnp.einsum("md,md->m", z, z)[:, None]
            sq = jnp.maximum(self.points_sq - 2.0 * dot + z_sq, 0.0)
            k = jnp.where(self.rbf, jnp.exp(-self.gamma * sq), k)
        return k.reshape(-1) @ self.weights + self.bias
