"""Exact C-SVC dual solver: SMO with libsvm's second-order working-set selection, in JAX.

Solves  min_a 1/2 a^T Q a - e^T a,  0 <= a_i <= C_i,  y^T a = 0,  Q_ij = y_i y_j K_ij,
the problem `sklearn.svm.SVC` (libsvm) solves, with the same stopping rule
(maximal KKT violation m(a) - M(a) < tol) and the same bias. Kernel columns are
computed on the fly (two per iteration), so memory is O(n d), never O(n^2).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from learning.kernels import KernelParams, kernel_diagonal, kernel_matrix

TAU = 1e-12


class SMOState(NamedTuple):
    alpha: jax.Array
    grad: jax.Array  # Q alpha - e
    iteration: jax.Array
    gap: jax.Array  # m(alpha) - M(alpha)


class SMOResult(NamedTuple):
    alpha: jax.Array
    rho: jax.Array  # decision = sum alpha_i y_i K(x_i, x) - rho
    iterations: jax.Array
    gap: jax.Array


def _column(params, x, i):
    return kernel_matrix(params, x, x[i][None, :])[:, 0]


def _masks(alpha, y, c):
    below = alpha < c
    above = alpha > 0
    up = jnp.where(y > 0, below, above)
    low = jnp.where(y > 0, above, below)
    return up, low


def _select(state: SMOState, y, c, params, x, diag):
    up, low = _masks(state.alpha, y, c)
    score = -y * state.grad
    i = jnp.argmax(jnp.where(up, score, -jnp.inf))
    m = score[i]
    big_m = jnp.min(jnp.where(low, score, jnp.inf))
    k_i = _column(params, x, i)
    b = m - score
    a = jnp.maximum(diag[i] + diag - 2.0 * k_i, TAU)
    candidates = low & (score < m)
    j = jnp.argmin(jnp.where(candidates, -(b * b) / a, jnp.inf))
    return i, j, k_i, m - big_m


def _pair_update(alpha, grad, y, c, i, j, k_ii, k_jj, k_ij):
    """libsvm's analytic two-variable update with clipping to the box."""
    ai, aj, ci, cj = alpha[i], alpha[j], c[i], c[j]
    yi, yj = y[i], y[j]
    q_ij = yi * yj * k_ij

    def opposite():
        quad = jnp.maximum(k_ii + k_jj + 2.0 * q_ij, TAU)
        delta = (-grad[i] - grad[j]) / quad
        diff = ai - aj
        ni, nj = ai + delta, aj + delta
        ni, nj = jnp.where((diff > 0) & (nj < 0), diff, ni), jnp.where((diff > 0) & (nj < 0), 0.0, nj)
        ni, nj = jnp.where((diff <= 0) & (ni < 0), 0.0, ni), jnp.where((diff <= 0) & (ni < 0), -diff, nj)
        hi_i = (diff > ci - cj) & (ni > ci)
        ni, nj = jnp.where(hi_i, ci, ni), jnp.where(hi_i, ci - diff, nj)
        hi_j = (diff <= ci - cj) & (nj > cj)
        ni, nj = jnp.where(hi_j, cj + diff, ni), jnp.where(hi_j, cj, nj)
        return ni, nj

    def same():
        quad = jnp.maximum(k_ii + k_jj - 2.0 * q_ij, TAU)
        delta = (grad[i] - grad[j]) / quad
        total = ai + aj
        ni, nj = ai - delta, aj + delta
        a1 = (total > ci) & (ni > ci)
        ni, nj = jnp.where(a1, ci, ni), jnp.where(a1, total - ci, nj)
        a2 = (total <= ci) & (nj < 0)
        ni, nj = jnp.where(a2, total, ni), jnp.where(a2, 0.0, nj)
        a3 = (total > cj) & (nj > cj)
        ni, nj = jnp.where(a3, total - cj, ni), jnp.where(a3, cj, nj)
        a4 = (total <= cj) & (ni < 0)
        ni, nj = jnp.where(a4, 0.0, ni), jnp.where(a4, total, nj)
        return ni, nj

    ni, nj = jax.lax.cond(yi != yj, opposite, same)
    return ni, nj


def _rho(alpha, grad, y, c):
    yg = y * grad
    at_upper = alpha >= c
    at_lower = alpha <= 0
    free = ~at_upper & ~at_lower
    ub_set = (at_upper & (y < 0)) | (at_lower & (y > 0))
    lb_set = (at_upper & (y > 0)) | (at_lower & (y < 0))
    ub = jnp.min(jnp.where(ub_set, yg, jnp.inf))
    lb = jnp.max(jnp.where(lb_set, yg, -jnp.inf))
    n_free = jnp.sum(free)
    mean_free = jnp.sum(jnp.where(free, yg, 0.0)) / jnp.maximum(n_free, 1)
    return jnp.where(n_free > 0, mean_free, 0.5 * (ub + lb))


def solve(params: KernelParams, x: jax.Array, y: jax.Array, c: jax.Array, tol: float,
          max_iter: int) -> SMOResult:
    """x (n, d) float32, y (n,) in {-1, +1}, c (n,) per-sample box bounds."""
    n = x.shape[0]
    diag = kernel_diagonal(params, x)
    init = SMOState(jnp.zeros(n, x.dtype), -jnp.ones(n, x.dtype), jnp.int32(0),
                    jnp.asarray(jnp.inf, x.dtype))

    def cond(state):
        return (state.gap >= tol) & (state.iteration < max_iter)

    def body(state):
        i, j, k_i, gap = _select(state, y, c, params, x, diag)

        def step(state):
            k_j = _column(params, x, j)
            ni, nj = _pair_update(state.alpha, state.grad, y, c, i, j, diag[i], diag[j], k_i[j])
            di, dj = ni - state.alpha[i], nj - state.alpha[j]
            grad = state.grad + y * (y[i] * k_i * di + y[j] * k_j * dj)
            alpha = state.alpha.at[i].set(ni).at[j].set(nj)
            return SMOState(alpha, grad, state.iteration + 1, gap)

        # Converged: record the gap without another update.
        return jax.lax.cond(gap >= tol, step,
                            lambda s: s._replace(gap=gap), state)

    state = jax.lax.while_loop(cond, body, init)
    return SMOResult(state.alpha, _rho(state.alpha, state.grad, y, c), state.iteration,
                     state.gap)


solve_jit = jax.jit(solve, static_argnums=(0,), static_argnames=("max_iter",))
