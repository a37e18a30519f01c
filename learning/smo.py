"""Exact C-SVC dual solver: SMO with libsvm's second-order working-set selection, in JAX.

Solves  min_a 1/2 a^T Q a - e^T a,  0 <= a_i <= C_i,  y^T a = 0,  Q_ij = y_i y_j K_ij,
the problem `sklearn.svm.SVC` (libsvm) solves, with the same stopping rule
(maximal KKT violation m(a) - M(a) < tol) and the same bias.

`solve` works on blocks (as GPU SVM solvers do): each outer step picks the `block`
most violating variables, computes their kernel columns at once (one n x block
matrix product instead of two columns per pair), runs pairwise SMO on that
subproblem, then updates the full gradient with one matrix-vector product. Memory is
O(n (d + block)), never O(n^2). `solve_pairwise` is the plain one-pair-per-iteration
SMO, kept as the reference the blocked solver is tested against.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from learning.kernels import KernelParams, kernel_diagonal, kernel_matrix, tiled_kernel_apply

TAU = 1e-12
INNER_FRACTION = 0.1  # a block is solved until its violation falls to this fraction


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
    return _select_with(state.alpha, state.grad, y, c, lambda i: _column(params, x, i), diag)


def _select_with(alpha, grad, y, c, column, diag, valid=None):
    """libsvm's WSS 2: i maximizes the violation, j the second-order gain with i."""
    up, low = _masks(alpha, y, c)
    if valid is not None:
        up, low = up & valid, low & valid
    score = -y * grad
    i = jnp.argmax(jnp.where(up, score, -jnp.inf))
    m = score[i]
    big_m = jnp.min(jnp.where(low, score, jnp.inf))
    k_i = column(i)
    b = m - score
    a = jnp.maximum(diag[i] + diag - 2.0 * k_i, TAU)
    candidates = low & (score < m)
    j = jnp.argmin(jnp.where(candidates, -(b * b) / a, jnp.inf))
    return i, j, k_i, m - big_m


def _pair_update(alpha, grad, y, c, i, j, k_ii, k_jj, k_ij, branch_free=False):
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

    if branch_free:  # both branches, then select: cheaper than a cond inside a loop on CPU
        (oi, oj), (si, sj) = opposite(), same()
        return jnp.where(yi != yj, oi, si), jnp.where(yi != yj, oj, sj)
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


def solve_pairwise(params: KernelParams, x: jax.Array, y: jax.Array, c: jax.Array, tol: float,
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


def _working_set(alpha, grad, y, c, block: int):
    """The block/2 largest violators from each side (up: -y g large, low: -y g small);
    slots without a candidate are marked invalid."""
    up, low = _masks(alpha, y, c)
    score = -y * grad
    half = block // 2
    up_score, up_index = jax.lax.top_k(jnp.where(up, score, -jnp.inf), half)
    taken = jnp.zeros(alpha.shape, bool).at[up_index].set(up_score > -jnp.inf)
    low_score, low_index = jax.lax.top_k(jnp.where(low & ~taken, -score, -jnp.inf), half)
    index = jnp.concatenate([up_index, low_index])
    valid = jnp.concatenate([up_score > -jnp.inf, low_score > -jnp.inf])
    return index, valid


def _solve_block(alpha, grad, y, c, k_ww, valid, tol, max_inner):
    """Pairwise SMO on the working set's subproblem (its own kernel block k_ww)."""
    diag = jnp.diagonal(k_ww)
    column = lambda i: k_ww[:, i]  # noqa: E731  (k_ww is symmetric)
    *_, gap0 = _select_with(alpha, grad, y, c, column, diag, valid)
    inner_tol = jnp.maximum(tol, INNER_FRACTION * gap0)

    def cond(carry):
        _, _, it, gap = carry
        return (gap >= inner_tol) & (it < max_inner)

    def body(carry):
        alpha, grad, it, _ = carry
        i, j, k_i, gap = _select_with(alpha, grad, y, c, column, diag, valid)
        ni, nj = _pair_update(alpha, grad, y, c, i, j, diag[i], diag[j], k_i[j], branch_free=True)
        moving = gap >= inner_tol  # converged: record the gap, change nothing
        di = jnp.where(moving, ni - alpha[i], 0.0)
        dj = jnp.where(moving, nj - alpha[j], 0.0)
        grad = grad + y * (y[i] * k_i * di + y[j] * k_ww[:, j] * dj)
        alpha = alpha.at[i].set(jnp.where(moving, ni, alpha[i]))
        return alpha.at[j].set(jnp.where(moving, nj, alpha[j])), grad, it + 1, gap

    alpha, grad, it, _ = jax.lax.while_loop(cond, body, (alpha, grad, jnp.int32(0), gap0))
    return alpha, it


def solve(params: KernelParams, x: jax.Array, y: jax.Array, c: jax.Array, tol: float,
          max_iter: int, block: int = 256, alpha0: jax.Array | None = None) -> SMOResult:
    """Blocked SMO; x (n, d) float32, y (n,) in {-1, +1}, c (n,) per-sample box bounds.
    `max_iter` bounds the total number of pair updates, as in `solve_pairwise`.
    `alpha0`: a feasible start (0 <= alpha0 <= c, y^T alpha0 = 0), else all zeros."""
    n = x.shape[0]
    block = max(2, min(block, n - n % 2))
    if alpha0 is None:
        alpha0, grad0 = jnp.zeros(n, x.dtype), -jnp.ones(n, x.dtype)
    else:
        grad0 = y * tiled_kernel_apply(params, x, x, y * alpha0) - 1.0
    init = SMOState(alpha0, grad0, jnp.int32(0), jnp.asarray(jnp.inf, x.dtype))

    def gap_of(alpha, grad):
        up, low = _masks(alpha, y, c)
        score = -y * grad
        return jnp.max(jnp.where(up, score, -jnp.inf)) - jnp.min(jnp.where(low, score, jnp.inf))

    def cond(state):
        return (state.gap >= tol) & (state.iteration < max_iter)

    def body(state):
        index, valid = _working_set(state.alpha, state.grad, y, c, block)
        k_w = kernel_matrix(params, x, x[index])  # (n, block)
        k_ww = k_w[index]
        a_w, inner = _solve_block(state.alpha[index], state.grad[index], y[index], c[index],
                                  k_ww, valid, tol, 10 * block)
        delta = jnp.where(valid, a_w - state.alpha[index], 0.0)
        # Set, not add: a multiplier clipped to 0 or C must stay exactly there. Invalid
        # slots may repeat a valid index, so they write nowhere.
        alpha = state.alpha.at[jnp.where(valid, index, n)].set(a_w, mode="drop")
        grad = state.grad + y * (k_w @ (y[index] * delta))
        return SMOState(alpha, grad, state.iteration + jnp.maximum(inner, 1), gap_of(alpha, grad))

    first = init._replace(gap=gap_of(init.alpha, init.grad))
    state = jax.lax.while_loop(cond, body, first)
    return SMOResult(state.alpha, _rho(state.alpha, state.grad, y, c), state.iteration,
                     state.gap)


solve_jit = jax.jit(solve, static_argnums=(0,), static_argnames=("max_iter", "block"))
solve_pairwise_jit = jax.jit(solve_pairwise, static_argnums=(0,), static_argnames=("max_iter",))
