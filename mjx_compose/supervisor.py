"""The supervisor of PAPER.md section V: controllers bid for one figure every step.

Each step (`Supervisor.step`):
  1. a bid starts when a user command arrived, the active controller reported success
     (post-conditions hold) or failure (expected performance broke), or only the default
     controller is active;
  2. every controller whose pre-condition margin is positive is eligible; voluntary
     controllers are eligible only while the user has asked for them;
  3. the highest priority wins (a requested controller gets `command_boost` on top),
     `default` when nobody is eligible; a new winner starts from fresh memory; after a
     success a sustaining controller (`Controller.sustains`, e.g. balance) stays eligible;
  4. the loop guard: a controller that fails within `guard_seconds` of winning may not
     bid again for `guard_cooldown` seconds.

The controllers are the same objects the batched sampler runs. Each controller has its
own jitted `tick`: it reads the sensors, evaluates every manual pre-condition and runs that
controller's `act`, `post` and `expected`, and the bid itself (who is eligible and who
would win, from per-controller scores the host keeps: priority, boost, loop-guard and
voluntary bars), so a step costs one call and the host only acts on the answer. With
learned pre-conditions (SVMs on the sampler's feature vector) a second program,
`_learned_bid`, evaluates them and bids instead (`LearnedBank`); it runs when a bid is
due, and for the other steps when their margins are read (`Record.resolve`). A tick
takes two float32 vectors (the sensed MjData fields; qpos, qvel, the host's head and the
controller's memory) and returns one (its results and the new memory), each small enough (`SMALL_BUFFER`) that
XLA runs the program on the calling thread: on the CPU, per-call argument conversion,
kernel launches and thread hand-offs, not arithmetic, are most of what a program this
small costs.
A learned margin replaces the manual one only within the region its training data
covered (`SupervisorConfig.domain_limit`). Physics is MuJoCo C (`mj_step`), driven by the same PD
servos and joint-limit springs as the MJX sampler (`physics.pd_torque`,
`physics.limit_spring_torque`); both backends read identical sensors (`sensors.read`).

Every step is recorded (`Record`): each controller's margin, priority and eligibility,
the winner, and the figure's state; events (commands, transitions, guard) go to a log.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
from typing import Callable, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import mujoco
from jax.flatten_util import ravel_pytree
import numpy as np

from mjx_compose import fused, physics, sensors as sensing
from mjx_compose.controller import Controller
from mjx_compose.errors import UserError
from mjx_compose.model import Model
from mjx_compose.sampler import features

MarginFn = Callable  # (sensors, state) -> margin (> 0: pre-conditions hold)


@dataclasses.dataclass(frozen=True)
class SupervisorConfig:
    command_boost: float = 100.0  # priority added to a controller the user asked for
    command_timeout: float = 3.0  # s a request waits for its controller's pre-conditions
    guard_seconds: float = 0.05  # failing this soon after winning trips the loop guard
    guard_cooldown: float = 0.5  # s the guarded controller sits out
    domain_limit: float = 6.0  # learned margins count within this many std of the data;
    # outside it the controller's manual pre-condition answers


def default_config() -> SupervisorConfig:
    return SupervisorConfig()


class UserCommand(NamedTuple):
    time: float
    controller: str


def parse_command(text: str) -> UserCommand:
    """'2.0:sit' -> UserCommand(2.0, 'sit')."""
    match = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*:\s*([A-Za-z_][\w-]*)\s*", text)
    if not match:
        raise UserError(f"malformed command {text!r}; expected TIME:CONTROLLER, e.g. 2.0:sit")
    return UserCommand(float(match.group(1)), match.group(2))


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


def _input_sizes(mj: mujoco.MjModel, n: int, memory_size: int) -> tuple[list[int], list[int]]:
    return [mj.nsensordata, 3, 3, 3], [mj.nq, mj.nv, 1, 1, 1, n, memory_size]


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
                 memory_size: int):
        sensed = _sensed_views(data, pelvis_body)
        self.views = [*sensed, data.qpos, data.qvel, head.values]
        self.buffer = np.empty(sum(v.size for v in self.views) + memory_size, np.float32)
        split = sum(v.size for v in sensed)
        self.sensed, self.state = self.buffer[:split], self.buffer[split:]

    def __call__(self, memory: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        np.concatenate([*self.views, memory], out=self.buffer, casting="same_kind")
        return self.sensed, self.state


def unpack_input(mj: mujoco.MjModel, sensed: jax.Array, flat_state: jax.Array, n: int,
                 memory_size: int) -> TickInput:
    sensed_sizes, state_sizes = _input_sizes(mj, n, memory_size)
    sensordata, qfrc_constraint, qacc, force = jnp.split(sensed, np.cumsum(sensed_sizes)[:-1])
    (qpos, qvel, time, time_active, reset, scores,
     memory) = jnp.split(flat_state, np.cumsum(state_sizes)[:-1])
    mj_state = MjState(sensordata, qfrc_constraint, qacc, force[None])
    return TickInput(mj_state, physics.State(qpos, qvel, time[0]), time_active[0],
                     reset[0] > 0.5, scores, memory)


def _actuated_view(qfrc: np.ndarray, dofs: np.ndarray):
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
_SENSED_SHAPES = {"com_pos": (3,), "com_margin": (), "support": (8, 2), "support_valid": (8,),
                  "contacts": (len(sensing.Contacts._fields),)}


def _pack(decision, ctrl, springs, state: physics.State, obs: sensing.Sensors,
          memory) -> jax.Array:
    # The support points lie on the ground: their heights (0) are left out.
    parts = [*decision, ctrl, springs, state.time, state.qpos, obs.com_pos, obs.com_margin,
             obs.support_vertices[:, :2], obs.support_valid, jnp.stack(list(obs.contacts)),
             memory]
    return jnp.concatenate([jnp.ravel(jnp.asarray(p, jnp.float32)) for p in parts])


@functools.cache
def tick_layout(n: int, nu: int, nq: int) -> dict[str, slice]:
    """Where each field sits in the tick's output vector (`_pack`'s order; the
    controller's memory follows from `layout["memory"].start`)."""
    sizes = {"margins": n, "eligible": n, "winner": 1, "ok": 1, "done": 1, "ctrl": nu,
             "springs": nu, "time": 1, "qpos": nq,
             **{k: int(np.prod(shape)) for k, shape in _SENSED_SHAPES.items()}}
    ends = np.cumsum(list(sizes.values()))
    layout = {k: slice(int(e - size), int(e)) for (k, size), e in zip(sizes.items(), ends)}
    layout["memory"] = slice(int(ends[-1]), None)
    return layout


def _unpack(flat: np.ndarray, decision: np.ndarray, layout: dict[str, slice]) -> TickOut:
    return TickOut(decision[layout["margins"]].copy(), decision[layout["eligible"]] > 0.5,
                   int(decision[layout["winner"]][0]), bool(flat[layout["ok"]][0] > 0.5),
                   bool(flat[layout["done"]][0] > 0.5), flat[layout["ctrl"]],
                   flat[layout["springs"]], flat[layout["memory"]])


def decide(index: int, default_index: int, sustains: bool, margins, scores, ok, done):
    """The bid, as the tick computes it for active controller `index`: who is eligible
    (pre-conditions hold and the host's score is not -inf; the active controller not after
    it failed, and always after it succeeded if it `sustains`), and who wins (highest
    score, ties to the controller listed first, `default_index` when nobody is eligible).
    Unrolled over the handful of controllers: on the CPU every reduction is a kernel."""
    allowed = (margins > 0) & (scores > -jnp.inf)
    is_self = np.arange(margins.shape[0]) == index
    own = (done & ok & sustains) | (fused.any(allowed & is_self) & ok)
    eligible = jnp.where(is_self, own, allowed)
    winner, best = jnp.int32(default_index), jnp.float32(-jnp.inf)
    for i in range(margins.shape[0]):
        better = eligible[i] & (scores[i] > best)
        winner, best = jnp.where(better, i, winner), jnp.where(better, scores[i], best)
    return margins, eligible, winner, ok, done


class Event(NamedTuple):
    time: float
    kind: str  # "command", "transition", "guard", "request-expired", "diverged"
    text: str


@dataclasses.dataclass
class Record:
    """What happened each step: the tick's output (time, qpos and the sensed fields, at
    `layout`), the margins and eligibility the bid saw, whether a bid ran, and who was
    active after it."""

    names: list
    priorities: np.ndarray  # (n,)
    layout: dict  # where each field sits in a tick's output (`tick_layout`)
    ticks: list = dataclasses.field(default_factory=list)  # each step's tick output
    decisions: list = dataclasses.field(default_factory=list)  # its margins and bid (the
    # tick's output itself, or the learned bid's; None until `resolve`d)
    bid: list = dataclasses.field(default_factory=list)  # a bid ran this step
    active: list = dataclasses.field(default_factory=list)  # winner's index
    events: list = dataclasses.field(default_factory=list)
    # With learned pre-conditions the learned bid runs on-line only when a bid is due; the
    # other steps keep its input here (step -> handover) until someone reads their margins.
    pending: dict = dataclasses.field(default_factory=dict)
    learned_bid: Callable | None = None  # handover -> decision vector
    learned: tuple = ()  # the controllers whose pre-conditions are learned

    def __len__(self) -> int:
        return len(self.ticks)

    def resolve(self) -> None:
        """Runs the learned bid of every step that skipped it on-line (the same compiled
        program, so the margins are those the step would have seen)."""
        for i, handover in self.pending.items():
            self.decisions[i] = np.asarray(self.learned_bid(handover))
        self.pending.clear()

    def _stacked_ticks(self) -> np.ndarray:
        """(steps, fields) the tick outputs without their memory."""
        width = self.layout["memory"].start
        return np.asarray([t[:width] for t in self.ticks], np.float32).reshape(-1, width)

    def tick_arrays(self) -> dict[str, np.ndarray]:
        """What the ticks alone hold: time, active, and the manual margins (the physical
        tests; learned pre-conditions replace some of them in `arrays()["margin"]`)."""
        ticks, layout = self._stacked_ticks(), self.layout
        return {"time": ticks[:, layout["time"].start].astype(np.float64),
                "active": np.asarray(self.active, np.int64),
                "manual_margin": ticks[:, layout["margins"]]}

    def arrays(self) -> dict[str, np.ndarray]:
        """Per-step arrays: the decisions (time, margin, eligible, bid, active), the manual
        margins, qpos, and the sensed com_pos (3,), com_margin, support (8, 3) ground
        points, support_valid (8,) and contacts (11,) flags."""
        self.resolve()
        layout, ticks = self.layout, self._stacked_ticks()
        decided = layout["winner"].stop
        decisions = np.asarray([d[:decided] for d in self.decisions], np.float32
                               ).reshape(-1, decided)
        out = {"time": ticks[:, layout["time"].start].astype(np.float64),
               "margin": decisions[:, layout["margins"]],
               "eligible": decisions[:, layout["eligible"]] > 0.5,
               "bid": np.asarray(self.bid, bool), "active": np.asarray(self.active, np.int64),
               "manual_margin": ticks[:, layout["margins"]], "qpos": ticks[:, layout["qpos"]]}
        for key, shape in _SENSED_SHAPES.items():
            values = ticks[:, layout[key]].reshape((len(ticks),) + shape)
            out[key] = values > 0.5 if key in ("support_valid", "contacts") else values
        out["support"] = np.pad(out["support"], ((0, 0), (0, 0), (0, 1)))  # on the ground
        return out

    def chain(self) -> list[dict]:
        """The sequence of active controllers: name, start and end time."""
        if not self.ticks:
            return []
        active, time = np.asarray(self.active), self.tick_arrays()["time"]
        starts = np.flatnonzero(np.r_[True, active[1:] != active[:-1]])
        ends = np.r_[starts[1:], len(active)]
        return [{"controller": self.names[active[s]], "start": round(float(time[s]), 3),
                 "end": round(float(time[e - 1]), 3)} for s, e in zip(starts, ends)]


def manual_margin(controller: Controller) -> MarginFn:
    return controller.pre


class LearnedBank:
    """Learned pre-conditions as margins of the sampler's feature vector `x`: each SVM's
    decision value minus its operating threshold (`values`), and whether `x` lies within
    `domain_limit` standard deviations of its training data in every feature (`inside`;
    outside, an RBF machine far from every sample says nothing about the controller).

    The two halves run in different programs. `inside` needs only small constants (one
    pair of bounds per machine), so it joins the tick. `values` holds the support vectors,
    far larger than `SMALL_BUFFER`: it runs in a program of its own, written to stay within
    the eight kernels that XLA's CPU runtime runs on the calling thread whatever their
    buffer sizes (the demo's two RBF machines and the bid take eight). For that the
    machines are evaluated together, their support vectors padded into one batch (padding
    weighted 0), with every sum written as a product."""

    def __init__(self, learned: Sequence, domain_limit: float):
        self.count = len(learned)
        self.bounds = [(np.asarray(m.feature_mean - domain_limit * m.feature_scale, np.float32),
                        np.asarray(m.feature_mean + domain_limit * m.feature_scale, np.float32))
                       for m in learned]
        width = max(len(m.dual_coef) for m in learned)
        points = np.zeros((self.count, width, learned[0].n_features), np.float32)
        weights = np.zeros((self.count * width, self.count), np.float32)  # m's coefficients
        for i, m in enumerate(learned):
            points[i, :len(m.dual_coef)] = m.support_vectors
            weights[i * width:i * width + len(m.dual_coef), i] = m.dual_coef
        stack = lambda key: np.asarray([getattr(m, key) for m in learned], np.float32)  # noqa
        kernel = lambda key: np.asarray([getattr(m.kernel, key) for m in learned],  # noqa
                                        np.float32)[:, None]
        self.mean, self.scale = stack("feature_mean"), stack("feature_scale")
        self.bias = np.asarray([m.intercept - m.threshold for m in learned], np.float32)
        self.gamma, self.coef0 = kernel("gamma"), kernel("coef0")
        kinds = np.asarray([m.kernel.kind for m in learned])[:, None]
        degrees = np.asarray([m.kernel.degree for m in learned])[:, None]
        self.rbf = kinds == "rbf"
        self.poly = {int(d): (kinds == "poly") & (degrees == d)
                     for d in np.unique(degrees[kinds == "poly"])}
        self.points, self.points_sq = points, np.sum(points * points, -1)
        self.weights = weights

    def inside(self, x) -> jax.Array:
        """(M,) bool: `x` within each machine's training region."""
        return jnp.stack([fused.all((x > lo) & (x < hi)) for lo, hi in self.bounds])

    def values(self, x) -> jax.Array:
        """(M,) each machine's decision value minus its threshold."""
        z = (jnp.asarray(x, jnp.float32) - self.mean) / self.scale  # (M, d)
        dot = jnp.einsum("msd,md->ms", self.points, z)
        k = dot  # linear
        for degree, rows in self.poly.items():
            k = jnp.where(rows, (self.gamma * dot + self.coef0) ** degree, k)
        if self.rbf.any():
            z_sq = jnp.einsum("md,md->m", z, z)[:, None]
            sq = jnp.maximum(self.points_sq - 2.0 * dot + z_sq, 0.0)
            k = jnp.where(self.rbf, jnp.exp(-self.gamma * sq), k)
        return k.reshape(-1) @ self.weights + self.bias


class Supervisor:
    """Drives one figure (MuJoCo C physics) with a set of bidding controllers.

    `preconditions` maps a controller name to a learned pre-condition (from
    `learning.precondition.load`); the others use their manual `pre`.
    """

    def __init__(self, model: Model, controllers: Sequence[Controller],
                 preconditions: dict | None = None, config: SupervisorConfig | None = None):
        self.model, self.config = model, config or default_config()
        self.controllers = list(controllers)
        self.names = [c.name for c in self.controllers]
        if "default" not in self.names:
            raise UserError("a supervisor needs a 'default' controller")
        if len(set(self.names)) != len(self.names):
            raise UserError(f"controller names repeat: {self.names}")
        preconditions = dict(preconditions or {})
        unknown = sorted(set(preconditions) - set(self.names))
        if unknown:
            raise UserError(f"learned pre-conditions for controllers not in this run: {unknown}")
        # Manual margins for every controller: they answer for a learned one outside the
        # region its training data covered.
        self.margin_fns = [manual_margin(c) for c in self.controllers]
        self.learned_slots = np.array([i for i, c in enumerate(self.controllers)
                                       if c.name in preconditions], np.int64)
        self._learned = LearnedBank(
            [preconditions[self.names[i]] for i in self.learned_slots],
            self.config.domain_limit) if preconditions else None
        self.default_index = self.names.index("default")
        self.priorities = np.array([c.priority for c in self.controllers], np.float64)
        self._voluntary = [bool(c.voluntary) for c in self.controllers]
        self._priorities = self.priorities.tolist()
        self._ticks: dict[int, Callable] = {}
        self._learned_bid = jax.jit(self._learned_bid_impl) if preconditions else None
        # Memories travel flattened inside the tick's input and output vectors. A
        # controller that wins starts from fresh memory (made inside its tick), so until
        # then a blank of the right size stands in.
        flat = [ravel_pytree(c.init_memory()) for c in self.controllers]
        self._unravel = [unravel for _, unravel in flat]
        self._blank_memory = [np.asarray(vector, np.float32) for vector, _ in flat]
        self._mj = mj = model.mj_model
        self.layout = tick_layout(len(self.names), mj.nu, mj.nq)
        self._ok_at, self._done_at, self._winner_at = (
            self.layout[k].start for k in ("ok", "done", "winner"))
        self._ctrl_at, self._springs_at, self._margins_at, self._memory_at = (
            self.layout[k] for k in ("ctrl", "springs", "margins", "memory"))

    # -- the compiled part -------------------------------------------------------------

    def _tick_impl(self, index: int, sensed, flat_state, bid: bool = True):
        """`bid=False` leaves the bid out (eligible all false, winner -1): to time it."""
        model, controller, unravel = self.model, self.controllers[index], self._unravel[index]
        tick = unpack_input(model.mj_model, sensed, flat_state, len(self.names),
                            len(self._blank_memory[index]))
        obs, state = sensing.read(model, tick.mj_state), tick.state
        margins = jnp.stack([jnp.asarray(f(obs, state), jnp.float32)
                             for f in self.margin_fns])  # learned slots: replaced below
        fresh = controller.init_memory(physics.joint_angles(model, state.qpos))
        memory = jax.tree.map(lambda a, b: jnp.where(tick.reset, a, b), fresh,
                              unravel(tick.memory))
        command, memory = controller.act(obs, state, memory, tick.time_active)
        ok = jnp.asarray(controller.expected(obs, state, memory), bool)
        done = jnp.asarray(controller.post(obs, state), bool)
        tau = physics.pd_torque(model, state.qpos, state.qvel, command)
        springs = physics.limit_spring_torque(model, state.qpos, state.qvel)
        decision = (decide(index, self.default_index, bool(controller.sustains), margins,
                           tick.scores, ok, done) if bid and self._learned is None else
                    (margins, jnp.zeros(len(self.names), bool), jnp.int32(-1), ok, done))
        vector = _pack(decision, tau, springs, state, obs, ravel_pytree(memory)[0])
        if self._learned is None:
            return vector
        # The learned margins, and the bid on them, are a second program (`_learned_bid`):
        # their support vectors are constants far larger than SMALL_BUFFER, and here they
        # would hand every kernel of the tick to XLA's thread pool.
        x = features(model, state, obs)
        flags = jnp.stack([ok, done, index, bool(controller.sustains)]).astype(jnp.float32)
        handover = jnp.concatenate([x, margins, tick.scores, flags,
                                    self._learned.inside(x).astype(jnp.float32)])
        return vector, handover

    def _learned_bid_impl(self, handover):
        """From a tick's handover: every margin (learned ones where their data reaches) and
        the bid on them, as the first `2n + 1` entries of a tick's output (`tick_layout`)."""
        n, count = len(self.names), self._learned.count
        width = handover.shape[0] - 2 * n - 4 - count
        x, margins, scores, flags, inside = jnp.split(
            handover, np.cumsum([width, n, n, 4]))
        learned, inside = self._learned.values(x), inside > 0.5
        slots = self.learned_slots
        margins = fused.set_at(margins, slots, jnp.where(inside, learned,
                                                         fused.take(margins, slots)))
        ok, done, sustains = flags[0] > 0.5, flags[1] > 0.5, flags[3] > 0.5
        margins, eligible, winner, _, _ = decide(flags[2], self.default_index, sustains,
                                                 margins, scores, ok, done)
        return jnp.concatenate([margins, eligible.astype(jnp.float32),
                                winner.astype(jnp.float32)[None]])

    def _tick(self, index: int):
        """Controller `index`'s compiled tick (compiled the first time it runs)."""
        if index not in self._ticks:
            self._ticks[index] = jax.jit(functools.partial(self._tick_impl, index))
        return self._ticks[index]

    def warm_up(self) -> None:
        """Compiles every controller's tick now, so that stepping is not interrupted
        (and timings not skewed) by a compile when a controller first wins."""
        for i in range(len(self.controllers)):
            self._call(i, True)

    # -- running -----------------------------------------------------------------------

    def reset(self, qpos, qvel, commands: Sequence[UserCommand] = (),
              only: str | None = None) -> None:
        """Places the figure at (qpos, qvel), with `default` active, and queues commands.
        `only`: that controller stays active throughout and no bids run (to test one)."""
        for command in commands:
            if command.controller not in self.names:
                raise UserError(f"command {command.time}:{command.controller}: unknown "
                                f"controller; this run has {', '.join(sorted(self.names))}")
        mj = self.model.mj_model
        if not hasattr(self, "data"):
            self._bind(mujoco.MjData(mj))
        # One MjData for every run, reset as a fresh one: a new one costs page faults.
        d = self.data
        mujoco.mj_resetData(mj, d)
        d.qpos[:], d.qvel[:] = qpos, qvel
        mujoco.mj_forward(mj, d)
        self._head.values[:] = 0.0
        self.only = None if only is None else self.names.index(only)
        self.active = self.default_index if only is None else self.only
        angles = jnp.asarray(np.asarray(qpos)[self.model.actuated_qpos], jnp.float32)
        self.memories = [m.copy() for m in self._blank_memory]
        self.set_memory(self.active, self.controllers[self.active].init_memory(angles))
        self.activated_at = 0.0
        self.barred_until = [0.0] * len(self.names)  # s; the loop guard's bars
        self.pending = sorted(commands)
        self.request: int | None = None
        self.request_time = 0.0
        self.force = np.zeros(3)
        self.diverged = False
        self.manual_margins = np.zeros(len(self.names), np.float32)  # the last step's
        self._update_scores(0.0)
        self.record = Record(self.names, self.priorities, self.layout,
                             learned_bid=self._learned_bid,
                             learned=tuple(self.names[i] for i in self.learned_slots))

    def _bind(self, data: mujoco.MjData) -> None:
        """Views of the MjData fields each step touches (attribute access costs a wrapper),
        and the tick input packers that read them."""
        self.data = d = data
        self._head = InputHead.blank(len(self.names))
        self._pack_input = [InputPacker(d, self.model.pelvis_body, self._head, len(m))
                            for m in self._blank_memory]
        self._qpos, self._qvel, self._ctrl = d.qpos, d.qvel, d.ctrl
        self._springs = _actuated_view(d.qfrc_applied, self.model.actuated_dofs)
        self._pelvis_force = d.xfrc_applied[self.model.pelvis_body, :3]
        self._bad_qacc = d.warning[mujoco.mjtWarning.mjWARN_BADQACC]

    @property
    def margins(self) -> np.ndarray:
        """The last step's margins, learned ones where they apply (zeros before a step).
        With learned pre-conditions, reading them runs that step's learned bid if the
        step skipped it; `manual_margins` costs nothing."""
        record = self.record
        if not record.ticks:
            return np.zeros(len(self.names), np.float32)
        if record.decisions[-1] is None:
            record.resolve()
        return record.decisions[-1][self._margins_at]

    @property
    def scores(self) -> np.ndarray:
        """Each controller's bid score now: its priority, plus `command_boost` if the user
        asked for it; -inf while it may not bid (barred by the loop guard, or voluntary and
        not asked for)."""
        return self._head.values[3:]

    def _update_scores(self, time: float) -> None:
        request, boost = self.request, self.config.command_boost
        scores = self._head.values[3:]
        for i, (priority, barred, voluntary) in enumerate(
                zip(self._priorities, self.barred_until, self._voluntary)):
            allowed = barred <= time and (i == request or not voluntary)
            scores[i] = priority + (boost if i == request else 0.0) if allowed else -math.inf
        upcoming = [b for b in self.barred_until if b > time]
        self._scores_until = min(upcoming) if upcoming else math.inf  # a bar then expires

    def _tick_vector(self, active: int, reset: bool):
        """Runs controller `active`'s tick on the current MjData. Returns its output, which
        carries its new memory (not yet stored), and with learned pre-conditions the
        handover for `_learned_bid` (else None)."""
        head = self._head.values
        head[0] = time = self.data.time
        head[1], head[2] = time - self.activated_at, reset
        tick = self._ticks.get(active) or self._tick(active)
        out = tick(*self._pack_input[active](self.memories[active]))
        if self._learned is None:
            return np.asarray(out), None
        return np.asarray(out[0]), out[1]

    def _decision(self, out: np.ndarray, handover) -> np.ndarray:
        """The vector holding the step's margins, eligibility and winner."""
        return out if handover is None else np.asarray(self._learned_bid(handover))

    def _call(self, active: int, reset: bool) -> TickOut:
        out, handover = self._tick_vector(active, reset)
        return _unpack(out, self._decision(out, handover), self.layout)

    def memory(self, index: int):
        """Controller `index`'s stored memory as its pytree (e.g. `FSMMemory`)."""
        return self._unravel[index](jnp.asarray(self.memories[index]))

    def set_memory(self, index: int, memory) -> None:
        self.memories[index] = np.asarray(ravel_pytree(memory)[0], np.float32)

    def _log(self, kind: str, text: str) -> None:
        self.record.events.append(Event(round(float(self.data.time), 4), kind, text))

    def _take_commands(self, time: float) -> bool:
        arrived = False
        while self.pending and self.pending[0].time <= time + 1e-9:
            command = self.pending.pop(0)
            self.request, self.request_time = self.names.index(command.controller), time
            self._log("command", f"user asks for {command.controller}")
            arrived = True
        if self.request is not None and time - self.request_time > self.config.command_timeout:
            self._log("request-expired", f"{self.names[self.request]} never became eligible")
            self.request = None
            self._update_scores(time)
        if arrived:
            self._update_scores(time)
        return arrived

    def _clear_request(self, time: float) -> None:
        self.request = None
        self._update_scores(time)

    def step(self) -> None:
        """One supervisor step: act, bid if needed, advance the physics by dt.

        The tick has already decided the bid (`decide`); the host only bids (takes its
        winner) when a user command arrived, the active controller succeeded or failed,
        or only the default controller is active."""
        time, active = self.data.time, self.active
        force_bid = (self.pending or self.request is not None) and self._take_commands(time)
        if time >= self._scores_until:
            self._update_scores(time)
        out, handover = self._tick_vector(active, False)
        failed, done = out[self._ok_at] < 0.5, out[self._done_at] > 0.5
        bid = (force_bid or failed or done or active == self.default_index) \
            and self.only is None
        # The learned bid (its own program) runs only when its answer is used now.
        decision = self._decision(out, handover) if bid or handover is None else None
        if bid:
            if failed and time - self.activated_at <= self.config.guard_seconds:
                self.barred_until[active] = time + self.config.guard_cooldown
                self._log("guard", f"{self.names[active]} failed right after winning; "
                          f"barred for {self.config.guard_cooldown:.2f} s")
                self._update_scores(time)
            winner = int(decision[self._winner_at])
            if winner != active:
                reason = ("command" if force_bid else "failure" if failed
                          else "success" if done else "bid")
                self._log("transition", f"{self.names[active]} -> {self.names[winner]} "
                          f"({reason})")
                if self.request is not None and active == self.request:
                    self._clear_request(time)
                self.active, self.activated_at = winner, time
                out = self._tick_vector(winner, True)[0]
            elif (done or failed) and self.request == active:
                self._clear_request(time)
        self.memories[self.active] = out[self._memory_at]
        self._ctrl[:] = out[self._ctrl_at]
        self._springs[:] = out[self._springs_at]
        self._pelvis_force[:] = self.force  # the only force applied
        self.manual_margins = out[self._margins_at]
        record = self.record
        if decision is None:
            record.pending[len(record.ticks)] = handover
        record.ticks.append(out)
        record.decisions.append(decision)
        record.bid.append(bid)
        record.active.append(self.active)
        mujoco.mj_step(self._mj, self.data)
        # NaN fails every comparison, so these also catch NaN and inf.
        qvel, qpos = self._qvel, self._qpos
        if not (qvel.dot(qvel) < 1e8 and qpos.dot(qpos) < 1e8) or self._bad_qacc.number > 0:
            self.diverged = True
            self._log("diverged", "the simulation diverged (NaN or exploding state)")

    def run(self, seconds: float, push=None, progress=None) -> Record:
        """Steps for `seconds`. `push(time) -> force (3,)` gives the pelvis force per step."""
        steps = int(round(seconds / self.model.dt))
        for _ in range(steps):
            self.force = np.zeros(3) if push is None else np.asarray(push(self.data.time))
            self.step()
            if progress is not None:
                progress.update(1)
            if self.diverged:
                break
        return self.record
