"""A tick's input and output, packed as float32 vectors small enough (`SMALL_BUFFER`) that
XLA runs the tick on the calling thread: on the CPU, per-call argument conversion, kernel
launches and thread hand-offs, not arithmetic, are most of what a program this small costs."""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_compose import fused, physics, sensors as sensing


class MjState(NamedTuple):
    """The MjData fields the sensors read (the jitted tick's input): the sensor outputs,
    the root's first three rows of `qfrc_constraint` and `qacc` (its translations; all
    `sensors.read` takes from them), and the pelvis force as the only applied one (1, 3)."""

    sensordata: np.ndarray
    qfrc_constraint: np.ndarray
    qacc: np.ndarray
    xfrc_applied: np.ndarray


class TickInput(NamedTuple):
    """Everything a tick reads, unpacked inside the program from its two float32 vectors."""

    mj_state: MjState
    state: physics.State
    time_active: jax.Array  # s since the controller won
    reset: jax.Array  # start from fresh memory
    scores: jax.Array  # (n,) bid scores; -inf: may not bid now
    memory: jax.Array  # the controller's memory, flattened (`ravel_pytree`)
    terrain: jax.Array  # (rows, 3) the props' surfaces, padded (`terrain_input`); (0, 3) none


# A tick takes two vectors and returns one (two with learned pre-conditions), for the
# planar repertoire each at most this many float32s (tested). XLA's CPU runtime then runs
# the program's kernels one after another on the calling thread (it does when every buffer
# a kernel touches is at most 512 bytes) instead of handing them to its thread pool, which
# for kernels this small costs more than the kernels: a tick takes about a third less time.
# A bigger figure's tick is the same program, only slower.
SMALL_BUFFER = 128


def _sensed_views(data: mujoco.MjData, pelvis_body: int) -> list[np.ndarray]:
    """The MjData fields of `MjState`, as views (they follow the data as it steps)."""
    return [data.sensordata, data.qfrc_constraint[:3], data.qacc[:3],
            data.xfrc_applied[pelvis_body, :3]]


def _input_sizes(mj: mujoco.MjModel, n: int, memory_size: int, terrain_size: int = 0
                 ) -> tuple[list[int], list[int]]:
    return [mj.nsensordata, 3, 3, 3, terrain_size], [mj.nq, mj.nv, 1, 1, 1, n, memory_size]


TERRAIN_ROW_BLOCK = 4  # the terrain input pads to a multiple of this many surfaces


def terrain_input(terrain: np.ndarray) -> np.ndarray:
    """A model's terrain (k, 3) as the tick's input: flat, padded with surfaces that lie
    under no point (x from +inf to -inf) to a multiple of `TERRAIN_ROW_BLOCK` rows, so
    every scene with as many blocks of props shares one compiled tick; empty without props
    (the flat floor's tick reads no terrain)."""
    k = len(terrain)
    rows = -(-k // TERRAIN_ROW_BLOCK) * TERRAIN_ROW_BLOCK
    padded = np.tile(np.array([np.inf, -np.inf, 0.0], np.float32), (rows, 1))
    padded[:k] = terrain
    return padded.ravel()


class InputHead(NamedTuple):
    """The host's part of a tick's input, shared by every controller's packer: the time,
    the time since the active controller won, the reset flag, and each controller's bid
    score (`Supervisor.scores`)."""

    values: np.ndarray  # (3 + n,) float64

    @classmethod
    def blank(cls, n: int) -> "InputHead":
        return cls(np.zeros(3 + n))


class InputPacker:
    """Packs a controller's tick input into one float32 buffer, reused (the tick has
    returned before the next pack), and hands it over as the tick's two vectors: the
    sensed fields (`_sensed_views`) and the state (qpos, qvel, the shared head, and the
    controller's flat memory)."""

    def __init__(self, data: mujoco.MjData, pelvis_body: int, head: InputHead,
                 memory_size: int, terrain: np.ndarray | None = None):
        sensed = _sensed_views(data, pelvis_body)
        if terrain is not None and terrain.size:
            sensed.append(terrain)
        self.views = [*sensed, data.qpos, data.qvel, head.values]
        self.buffer = np.empty(sum(v.size for v in self.views) + memory_size, np.float32)
        split = sum(v.size for v in sensed)
        self.sensed, self.state = self.buffer[:split], self.buffer[split:]

    def __call__(self, memory: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        np.concatenate([*self.views, memory], out=self.buffer, casting="same_kind")
        return self.sensed, self.state


def unpack_input(mj: mujoco.MjModel, sensed: jax.Array, flat_state: jax.Array, n: int,
                 memory_size: int, terrain_size: int = 0) -> TickInput:
    sensed_sizes, state_sizes = _input_sizes(mj, n, memory_size, terrain_size)
    sensordata, qfrc_constraint, qacc, force, terrain = jnp.split(
        sensed, np.cumsum(sensed_sizes)[:-1])
    (qpos, qvel, time, time_active, reset, scores,
     memory) = jnp.split(flat_state, np.cumsum(state_sizes)[:-1])
    mj_state = MjState(sensordata, qfrc_constraint, qacc, force[None])
    return TickInput(mj_state, physics.State(qpos, qvel, time[0]), time_active[0],
                     reset[0] > 0.5, scores, memory, terrain.reshape(-1, 3))


def actuated_view(qfrc: np.ndarray, dofs: np.ndarray):
    """Where the actuated joints' torques go in `qfrc`: a view when they are contiguous."""
    if np.array_equal(dofs, np.arange(dofs[0], dofs[0] + len(dofs))):
        return qfrc[dofs[0]:dofs[0] + len(dofs)]
    return _Scattered(qfrc, dofs)


class _Scattered(NamedTuple):
    qfrc: np.ndarray
    dofs: np.ndarray

    def __setitem__(self, key, values) -> None:
        self.qfrc[self.dofs] = values


class TickOut(NamedTuple):
    """One tick's answer, unpacked on the host (for tests and tools; `Supervisor.step`
    reads the vector directly)."""

    margins: np.ndarray  # (n,) every controller's pre-condition margin
    eligible: np.ndarray  # (n,) bool: who may win a bid now
    winner: int  # who would win a bid now
    ok: bool  # the active controller's expected performance holds
    done: bool  # the active controller's post-conditions hold
    ctrl: np.ndarray  # PD torques
    springs: np.ndarray  # joint-limit spring torques on the actuated joints
    memory: np.ndarray  # the controller's new memory, flattened


# The tick's output vector: decisions first, then what the recording shows, then memory.
SENSED_SHAPES = {"com_pos": (3,), "com_margin": (), "support": (8, 2), "support_valid": (8,),
                  "contacts": (len(sensing.Contacts._fields),)}


def eligible_bits(eligible) -> jax.Array:
    """Who is eligible as one float: bit i set for controller i (exact for up to 24): the
    tick's output stays within `SMALL_BUFFER` however many controllers bid."""
    weights = jnp.asarray(2.0 ** np.arange(eligible.shape[0]), jnp.float32)
    return fused.sum(jnp.where(eligible, weights, 0.0))


def eligible_flags(bits: np.ndarray, n: int) -> np.ndarray:
    """`eligible_bits` undone: (..., 1) floats -> (..., n) bools."""
    codes = np.asarray(bits).astype(np.int64)
    return (codes & (1 << np.arange(n))) > 0


def pack_decision(margins, eligible, winner) -> list:
    """The first `2 + n` floats of a tick's output: margins, eligibility, winner."""
    return [margins, eligible_bits(eligible), winner]


def pack_output(decision, ctrl, springs, state: physics.State, obs: sensing.Sensors,
          memory) -> jax.Array:
    margins, eligible, winner, ok, done = decision
    # The support points lie on the ground: their heights (0) are left out.
    parts = [*pack_decision(margins, eligible, winner), ok, done, ctrl, springs, state.time,
             state.qpos, obs.com_pos, obs.com_margin,
             obs.support_vertices[:, :2], obs.support_valid, jnp.stack(list(obs.contacts)),
             memory]
    return jnp.concatenate([jnp.ravel(jnp.asarray(p, jnp.float32)) for p in parts])


@functools.cache
def tick_layout(n: int, nu: int, nq: int) -> dict[str, slice]:
    """Where each field sits in the tick's output vector (`pack_output`'s order; the
    controller's memory follows from `layout["memory"].start`)."""
    sizes = {"margins": n, "eligible": 1, "winner": 1, "ok": 1, "done": 1, "ctrl": nu,
             "springs": nu, "time": 1, "qpos": nq,
             **{k: int(np.prod(shape)) for k, shape in SENSED_SHAPES.items()}}
    ends = np.cumsum(list(sizes.values()))
    layout = {k: slice(int(e - size), int(e)) for (k, size), e in zip(sizes.items(), ends)}
    layout["memory"] = slice(int(ends[-1]), None)
    return layout


def unpack_output(flat: np.ndarray, decision: np.ndarray, layout: dict[str, slice]) -> TickOut:
    n = layout["margins"].stop
    return TickOut(decision[layout["margins"]].copy(),
                   eligible_flags(decision[layout["eligible"]], n)[0],
                   int(decision[layout["winner"]][0]), bool(flat[layout["ok"]][0] > 0.5),
                   bool(flat[layout["done"]][0] > 0.5), flat[layout["ctrl"]],
                   flat[layout["springs"]], flat[layout["memory"]])
