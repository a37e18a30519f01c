"""The bid of docs/paper.md (section V), as the tick computes it."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from mjx_compose import fused
from mjx_compose.controller import Controller

def decide(index: int, default_index: int, sustains: bool, margins, scores, ok, done):
    """The bid, as the tick computes it for active controller `index`: who is eligible
    (pre-conditions hold and the host's score is not -inf; the active controller not after
    it failed, after it succeeded always if it `sustains` and never if it does not: its
    work is done, whatever its pre-conditions say of its own end), and who wins (highest
    score, ties to the controller listed first, `default_index` when nobody is eligible).
    Unrolled over the handful of controllers: on the CPU every reduction is a kernel."""
    allowed = (margins > 0) & (scores > -jnp.inf)
    is_self = np.arange(margins.shape[0]) == index
    own = ok & ((done & sustains) | (~done & fused.any(allowed & is_self)))
    eligible = jnp.where(is_self, own, allowed)
    winner, best = jnp.int32(default_index), jnp.float32(-jnp.inf)
    for i in range(margins.shape[0]):
        better = eligible[i] & (scores[i] > best)
        winner, best = jnp.where(better, i, winner), jnp.where(better, scores[i], best)
    return margins, eligible, winner, ok, done


def manual_margin(controller: Controller):
    """(sensors, state) -> margin (> 0: the hand-written pre-conditions hold)."""
    return controller.pre
