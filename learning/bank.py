"""The supervisor's `MarginBank` (`mjx_compose.supervisor.learned`) for learned SVM
pre-conditions: each machine its own product over its own support vectors."""

from __future__ import annotations

from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from mjx_compose import fused


class SVMBank:
    """Learned pre-conditions as margins of the sampler's feature vector `x`: each SVM's
    decision value minus its operating threshold (`value(i, x)`, `values`), and whether
    `x` lies within `domain_limit` standard deviations of its training data in every
    feature (`inside`; outside, an RBF machine far from every sample says nothing about
    the controller).

    `inside` needs only small constants (one pair of bounds per machine), so it joins the
    tick; the margins hold the support vectors and run in a program of their own. Each
    machine is evaluated over its own support vectors only: padding the machines into one
    batch cost 2.5 times as much at the planar repertoire's sizes (150-1,550 each), and the
    supervisor's bid evaluates only the machines that can still win (`value`)."""

    def __init__(self, learned: Sequence, domain_limit: float):
        self.count = len(learned)
        self.bounds = [(np.asarray(m.feature_mean - domain_limit * m.feature_scale, np.float32),
                        np.asarray(m.feature_mean + domain_limit * m.feature_scale, np.float32))
                       for m in learned]
        self.machines = [_Machine(m) for m in learned]

    def inside(self, x) -> jax.Array:
        """(M,) bool: `x` within each machine's training region."""
        return jnp.stack([fused.all((x > lo) & (x < hi)) for lo, hi in self.bounds])

    def value(self, i: int, x) -> jax.Array:
        """Machine `i`'s decision value minus its threshold (a scalar)."""
        return self.machines[i](x)

    def values(self, x) -> jax.Array:
        """(M,) each machine's decision value minus its threshold."""
        return jnp.stack([machine(x) for machine in self.machines])


class _Machine:
    """One SVM's margin at one state, as constants and a pure function."""

    def __init__(self, m):
        self.points = np.asarray(m.support_vectors, np.float32)
        self.points_sq = np.sum(self.points * self.points, 1)
        self.coef = np.asarray(m.dual_coef, np.float32)
        self.mean = np.asarray(m.feature_mean, np.float32)
        self.scale = np.asarray(m.feature_scale, np.float32)
        self.bias = np.float32(m.intercept - m.threshold)
        self.kind, self.degree = m.kernel.kind, int(m.kernel.degree)
        self.gamma, self.coef0 = np.float32(m.kernel.gamma), np.float32(m.kernel.coef0)

    def __call__(self, x) -> jax.Array:
        z = (jnp.asarray(x, jnp.float32) - self.mean) / self.scale
        dot = jnp.asarray(self.points) @ z
        if self.kind == "poly":
            k = (self.gamma * dot + self.coef0) ** self.degree
        elif self.kind == "rbf":
            k = jnp.exp(-self.gamma * jnp.maximum(self.points_sq - 2.0 * dot + z @ z, 0.0))
        else:
            k = dot
        return k @ self.coef + self.bias
