"""Shared, cached simulations: each compiled program is built once per test run.

The persistent JAX compilation cache (`MJX_COMPOSE_CACHE_DIR`, see README) makes a
second test run skip XLA compilation.
"""

from __future__ import annotations

import functools

import mjx_compose  # first: sets up JAX's devices and logging before JAX starts

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from controllers import make_controller
from mjx_compose.rollout import Push, simulate
from mjx_compose.sampler import compiler_options

BALANCE_SECONDS = 10.0
SMALL_PUSH_N = 80.0  # for 0.2 s: 16 N s, recovered by the ankle strategy
LARGE_PUSH_N = 500.0  # for 0.2 s: 100 N s, past what ankles can absorb
PUSH_START, PUSH_STOP = 1.0, 1.2
UNPUSHED, SMALL, LARGE, SIDEWAYS = 0, 1, 2, 3  # balance_runs' lanes


@functools.cache
def balance_runs(model_name: str):
    """Balance from its nominal state for 10 s, one program for every lane: unpushed, a
    small and a large push forward, and on the skeleton a small push to its left."""
    model = mjx_compose.load_model(model_name)
    ctrl = make_controller(model_name, "balance")
    qpos, qvel = ctrl.nominal_state(model)
    steps = int(BALANCE_SECONDS / model.dt)
    forward = [[0.0, 0.0, 0.0], [SMALL_PUSH_N, 0.0, 0.0], [LARGE_PUSH_N, 0.0, 0.0]]
    pushes = np.array(forward + ([] if model.planar else [[0.0, SMALL_PUSH_N, 0.0]]),
                      np.float32)

    @functools.partial(jax.jit, compiler_options=compiler_options(model))
    def run(push):
        def one(force):
            return simulate(model, ctrl, qpos, qvel, steps,
                            Push(force, jnp.float32(PUSH_START), jnp.float32(PUSH_STOP)))
        return jax.vmap(one)(push)

    return jax.device_get(run(jnp.asarray(pushes)))


@pytest.fixture(scope="session")
def planar():
    return mjx_compose.load_model("planar")


@pytest.fixture(scope="session")
def skeleton():
    return mjx_compose.load_model("skeleton")
