"""Batched pre-condition sampler (docs/paper.md, section IV).

For each sample: start at the controller's nominal state (or, given a start set
(`mjx_compose.starts`), at its state `i % k`); for `perturb_seconds` (or a random time
from `min_perturb_seconds` up to it) push the pelvis COM
with a force of random magnitude (uniform in [min_force, max_force] N) and random
direction (uniform on the sphere; on the circle of the sagittal x-z plane for the planar
robot) while the PD servos track the targets the controller commands at the start state
(at the nominal state: its nominal targets) plus uniform random offsets
(+-`max_target_offset` rad); then run the controller from the resulting state
until its post-conditions have held for `settle_seconds` (success, +1), its expected
performance fails (failure, -1) or `time_limit` seconds pass (failure, -1); a controller
may declare its own settle time (`Controller.settle_seconds`). A state with
NaN, infinities or exploding velocities is `diverged` and gets no label.

Sample i's randomness is `fold_in(PRNGKey(seed), i)`: a sample does not depend on the
chunk it was computed in, so an interrupted run resumes to the same bits.

Batches are split over every device JAX sees (`shard_map` over a 1-D device mesh):
both host CPU cores here, every GPU of a machine, or every device of every host under
`jax.distributed` (see README). Each device leaves its time loop as soon as all of its
own rollouts are done. A chunk runs as a series of calls of at most a budget of control
steps each (about a second of wall time), so a caller hears how many samples have ended
while the chunk runs; the split never changes a bit.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from mjx_compose import physics, program_cache, sensors as sensing
from mjx_compose.controller import Controller
from mjx_compose.errors import UserError
from mjx_compose.features import feature_names, features  # noqa: F401 (re-exported)
from mjx_compose.model import Model, with_contacts
from mjx_compose.rollout import initial_memory
from mjx_compose.starts import START_CAPACITY, StartSet, check as check_starts

RUNNING, SUCCESS, FAILURE, DIVERGED = 0, 1, 2, 3


@dataclass(frozen=True)
class SamplerConfig:
    perturb_seconds: float = 0.3
    # With a value below perturb_seconds, each sample's perturbation lasts a random time
    # between the two (uniform): starts from a start set then keep, in part, the
    # velocities they were captured with. None: always perturb_seconds.
    min_perturb_seconds: float | None = None
    min_force: float = 0.0  # N
    max_force: float = 250.0  # N
    max_target_offset: float = 0.15  # rad
    time_limit: float = 4.0  # s of controller rollout
    settle_seconds: float = 0.25  # post-conditions must hold this long
    chunk_size: int = 2048  # samples per compiled call and per shard file

    def validate(self) -> None:
        """`UserError` naming the field and its command-line flag for a value out of range."""
        for name in ("perturb_seconds", "min_force", "max_force", "max_target_offset"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise UserError(f"{_flag(name)} must be a non-negative finite number, got {value}")
        for name in ("time_limit", "settle_seconds"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise UserError(f"{_flag(name)} must be a positive finite number, got {value}")
        low = self.min_perturb_seconds
        if low is not None and (not math.isfinite(low) or not 0 <= low <= self.perturb_seconds):
            raise UserError(f"{_flag('min_perturb_seconds')} must be between 0 and "
                            f"{_flag('perturb_seconds')} {self.perturb_seconds}, got {low}")
        if self.min_force > self.max_force:
            raise UserError(f"{_flag('min_force')} {self.min_force} exceeds "
                            f"{_flag('max_force')} {self.max_force}")
        if self.chunk_size < 1:
            raise UserError(f"{_flag('chunk_size')} must be at least 1, got {self.chunk_size}")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _flag(field: str) -> str:
    """A config field as `mjx-compose sample` spells it: `max_force (--max-force)`."""
    flag = {"max_target_offset": "max-offset"}.get(field, field.replace("_", "-"))
    return f"{field} (--{flag})"


def default_config() -> SamplerConfig:
    return SamplerConfig()


class Batch(NamedTuple):
    """What the sampler returns for a batch of sample indices."""

    index: np.ndarray  # (b,) global sample index
    x: np.ndarray  # (b, d) features of the start state the controller saw
    outcome: np.ndarray  # (b,) SUCCESS / FAILURE / DIVERGED (RUNNING never escapes)
    steps: np.ndarray  # (b,) controller steps until the outcome
    force: np.ndarray  # (b, 3) perturbation force, N


class Params(NamedTuple):
    """The run's numbers, passed as arrays so one compiled program serves every seed and bound."""

    seed: jax.Array
    min_force: jax.Array
    max_force: jax.Array
    max_target_offset: jax.Array
    perturb_steps: jax.Array
    min_perturb_steps: jax.Array
    max_steps: jax.Array
    settle_steps: jax.Array
    start_count: jax.Array  # states in the start set (the rest of its rows is padding)

    @staticmethod
    def of(config: SamplerConfig, seed: int, dt: float, start_count: int = 1) -> "Params":
        steps = lambda seconds: np.int32(round(seconds / dt))  # noqa: E731
        low = config.perturb_seconds if config.min_perturb_seconds is None \
            else config.min_perturb_seconds
        return Params(np.uint32(seed), np.float32(config.min_force), np.float32(config.max_force),
                      np.float32(config.max_target_offset), steps(config.perturb_seconds),
                      steps(low), steps(config.time_limit), np.maximum(steps(config.settle_seconds), 1),
                      np.int32(start_count))


def random_perturbation(model: Model, params: Params, key):
    k_dir, k_mag, k_off = jax.random.split(key, 3)
    if model.planar:
        angle = jax.random.uniform(k_dir, (), minval=-jnp.pi, maxval=jnp.pi)
        direction = jnp.array([jnp.cos(angle), 0.0, jnp.sin(angle)])
    else:
        v = jax.random.normal(k_dir, (3,))
        direction = v / jnp.maximum(jnp.linalg.norm(v), 1e-6)
    magnitude = jax.random.uniform(k_mag, (), minval=params.min_force, maxval=params.max_force)
    offset = params.max_target_offset * jax.random.uniform(k_off, (model.nu,), minval=-1.0,
                                                           maxval=1.0)
    # A key of its own, so that samples with a fixed duration keep their bits.
    span = params.perturb_steps - params.min_perturb_steps
    steps = params.min_perturb_steps + jax.random.randint(
        jax.random.fold_in(key, 3), (), 0, span + 1)
    return (direction * magnitude).astype(jnp.float32), offset.astype(jnp.float32), \
        steps.astype(jnp.int32)


class _Lanes(NamedTuple):
    """The figures being simulated on one device; each lane runs one sample at a time."""

    data: object
    memory: object
    slot: jax.Array  # local sample slot the lane works on, -1 when idle
    step: jax.Array  # steps since the sample started (perturbation included)
    settled: jax.Array  # consecutive steps with the post-conditions holding
    force: jax.Array
    offset: jax.Array
    command: object  # the controller's command at the lane's start state (perturbation targets)
    perturb_steps: jax.Array  # how long this lane's perturbation lasts


class _Starts(NamedTuple):
    """Per start state, what a lane resets to: MJX data, fresh memory, first command."""

    data: object
    memory: object
    command: object


class _Results(NamedTuple):
    x: jax.Array
    outcome: jax.Array
    steps: jax.Array
    force: jax.Array


class _Carry(NamedTuple):
    """What a chunk carries from one call of the compiled program to the next."""

    lanes: _Lanes
    next_slot: jax.Array  # (1,): the device's next local sample slot to hand out
    results: _Results


class Sampler:
    """Compiled sampler for one (model, controller, chunk size); reuse it across chunks.

    Each device keeps `lanes_per_device` figures in flight; when a lane's sample ends,
    the lane resets to its next start state and takes the device's next sample, so the
    batch stays full however early individual rollouts end.
    """

    def __init__(self, model: Model, controller: Controller, chunk_size: int,
                 lanes_per_device: int = 64, devices=None, every_contact: bool = False):
        """`every_contact`: simulate every contact pair, not only the controller's
        `sampled_contacts`."""
        if controller.sampled_contacts is not None and not every_contact:
            model = with_contacts(model, tuple(controller.sampled_contacts))
        self.model, self.controller = model, controller
        self.devices = list(devices or jax.devices())
        self.mesh = Mesh(np.array(self.devices), ("batch",))
        self.batch_size = -(-chunk_size // len(self.devices)) * len(self.devices)
        self.lanes = min(lanes_per_device, self.batch_size // len(self.devices))
        self._jitted = self._compile()
        self._compiled = None

    # -- the per-device program -------------------------------------------------
    def _start(self, qpos, qvel) -> _Starts:
        data = physics.make_data(self.model, qpos, qvel)
        obs = sensing.read(self.model, data)
        memory = initial_memory(self.controller, data)
        command, _ = self.controller.act(obs, physics.state_of(data), memory, 0.0)
        return _Starts(data, memory, command)

    def _lane_step(self, params: Params, lane: _Lanes):
        """One control step of one lane. Returns the lane, its outcome (RUNNING until the
        sample ends), its control steps, and the features of the state it started from
        (meaningful where `at_start`: the perturbation has just ended)."""
        model, ctrl = self.model, self.controller
        active = lane.slot >= 0
        perturbing = lane.step < lane.perturb_steps
        at_start = lane.step == lane.perturb_steps
        data = lane.data
        memory = select_tree(at_start, initial_memory(ctrl, data), lane.memory)
        obs = sensing.read(model, data)
        state = physics.state_of(data)
        t_active = (lane.step - lane.perturb_steps) * model.dt
        if ctrl.stop_after is not None:
            memory = select_tree(t_active >= ctrl.stop_after, ctrl.stop(memory), memory)
        command, new_memory = ctrl.act(obs, state, memory, t_active)
        push_command = lane.command._replace(target=lane.command.target + lane.offset)
        command = select_tree(perturbing, push_command, command)
        force = jnp.where(perturbing, lane.force, 0.0)
        new_data = physics.control_step(model, data, command, force)

        in_control = ~perturbing
        settled = jnp.where(in_control & ctrl.post(obs, state, new_memory), lane.settled + 1, 0)
        failed = in_control & ~ctrl.expected(obs, state, new_memory)
        control_steps = lane.step + 1 - lane.perturb_steps
        outcome = jnp.select(
            [~physics.is_finite(new_data), settled >= params.settle_steps, failed,
             control_steps >= params.max_steps],
            [DIVERGED, SUCCESS, FAILURE, FAILURE], RUNNING)
        outcome = jnp.where(active, outcome, RUNNING)
        lane = lane._replace(data=new_data, memory=select_tree(perturbing, memory, new_memory),
                             step=lane.step + 1, settled=settled)
        return lane, outcome, jnp.maximum(control_steps, 0), features(model, data, obs), at_start

    def _refill(self, params: Params, starts: _Starts, lane: _Lanes, done, next_slot, index):
        """Lanes whose sample ended take the next samples, reset to their start states."""
        rank = jnp.cumsum(done) - 1
        samples = jnp.sum(index >= 0)  # padding (index -1) sits at the end and is skipped
        new_slot = jnp.where(next_slot + rank < samples, next_slot + rank, -1)
        slot = jnp.where(done, new_slot, lane.slot)
        sample = index[jnp.maximum(new_slot, 0)]
        keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(params.seed), i))(sample)
        force, offset, perturb_steps = jax.vmap(
            lambda k: random_perturbation(self.model, params, k))(keys)
        start = jax.tree.map(lambda a: a[jnp.maximum(sample, 0) % params.start_count], starts)
        reset = lambda fresh, old: jax.tree.map(  # noqa: E731
            lambda f, o: jnp.where(done.reshape((-1,) + (1,) * (o.ndim - 1)), f, o), fresh, old)
        return _Lanes(reset(start.data, lane.data), reset(start.memory, lane.memory), slot,
                      jnp.where(done, 0, lane.step), jnp.where(done, 0, lane.settled),
                      reset(force, lane.force), reset(offset, lane.offset),
                      reset(start.command, lane.command),
                      reset(perturb_steps, lane.perturb_steps)), next_slot + jnp.sum(done)

    def _local_begin(self, index, start_qpos, start_qvel, params: Params):
        """The start states, and the carry of a chunk whose lanes took their first samples."""
        n, lanes, d = index.shape[0], self.lanes, len(feature_names(self.model))
        starts = jax.vmap(self._start)(start_qpos, start_qvel)
        first = jax.tree.map(lambda a: jnp.broadcast_to(a[0], (lanes,) + a.shape[1:]), starts)
        results = _Results(jnp.zeros((n, d), jnp.float32), jnp.full((n,), RUNNING, jnp.int32),
                           jnp.zeros((n,), jnp.int32), jnp.zeros((n, 3), jnp.float32))
        idle = _Lanes(
            first.data, first.memory,
            jnp.full((lanes,), -1, jnp.int32), jnp.zeros((lanes,), jnp.int32),
            jnp.zeros((lanes,), jnp.int32), jnp.zeros((lanes, 3), jnp.float32),
            jnp.zeros((lanes, self.model.nu), jnp.float32), first.command,
            jnp.zeros((lanes,), jnp.int32))
        lane, next_slot = self._refill(params, starts, idle, jnp.ones((lanes,), bool),
                                       jnp.int32(0), index)
        return starts, _Carry(lane, next_slot[None], results)

    def _local_advance(self, starts: _Starts, carry: _Carry, index, params: Params, budget):
        """At most `budget` control steps of every lane. Returns the carry, whether a lane
        of any device is still busy, and how many of the chunk's samples have ended."""
        n = index.shape[0]
        step = jax.vmap(functools.partial(self._lane_step, params))

        def body(loop):
            i, lane, next_slot, results = loop
            slot = jnp.maximum(lane.slot, 0)
            new_lane, outcome, steps, x, at_start = step(lane)
            done = (outcome != RUNNING) & (lane.slot >= 0)
            write = lambda cond, arr, val: arr.at[  # noqa: E731
                jnp.where(cond, slot, n)].set(val, mode="drop")
            starting = at_start & (lane.slot >= 0)
            # Samples start and end on few steps: the writes and the refill, which touch
            # every lane's whole state, run only on those (the same bits either way).
            results = jax.lax.cond(jnp.any(starting), lambda r: r._replace(
                x=write(starting, r.x, x)), lambda r: r, results)
            results = jax.lax.cond(jnp.any(done), lambda r: r._replace(
                outcome=write(done, r.outcome, outcome), steps=write(done, r.steps, steps),
                force=write(done, r.force, lane.force)), lambda r: r, results)
            new_lane, next_slot = jax.lax.cond(
                jnp.any(done),
                lambda lane_, slot_: self._refill(params, starts, lane_, done, slot_, index),
                lambda lane_, slot_: (lane_, slot_), new_lane, next_slot)
            return i + 1, new_lane, next_slot, results

        _, lane, next_slot, results = jax.lax.while_loop(
            lambda loop: (loop[0] < budget) & jnp.any(loop[1].slot >= 0), body,
            (jnp.int32(0), carry.lanes, carry.next_slot[0], carry.results))
        busy = jax.lax.psum(jnp.any(lane.slot >= 0).astype(jnp.int32), "batch")
        ended = jax.lax.psum(jnp.sum(results.outcome != RUNNING, dtype=jnp.int32), "batch")
        return _Carry(lane, next_slot[None], results), busy, ended

    def _local_shapes(self):
        """The per-device start states and carry, as shapes."""
        mj, local = self.model.mj_model, self.batch_size // len(self.devices)
        params = Params.of(default_config(), 0, self.model.dt)
        return jax.eval_shape(
            self._local_begin, jax.ShapeDtypeStruct((local,), np.int32),
            jax.ShapeDtypeStruct((START_CAPACITY, mj.nq), np.float32),
            jax.ShapeDtypeStruct((START_CAPACITY, mj.nv), np.float32),
            Params(*(jax.ShapeDtypeStruct((), p.dtype) for p in params)))

    def _compile(self):
        """Two programs on flat arrays: `begin` (index, start qpos, start qvel, params) ->
        start-state leaves + carry leaves; `advance` (start-state leaves, carry leaves,
        index, params, budget) -> carry leaves, busy, ended. Every leaf is split over the
        devices along its leading axis; empty leaves (MJX keeps some) stay inside."""
        starts, carry = self._local_shapes()
        self._starts_leaves, self._carry_leaves = _FlatTree(starts), _FlatTree(carry)
        n_starts, n_carry = len(self._starts_leaves.kept), len(self._carry_leaves.kept)
        spec, whole, n_params = PartitionSpec("batch"), PartitionSpec(), len(Params._fields)

        def begin(index, qpos, qvel, *params):
            starts, carry = self._local_begin(index, qpos, qvel, Params(*params))
            return self._starts_leaves.flatten(starts) + self._carry_leaves.flatten(carry)

        def advance(*args):
            starts = self._starts_leaves.unflatten(args[:n_starts])
            carry = self._carry_leaves.unflatten(args[n_starts:n_starts + n_carry])
            index, params = args[n_starts + n_carry], Params(*args[-1 - n_params:-1])
            carry, busy, ended = self._local_advance(starts, carry, index, params, args[-1])
            return self._carry_leaves.flatten(carry) + (busy, ended)

        # check_vma=False: MJX's solver mixes per-device and replicated values in lax.cond.
        mapped_begin = jax.shard_map(begin, mesh=self.mesh,
                                     in_specs=(spec, whole, whole) + (whole,) * n_params,
                                     out_specs=(spec,) * (n_starts + n_carry), check_vma=False)
        mapped_advance = jax.shard_map(
            advance, mesh=self.mesh,
            in_specs=(spec,) * (n_starts + n_carry + 1) + (whole,) * (n_params + 1),
            out_specs=(spec,) * n_carry + (whole, whole), check_vma=False)
        return jax.jit(mapped_begin), jax.jit(mapped_advance)

    def prepare(self):
        """The compiled (begin, advance) programs: traced, or loaded from the program cache
        on a warm start."""
        if self._compiled is None:
            batch = NamedSharding(self.mesh, PartitionSpec("batch"))
            replicated = NamedSharding(self.mesh, PartitionSpec())
            devices = len(self.devices)
            params = [jax.ShapeDtypeStruct((), p.dtype, sharding=replicated)
                      for p in Params.of(default_config(), 0, self.model.dt)]
            index = jax.ShapeDtypeStruct((self.batch_size,), np.int32, sharding=batch)
            start_rows = [jax.ShapeDtypeStruct((START_CAPACITY, width), np.float32,
                                               sharding=replicated)
                          for width in (self.model.mj_model.nq, self.model.mj_model.nv)]
            split = lambda leaf: jax.ShapeDtypeStruct(  # noqa: E731
                (leaf.shape[0] * devices,) + leaf.shape[1:], leaf.dtype, sharding=batch)
            leaves = [split(leaf) for leaf in self._starts_leaves.kept + self._carry_leaves.kept]
            budget = jax.ShapeDtypeStruct((), np.int32, sharding=replicated)
            jit_begin, jit_advance = self._jitted
            n_starts = len(self._starts_leaves.kept)
            options = self._compiler_options()
            begin = program_cache.load_or_export(jit_begin, [index, *start_rows, *params],
                                                 self._program_key("sampler-begin"),
                                                 compiler_options=options)
            advance = program_cache.load_or_export(
                jit_advance, [*leaves, index, *params, budget], self._program_key("sampler-advance"),
                donate_argnums=tuple(range(n_starts, len(leaves))), compiler_options=options)
            self._compiled = begin, advance
        return self._compiled

    def _compiler_options(self) -> dict | None:
        return compiler_options(self.model, self.devices[0].platform)

    def _program_key(self, name: str) -> str:
        return program_cache.program_key(
            name, self.devices, model=self.model.xml_sha256,
            source=program_cache.program_digest(__name__, type(self.controller).__module__),
            controller=(type(self.controller).__name__, repr(self.controller.config)),
            batch_size=self.batch_size, lanes=self.lanes, start_capacity=START_CAPACITY)

    def run(self, indices: np.ndarray, config: SamplerConfig, seed: int,
            starts: StartSet | None = None, on_progress=None) -> Batch:
        """Samples the given global indices (at most one chunk) from `starts` (default: the
        controller's nominal state). The chunk is padded with index -1, which no lane
        takes, and the start set with copies of its first state, so one compiled program
        serves every call. `on_progress(ended)` hears, about every `PROGRESS_SECONDS`, how
        many of these samples have ended; how the work is split in time never changes a bit."""
        config.validate()
        starts = check_starts(StartSet.nominal(self.model, self.controller) if starts is None
                              else starts, self.model)
        indices = np.asarray(indices, np.int64)
        if len(indices) > self.batch_size:
            raise ValueError(f"{len(indices)} indices exceed the chunk size {self.batch_size}")
        # Spread a short chunk evenly over the devices, padding at the end of each block.
        devices = len(self.devices)
        block = self.batch_size // devices
        counts = [len(part) for part in np.array_split(indices, devices)]
        positions = np.concatenate([k * block + np.arange(c) for k, c in enumerate(counts)])
        padded = np.full(self.batch_size, -1, np.int32)
        padded[positions] = indices
        sharding = NamedSharding(self.mesh, PartitionSpec("batch"))
        global_index = jax.make_array_from_callback(padded.shape, sharding,
                                                    lambda idx: padded[idx])
        params = Params.of(effective_config(self.controller, config), seed, self.model.dt,
                           starts.count)
        pad = lambda a: np.concatenate(  # noqa: E731
            [a, np.repeat(a[:1], START_CAPACITY - len(a), axis=0)])
        begin, advance = self.prepare()
        leaves = begin(global_index, pad(starts.qpos), pad(starts.qvel), *params)
        n_starts = len(self._starts_leaves.kept)
        start_leaves, carry = leaves[:n_starts], leaves[n_starts:]
        budget = FIRST_BUDGET
        while True:
            began = time.perf_counter()
            *carry, busy, ended = advance(*start_leaves, *carry, global_index, *params,
                                          np.int32(budget))
            if on_progress is not None:
                on_progress(int(ended))
            if not int(busy):
                break
            budget = _next_budget(budget, time.perf_counter() - began)
        results = self._carry_leaves.unflatten(carry).results
        x, outcome, steps, force = (_gather(a)[positions] for a in results)
        return Batch(indices, x.astype(np.float32), outcome.astype(np.int8),
                     steps.astype(np.int32), force.astype(np.float32))


class _FlatTree:
    """A pytree's structure, flattened to its non-empty leaves and rebuilt from them."""

    def __init__(self, shapes):
        leaves, self.tree = jax.tree.flatten(shapes)
        self.shapes = leaves
        self.kept = [leaf for leaf in leaves if leaf.size]

    def flatten(self, tree) -> tuple:
        return tuple(leaf for leaf in jax.tree.leaves(tree) if leaf.size)

    def unflatten(self, kept):
        kept = iter(kept)
        return jax.tree.unflatten(self.tree, [
            next(kept) if shape.size else jnp.zeros(shape.shape, shape.dtype)
            for shape in self.shapes])


CPU_3D_COMPILER_OPTIONS = {"xla_cpu_use_fusion_emitters": False}
PROGRESS_SECONDS = 1.0  # wall time between progress reports within a chunk
FIRST_BUDGET = 64  # control steps of the first call of a chunk
MAX_BUDGET = 1 << 16


def compiler_options(model: Model, platform: str | None = None) -> dict | None:
    """XLA options for a program that steps `model` in MJX. XLA:CPU's fusion emitters
    build loop fusions from the chains of quaternion products in MJX's kinematics that
    take most of a 3D figure's step when the program runs on one device; its legacy
    emitters do not (docs/design.md). The planar figure has no such chains and keeps the
    default, as does every other platform."""
    platform = platform or jax.default_backend()
    if model.planar or platform != "cpu":
        return None
    return dict(CPU_3D_COMPILER_OPTIONS)


def _next_budget(budget: int, seconds: float) -> int:
    """The control steps of the next call, aiming at `PROGRESS_SECONDS` of wall time."""
    aim = budget * PROGRESS_SECONDS / max(seconds, 1e-3)
    return int(np.clip(aim, 1, min(MAX_BUDGET, 4 * budget)))


def effective_config(controller: Controller, config: SamplerConfig) -> SamplerConfig:
    """`config` with the controller's own `settle_seconds` and `time_limit`, where it
    declares them."""
    own = {k: getattr(controller, k) for k in ("settle_seconds", "time_limit")
           if getattr(controller, k) is not None}
    return dataclasses.replace(config, **own) if own else config


def select_tree(pred, on_true, on_false):
    return jax.tree.map(lambda a, b: jnp.where(pred, a, b), on_true, on_false)


def tile(tree, count: int):
    """The pytree repeated `count` times along a new leading axis."""
    return jax.tree.map(lambda a: jnp.broadcast_to(a, (count,) + a.shape), tree)


def _gather(array) -> np.ndarray:
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        return np.asarray(multihost_utils.process_allgather(array, tiled=True))
    return np.asarray(array)


@functools.cache
def sampler_for(model: Model, controller: Controller, chunk_size: int) -> Sampler:
    """One compiled sampler per (model, controller, chunk size), shared by every caller."""
    return Sampler(model, controller, chunk_size)


def release_samplers() -> None:
    """Frees every compiled sampler (`sampler_for`) and JAX's in-memory program caches.
    A compiled planar sampler holds about 3,700 memory mappings of machine code, and a
    Linux process may hold 65,530 (`vm.max_map_count`): a job that samples many
    controllers and scenes in one process (`learn`, `evaluate`) releases each sampler when
    done with it, or dies after about 17 ("LLVM ERROR: Unable to allocate section memory",
    or a segfault). A later `sampler_for` loads the program again from the disk cache."""
    sampler_for.cache_clear()
    jax.clear_caches()


def sample(model: Model, controller: Controller, n: int, seed: int,
           config: SamplerConfig | None = None, starts: StartSet | None = None) -> Batch:
    """Samples `n` labelled starts in memory (the CLI's `sample` writes them to disk),
    from `starts` (default: the controller's nominal state)."""
    if n < 1:
        raise UserError(f"n must be at least 1, got {n}")
    config = config or default_config()
    config.validate()
    sampler = sampler_for(model, controller, config.chunk_size)
    parts = [sampler.run(np.arange(s, min(s + config.chunk_size, n)), config, seed, starts)
             for s in range(0, n, config.chunk_size)]
    return Batch(*(np.concatenate(f) for f in zip(*parts)))
