"""Boundary-focused sampling: spend labelled samples where the current classifier is least
certain, instead of uniformly through the perturbation process (the paper wished for
samples near the boundary but could not know where it lay).

A sample's start state depends only on its index (`fold_in(seed, i)` and start `i mod k`),
and it is known after the short perturbation alone. So candidates are *screened* cheaply
(the perturbation and one control step: the sampler with `time_limit` one step), the
current SVM's margin is read at their start states, and only the candidates nearest its
boundary are labelled (the full rollout, up to `time_limit` seconds). Screened indices are
drawn from a range that uniform sampling never reaches, so both schemes can share one seed.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from mjx_compose.sampler import DIVERGED, SUCCESS, SamplerConfig, sampler_for

SCREEN_OFFSET = 1 << 28  # screened candidates' indices start here


class Labelled(NamedTuple):
    index: np.ndarray
    x: np.ndarray
    y: np.ndarray  # +1 / -1 (diverged samples dropped)
    screened: int  # candidates screened to choose them


def label(model, controller, indices, config: SamplerConfig, seed: int, starts) -> Labelled:
    sampler = sampler_for(model, controller, config.chunk_size)
    parts = [sampler.run(indices[lo:lo + config.chunk_size], config, seed, starts)
             for lo in range(0, len(indices), config.chunk_size)]
    outcome = np.concatenate([p.outcome for p in parts])
    kept = outcome != DIVERGED
    return Labelled(np.asarray(indices)[kept], np.concatenate([p.x for p in parts])[kept],
                    np.where(outcome[kept] == SUCCESS, 1, -1).astype(np.int8), 0)


def screen(model, controller, indices, config: SamplerConfig, seed: int, starts) -> np.ndarray:
    """The start states' features of `indices`, from the perturbation and one step."""
    quick = dataclasses.replace(config, time_limit=model.dt)
    sampler = sampler_for(model, controller, config.chunk_size)
    return np.concatenate([sampler.run(indices[lo:lo + config.chunk_size], quick, seed,
                                       starts).x
                           for lo in range(0, len(indices), config.chunk_size)])


def fit(x, y, C: float = 1.0):
    """The JAX RBF SVM on standardized features, as `learning.train` fits it; returns a
    decision function of unscaled features."""
    from learning.train import _scaling, make_classifier

    mean, scale = _scaling(x)
    clf = make_classifier("jax", "rbf", C, "scale", None)
    clf.fit((x - mean) / scale, y)
    return lambda z: clf.decision_function((z - mean) / scale)


def uniform(model, controller, budget: int, config, seed: int, starts) -> Labelled:
    return label(model, controller, np.arange(budget), config, seed, starts)


def boundary_focused(model, controller, budget: int, config, seed: int, starts,
                     first: int = 256, batch: int = 256, pool: int = 8,
                     checkpoints=()) -> tuple[Labelled, dict]:
    """`first` uniform samples, then rounds of `batch` labelled from `pool * batch`
    screened candidates nearest the current fit's boundary, until `budget`. Returns the
    samples and, per checkpoint budget, the samples labelled by then (a prefix)."""
    done = label(model, controller, np.arange(min(first, budget)), config, seed, starts)
    index, x, y, screened = list(done.index), [done.x], [done.y], 0
    next_candidate = SCREEN_OFFSET
    while len(index) < budget:
        decision = fit(np.concatenate(x), np.concatenate(y))
        candidates = np.arange(next_candidate, next_candidate + pool * batch)
        next_candidate += pool * batch
        z = screen(model, controller, candidates, config, seed, starts)
        screened += len(candidates)
        nearest = candidates[np.argsort(np.abs(decision(z)), kind="stable")]
        picked = label(model, controller, np.sort(nearest[:min(batch, budget - len(index))]),
                       config, seed, starts)
        index += list(picked.index)
        x.append(picked.x)
        y.append(picked.y)
    result = Labelled(np.asarray(index), np.concatenate(x), np.concatenate(y), screened)
    return result, {b: min(b, len(result.index)) for b in checkpoints}
