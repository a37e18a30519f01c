"""A starting point for SMO on the linear kernel: the C-SVC dual solved by an interior
point method that works with the features instead of the kernel matrix.

The dual  min_a 1/2 a^T Q a - e^T a,  0 <= a_i <= C_i,  y^T a = 0  has Q = Z Z^T with
Z = diag(y) X for the linear kernel: rank d, the number of features. Each Newton step of a
primal-dual interior point method (Mehrotra's predictor-corrector) solves with D + Z Z^T,
D diagonal, through the Woodbury identity: O(n d^2) instead of O(n^3), and some 20-40
steps reach a duality gap far below SMO's tolerance. SMO's pair updates, by contrast, each
pay XLA's per-operation cost, and on the linear kernel they number in the hundreds of
thousands (most multipliers end at a bound, and reach it one pair at a time).

The interior point iterate never sits exactly on a bound, so `snap` rounds multipliers
within a hair of 0 or C onto it; SMO (`learning.smo.solve`, started from there) then
finishes with libsvm's own stopping rule and bias, so the result is SVC's to its tolerance.
Float64 NumPy: the steps are a handful of dense products, and the method needs the
precision.
"""

from __future__ import annotations

import numpy as np

STEP_TO_BOUNDARY = 0.99
SNAP = 1e-6  # a multiplier this close to a bound (relative to C) is put on it


def interior_point(x: np.ndarray, y: np.ndarray, c: np.ndarray, gap_tol: float = 1e-8,
                   max_steps: int = 80) -> np.ndarray:
    """The dual multipliers a (n,), strictly inside the box, at a mean complementarity
    below `gap_tol` times the mean bound. x (n, d), y (n,) in {-1, +1}, c (n,) > 0."""
    z_mat = np.asarray(x, np.float64) * np.asarray(y, np.float64)[:, None]
    y, c = np.asarray(y, np.float64), np.asarray(c, np.float64)
    n = len(y)
    a = 0.5 * c  # y^T a = 0 need not hold yet: the equality's residual is driven to 0
    s = c - a
    lo_mult, hi_mult = np.ones(n), np.ones(n)  # of a >= 0 and of a <= C
    nu = 0.0
    scale = float(np.mean(c))
    for _ in range(max_steps):
        grad = z_mat @ (z_mat.T @ a) - 1.0
        r_dual = grad + y * nu - lo_mult + hi_mult
        r_eq = float(y @ a)
        mu = (a @ lo_mult + s @ hi_mult) / (2 * n)
        if mu < gap_tol * scale and np.max(np.abs(r_dual)) < 1e-7 and abs(r_eq) < 1e-7 * n:
            break
        solve = _newton_solver(z_mat, lo_mult / a + hi_mult / s, y)
        # Predictor: the affine step (no centring).
        da, dnu = solve(-r_dual - lo_mult + hi_mult, -r_eq)
        dlo, dhi = -lo_mult - lo_mult / a * da, -hi_mult + hi_mult / s * da
        step = _step_length(a, s, lo_mult, hi_mult, da, dlo, dhi)
        mu_aff = ((a + step * da) @ (lo_mult + step * dlo)
                  + (s - step * da) @ (hi_mult + step * dhi)) / (2 * n)
        sigma = (mu_aff / mu) ** 3
        # Corrector: centring and the second-order terms of the complementarities.
        lo_target = (sigma * mu - da * dlo) / a
        hi_target = (sigma * mu + da * dhi) / s
        da, dnu = solve(-r_dual - lo_mult + hi_mult + lo_target - hi_target, -r_eq)
        dlo = lo_target - lo_mult - lo_mult / a * da
        dhi = hi_target - hi_mult + hi_mult / s * da
        step = _step_length(a, s, lo_mult, hi_mult, da, dlo, dhi)
        a, s = a + step * da, s - step * da
        lo_mult, hi_mult, nu = lo_mult + step * dlo, hi_mult + step * dhi, nu + step * dnu
    return a


def snap(a: np.ndarray, y: np.ndarray, c: np.ndarray) -> np.ndarray:
    """`a` with the multipliers within `SNAP` of a bound put on it, and the equality
    y^T a = 0 that this breaks restored on the free ones (a start SMO can take)."""
    a = np.where(a < SNAP * c, 0.0, a)
    a = np.where(a > (1.0 - SNAP) * c, c, a)
    free = (a > 0) & (a < c)
    if np.any(free):
        a[free] -= float(y @ a) * y[free] / np.sum(free)
        a = np.clip(a, 0.0, c)
    return a


def _newton_solver(z_mat: np.ndarray, diag: np.ndarray, y: np.ndarray):
    """Solves  (D + Z Z^T) da + y dnu = r,  y^T da = r_eq  for (da, dnu)."""
    inv = 1.0 / diag
    small = np.eye(z_mat.shape[1]) + z_mat.T @ (z_mat * inv[:, None])
    factor = np.linalg.cholesky(small)

    def apply_inverse(v):  # (D + Z Z^T)^{-1} v by Woodbury
        w = inv * v
        t = np.linalg.solve(factor.T, np.linalg.solve(factor, z_mat.T @ w))
        return w - inv * (z_mat @ t)

    m_y = apply_inverse(y)
    y_m_y = float(y @ m_y)

    def solve(r, r_eq):
        m_r = apply_inverse(r)
        dnu = (float(y @ m_r) - r_eq) / y_m_y
        return m_r - dnu * m_y, dnu

    return solve


def _step_length(a, s, lo_mult, hi_mult, da, dlo, dhi) -> float:
    """The largest step in (0, 1] keeping every variable positive, times 0.99."""
    step = 1.0
    for value, change in ((a, da), (s, -da), (lo_mult, dlo), (hi_mult, dhi)):
        shrinking = change < 0
        if np.any(shrinking):
            step = min(step, float(np.min(-value[shrinking] / change[shrinking])))
    return min(1.0, STEP_TO_BOUNDARY * step)
