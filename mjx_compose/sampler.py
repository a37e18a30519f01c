"""Batched pre-condition sampler (PAPER.md section IV).

For each sample: start at the controller's nominal state; for `perturb_seconds` push the
pelvis COM with a force of random magnitude (uniform in [0, max_force] N) and random
direction (uniform on the sphere; on the circle of the sagittal x-z plane for the planar
robot) while the PD servos track the controller's nominal targets plus uniform random
offsets (+-`max_target_offset` rad); then run the controller from the resulting state
until its post-conditions have held for `settle_seconds` (success, +1), its expected
performance fails (failure, -1) or `time_limit` seconds pass (failure, -1). A state with
NaN, infinities or exploding velocities is `diverged` and gets no label.

Sample i's randomness is `fold_in(PRNGKey(seed), i)`: a sample does not depend on the
chunk it was computed in, so an interrupted run resumes to the same bits.

Batches are split over every device JAX sees (`shard_map` over a 1-D device mesh):
both host CPU cores here, every GPU of a machine, or every device of every host under
`jax.distributed` (see README). Each device leaves its time loop as soon as all of its
own rollouts are done.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from mjx_compose import physics, sensors as sensing
from mjx_compose.controller import Controller
from mjx_compose.errors import UserError
from mjx_compose.model import Model
from mjx_compose.rollout import controller_step, initial_memory

RUNNING, SUCCESS, FAILURE, DIVERGED = 0, 1, 2, 3


@dataclass(frozen=True)
class SamplerConfig:
    perturb_seconds: float = 0.3
    max_force: float = 250.0  # N
    max_target_offset: float = 0.15  # rad
    time_limit: float = 4.0  # s of controller rollout
    settle_seconds: float = 0.25  # post-conditions must hold this long
    chunk_size: int = 512  # samples per compiled call and per shard file

    def validate(self) -> None:
        for name in ("perturb_seconds", "max_force", "max_target_offset"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise UserError(f"{name} must be a non-negative finite number, got {value}")
        for name in ("time_limit", "settle_seconds"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise UserError(f"{name} must be a positive finite number, got {value}")
        if self.chunk_size < 1:
            raise UserError(f"chunk_size must be at least 1, got {self.chunk_size}")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def default_config() -> SamplerConfig:
    return SamplerConfig()


class Batch(NamedTuple):
    """What the sampler returns for a batch of sample indices."""

    index: np.ndarray  # (b,) global sample index
    x: np.ndarray  # (b, d) features of the start state the controller saw
    outcome: np.ndarray  # (b,) SUCCESS / FAILURE / DIVERGED (RUNNING never escapes)
    steps: np.ndarray  # (b,) controller steps until the outcome
    force: np.ndarray  # (b, 3) perturbation force, N


def feature_names(model: Model) -> list[str]:
    """Generalized positions (without the horizontal root position), velocities, and
    sensor features: COM offset from the support centre, COM velocity, support margin, up."""
    mj = model.mj_model
    drop = {0} if model.planar else {0, 1}
    if model.planar:
        qpos_names = [n for i, n in enumerate(model.dof_names) if i not in drop]
    else:
        qpos_names = ["root_z", "root_qw", "root_qx", "root_qy", "root_qz"] + model.dof_names[6:]
    assert len(qpos_names) == mj.nq - len(drop)
    return ([f"qpos:{n}" for n in qpos_names] + [f"qvel:{n}" for n in model.dof_names]
            + ["com_offset_x", "com_offset_y", "com_vel_x", "com_vel_y", "com_vel_z",
               "com_margin", "up_x", "up_y", "up_z"])


def features(model: Model, data, obs: sensing.Sensors) -> jax.Array:
    keep = np.arange(1 if model.planar else 2, model.mj_model.nq)
    valid = obs.support_valid
    centre = jnp.sum(jnp.where(valid[:, None], obs.support_vertices[:, :2], 0.0), 0)
    centre = jnp.where(jnp.any(valid), centre / jnp.maximum(jnp.sum(valid), 1), obs.com_pos[:2])
    return jnp.concatenate([data.qpos[keep], data.qvel, obs.com_pos[:2] - centre,
                            obs.com_vel, obs.com_margin[None], obs.up])


def random_perturbation(model: Model, config: SamplerConfig, key):
    k_dir, k_mag, k_off = jax.random.split(key, 3)
    if model.planar:
        angle = jax.random.uniform(k_dir, (), minval=-jnp.pi, maxval=jnp.pi)
        direction = jnp.array([jnp.cos(angle), 0.0, jnp.sin(angle)])
    else:
        v = jax.random.normal(k_dir, (3,))
        direction = v / jnp.maximum(jnp.linalg.norm(v), 1e-6)
    force = direction * jax.random.uniform(k_mag, (), maxval=config.max_force)
    offset = jax.random.uniform(k_off, (model.nu,), minval=-config.max_target_offset,
                                maxval=config.max_target_offset)
    return force.astype(jnp.float32), offset.astype(jnp.float32)


class _World(NamedTuple):
    data: object
    memory: object
    outcome: jax.Array
    settled: jax.Array  # consecutive steps with post-conditions holding
    steps: jax.Array


class Sampler:
    """Compiled sampler for one (model, controller, config); reuse it across chunks."""

    def __init__(self, model: Model, controller: Controller, config: SamplerConfig,
                 seed: int, devices=None):
        config.validate()
        nominal = controller.nominal_state(model)
        if nominal is None:
            raise UserError(f"controller {controller.name!r} has no nominal state to sample from")
        self.model, self.controller, self.config, self.seed = model, controller, config, seed
        self.devices = list(devices or jax.devices())
        self.mesh = Mesh(np.array(self.devices), ("batch",))
        self.nominal = tuple(np.asarray(a, np.float32) for a in nominal)
        self.perturb_steps = int(round(config.perturb_seconds / model.dt))
        self.max_steps = int(round(config.time_limit / model.dt))
        self.settle_steps = max(1, int(round(config.settle_seconds / model.dt)))
        self._nominal_command = self._command_at_nominal()
        self._run = self._compile()

    def _command_at_nominal(self) -> physics.Command:
        data = physics.make_data(self.model, *self.nominal)
        obs = sensing.read(self.model, data)
        memory = initial_memory(self.controller, data)
        command, _ = self.controller.act(obs, physics.state_of(data), memory, 0.0)
        return jax.tree.map(np.asarray, command)

    def padded_size(self, n: int) -> int:
        per = len(self.devices)
        return -(-n // per) * per

    # -- the per-sample program -------------------------------------------------
    def _start(self, index):
        model, config = self.model, self.config
        key = jax.random.fold_in(jax.random.PRNGKey(self.seed), index)
        force, offset = random_perturbation(model, config, key)
        cmd = self._nominal_command
        command = physics.Command(jnp.asarray(cmd.target) + offset, jnp.asarray(cmd.kp),
                                  jnp.asarray(cmd.kd), jnp.asarray(cmd.feedforward))
        data = physics.make_data(model, *self.nominal)

        def push(_, d):
            return physics.control_step(model, d, command, force)

        data = jax.lax.fori_loop(0, self.perturb_steps, push, data)
        data = data.replace(time=jnp.zeros_like(data.time))
        obs = sensing.read(model, data)
        return data, features(model, data, obs), force

    def _advance(self, world: _World) -> _World:
        model, ctrl = self.model, self.controller
        running = world.outcome == RUNNING
        data, memory, obs = controller_step(model, ctrl, world.data, world.memory,
                                            world.data.time)
        state = physics.state_of(world.data)
        settled = jnp.where(ctrl.post(obs, state), world.settled + 1, 0)
        failed = ~ctrl.expected(obs, state, memory)
        steps = world.steps + 1
        outcome = jnp.select(
            [~physics.is_finite(data), settled >= self.settle_steps, failed,
             steps >= self.max_steps],
            [DIVERGED, SUCCESS, FAILURE, FAILURE], RUNNING)
        keep = lambda new, old: jax.tree.map(  # noqa: E731
            lambda a, b: jnp.where(running, a, b), new, old)
        return _World(keep(data, world.data), keep(memory, world.memory),
                      jnp.where(running, outcome, world.outcome),
                      jnp.where(running, settled, world.settled),
                      jnp.where(running, steps, world.steps))

    def _local_batch(self, index):
        data, x, force = jax.vmap(self._start)(index)
        memory = jax.vmap(lambda d: initial_memory(self.controller, d))(data)
        finite = jax.vmap(physics.is_finite)(data)
        outcome = jnp.where(finite, RUNNING, DIVERGED).astype(jnp.int32)
        zeros = jnp.zeros(index.shape, jnp.int32)
        world = _World(data, memory, outcome, zeros, zeros)
        world = jax.lax.while_loop(lambda w: jnp.any(w.outcome == RUNNING),
                                   jax.vmap(self._advance), world)
        return x, world.outcome, world.steps, force

    def _compile(self):
        spec = PartitionSpec("batch")
        # check_vma=False: MJX's solver mixes per-device and replicated values in lax.cond.
        mapped = jax.shard_map(self._local_batch, mesh=self.mesh, in_specs=spec,
                               out_specs=(spec, spec, spec, spec), check_vma=False)
        return jax.jit(mapped)

    def run(self, indices: np.ndarray) -> Batch:
        """Samples the given global indices (padded to the chunk size and device count)."""
        indices = np.asarray(indices, np.int64)
        # Every call has the chunk's shape, so one compiled program serves them all.
        size = self.padded_size(max(len(indices), self.config.chunk_size))
        padded = np.resize(indices, size).astype(np.int32)
        sharding = NamedSharding(self.mesh, PartitionSpec("batch"))
        global_index = jax.make_array_from_callback(padded.shape, sharding,
                                                    lambda idx: padded[idx])
        x, outcome, steps, force = self._run(global_index)
        x, outcome, steps, force = (_gather(a)[: len(indices)] for a in (x, outcome, steps, force))
        return Batch(indices, x.astype(np.float32), outcome.astype(np.int8),
                     steps.astype(np.int32), force.astype(np.float32))


def _gather(array) -> np.ndarray:
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        return np.asarray(multihost_utils.process_allgather(array, tiled=True))
    return np.asarray(array)


@functools.cache
def _cached_sampler(model: Model, controller: Controller, config: SamplerConfig, seed: int):
    return Sampler(model, controller, config, seed)


def sample(model: Model, controller: Controller, n: int, seed: int,
           config: SamplerConfig | None = None) -> Batch:
    """Samples `n` labelled starts in memory (the CLI's `sample` writes them to disk)."""
    if n < 1:
        raise UserError(f"n must be at least 1, got {n}")
    config = config or default_config()
    sampler = _cached_sampler(model, controller, config, seed)
    parts = [sampler.run(np.arange(s, min(s + config.chunk_size, n)))
             for s in range(0, n, config.chunk_size)]
    return Batch(*(np.concatenate(f) for f in zip(*parts)))
