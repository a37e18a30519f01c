"""Learned pre-conditions, as the supervisor sees them: a small protocol that a classifier
package (`learning/`) implements, so a new kind of classifier touches only that package.

A learned pre-condition is an object with `controller` (the name it was trained for) and
`margin_bank(learned, domain_limit)`, a classmethod-like hook that builds one `MarginBank`
for a list of pre-conditions of its own kind. A bank answers for the sampler's feature
vector `x` (`mjx_compose.features`): `values(x)`, each machine's margin (> 0: predicted to
succeed), and `inside(x)`, whether `x` lies in the region its training data covered;
outside it the controller's manual pre-condition answers. A bank may also offer
`value(i, x)`, machine `i`'s margin alone, which lets the bid evaluate only the machines
that can still win (`machine_value`). All are pure JAX functions. `inside` must use only
small constants: it joins the tick (`packing.SMALL_BUFFER`)."""

from __future__ import annotations

import functools
from typing import Callable, Protocol, Sequence

import jax
import jax.numpy as jnp
import numpy as np


class MarginBank(Protocol):
    count: int

    def inside(self, x) -> jax.Array:
        """(count,) bool: `x` within each machine's training region."""

    def values(self, x) -> jax.Array:
        """(count,) each machine's margin at `x`."""


def machine_value(bank: MarginBank, i: int) -> Callable:
    """x -> machine `i`'s margin: the bank's own `value` where it has one."""
    if hasattr(bank, "value"):
        return functools.partial(bank.value, i)
    return lambda x: bank.values(x)[i]


class _Concatenated:
    """Banks of several kinds of pre-condition, answering in the order they were given."""

    def __init__(self, banks: Sequence[MarginBank], order: np.ndarray):
        self.banks, self.count = list(banks), len(order)
        self.order = np.argsort(order)  # position of each original slot in the concatenation

    def inside(self, x) -> jax.Array:
        return jnp.concatenate([b.inside(x) for b in self.banks])[self.order]

    def values(self, x) -> jax.Array:
        return jnp.concatenate([b.values(x) for b in self.banks])[self.order]

    def value(self, i: int, x) -> jax.Array:
        position = int(self.order[i])
        for bank in self.banks:
            if position < bank.count:
                return machine_value(bank, position)(x)
            position -= bank.count
        raise IndexError(i)


def make_bank(learned: Sequence, domain_limit: float) -> MarginBank:
    """One bank for `learned` (in this order), grouped by kind of pre-condition."""
    groups: dict = {}
    for slot, pre in enumerate(learned):
        build = getattr(type(pre), "margin_bank", None)
        if build is None:
            raise TypeError(f"{type(pre).__name__} has no margin_bank(learned, domain_limit)")
        groups.setdefault(build, []).append(slot)
    if len(groups) == 1:
        return next(iter(groups))([*learned], domain_limit)
    banks = [build([learned[s] for s in slots], domain_limit) for build, slots in groups.items()]
    return _Concatenated(banks, np.concatenate(list(groups.values())))
