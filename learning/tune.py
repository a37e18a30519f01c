"""Gradient-based tuning of (log C, log gamma) for the rbf KernelSVM.

The hinge-loss SVM's solution is not smooth in C and gamma, so the gradient is taken
through a differentiable surrogate with the same kernel and the same roles of C and
gamma: the least-squares SVM, f = K a + b with (K + I / C) a = y - b, solved exactly
(`jnp.linalg.solve`) on at most `max_fit` training samples. Its validation logistic loss
is minimized with optax's Adam; the result then parameterizes a real `KernelSVM`.

    result = learning.tune.tune(x_train, y_train, x_val, y_val)
    clf = KernelSVM(C=result.C, gamma=result.gamma).fit(x_train, y_train)
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from learning.kernels import KernelParams, kernel_matrix, resolve_gamma


class TuneResult(NamedTuple):
    C: float
    gamma: float
    losses: np.ndarray  # validation loss per step
    seconds: float


def _validation_loss(log_params, x_fit, y_fit, x_val, y_val):
    log_c, log_gamma = log_params
    gamma = jnp.exp(log_gamma)
    params = KernelParams("rbf", gamma)
    k = kernel_matrix(params, x_fit, x_fit)
    n = x_fit.shape[0]
    # LS-SVM with a bias: [K + I/C, 1; 1^T, 0] [a; b] = [y; 0]
    top = jnp.concatenate([k + jnp.eye(n) / jnp.exp(log_c), jnp.ones((n, 1))], axis=1)
    bottom = jnp.concatenate([jnp.ones((1, n)), jnp.zeros((1, 1))], axis=1)
    solution = jnp.linalg.solve(jnp.concatenate([top, bottom]), jnp.concatenate([y_fit, jnp.zeros(1)]))
    a, b = solution[:n], solution[n]
    f_val = kernel_matrix(params, x_val, x_fit) @ a + b
    return jnp.mean(jax.nn.softplus(-y_val * f_val))


def tune(x_train, y_train, x_val, y_val, steps: int = 40, learning_rate: float = 0.1,
         max_fit: int = 1500, seed: int = 0) -> TuneResult:
    """Returns the tuned C and gamma (start: C = 1, gamma = 'scale'). Labels: any two values."""
    import time

    classes = np.unique(y_train)
    sign = lambda y: np.where(np.asarray(y) == classes[-1], 1.0, -1.0).astype(np.float32)  # noqa: E731
    rng = np.random.default_rng(seed)
    fit = rng.permutation(len(x_train))[:max_fit]
    x_fit = jnp.asarray(np.asarray(x_train)[fit], jnp.float32)
    y_fit = jnp.asarray(sign(np.asarray(y_train)[fit]))
    x_v, y_v = jnp.asarray(x_val, jnp.float32), jnp.asarray(sign(y_val))
    start = time.perf_counter()
    theta = jnp.array([0.0, np.log(resolve_gamma("scale", np.asarray(x_train)))], jnp.float32)
    opt = optax.adam(learning_rate)
    state = opt.init(theta)
    loss_and_grad = jax.jit(jax.value_and_grad(_validation_loss))
    best, best_loss, losses = theta, np.inf, []
    for _ in range(steps):
        loss, grad = loss_and_grad(theta, x_fit, y_fit, x_v, y_v)
        losses.append(float(loss))
        if float(loss) < best_loss:
            best, best_loss = theta, float(loss)
        updates, state = opt.update(grad, state)
        theta = jnp.clip(optax.apply_updates(theta, updates), -8.0, 8.0)
    return TuneResult(float(np.exp(best[0])), float(np.exp(best[1])), np.array(losses),
                      time.perf_counter() - start)
