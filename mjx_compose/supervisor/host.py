"""`Supervisor`: the host loop that drives one figure (MuJoCo C physics) with bidding
controllers, one jitted tick per step (see the package docstring)."""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Callable, Sequence

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from jax.flatten_util import ravel_pytree

from mjx_compose import fused, physics, sensors as sensing
from mjx_compose.controller import Controller
from mjx_compose.errors import UserError
from mjx_compose.features import feature_names, features
from mjx_compose.model import Model
from mjx_compose.supervisor.bidding import decide, manual_margin
from mjx_compose.supervisor.commands import STOP, UserCommand
from mjx_compose.supervisor.config import SupervisorConfig, default_config
from mjx_compose.supervisor.learned import machine_value, make_bank
from mjx_compose.supervisor.packing import (InputHead, InputPacker, TickOut, actuated_view,
                                            pack_decision, pack_output, terrain_input,
                                            tick_layout, unpack_input, unpack_output)
from mjx_compose.supervisor.record import Event, Record


_SHARED: dict[tuple, dict] = {}
_SHARED_LIMIT = 8


def _shared_programs(model: Model, controllers, preconditions: dict, config, terrain_size: int
                     ) -> dict:
    """The compiled ticks (and learned bid) that every supervisor of the same figure,
    controllers, learned pre-conditions, config and terrain size shares: the props come in
    as input, so a new scene costs no tracing or compiling. The programs belong to the first
    such supervisor, which they keep alive; at most `_SHARED_LIMIT` sets are kept."""
    key = (model.name, terrain_size, tuple(map(id, controllers)),
           tuple((name, id(p)) for name, p in sorted(preconditions.items())), repr(config))
    if key not in _SHARED and len(_SHARED) >= _SHARED_LIMIT:
        _SHARED.pop(next(iter(_SHARED)))
    return _SHARED.setdefault(key, {"ticks": {}})


class Supervisor:
    """Drives one figure (MuJoCo C physics) with a set of bidding controllers.

    `preconditions` maps a controller name to a learned pre-condition (from
    `learning.precondition.load`); the others use their manual `pre`. Where the state lies
    outside a learned pre-condition's data, `config.outside_data` says who answers: the
    manual pre-condition, or nobody (the controller is not eligible).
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
        self._learned = make_bank(
            [preconditions[self.names[i]] for i in self.learned_slots],
            self.config.domain_limit) if preconditions else None
        self.default_index = self.names.index("default")
        self.priorities = np.array([c.priority for c in self.controllers], np.float64)
        self._voluntary = [bool(c.voluntary) for c in self.controllers]
        self._sustains = [bool(c.sustains) for c in self.controllers]
        self._priorities = self.priorities.tolist()
        self._terrain = terrain_input(model.terrain)
        shared = _shared_programs(model, self.controllers, preconditions, self.config,
                                  len(self._terrain))
        self._ticks: dict[int, Callable] = shared["ticks"]
        if preconditions and "learned_bid" not in shared:
            shared["learned_bid"] = jax.jit(self._learned_bid_impl)
            shared["machines"] = [jax.jit(functools.partial(self._machine_impl, i))
                                  for i in range(self._learned.count)]
        self._learned_bid, self._machines = shared.get("learned_bid"), shared.get("machines")
        slots = {int(c): i for i, c in enumerate(self.learned_slots)}
        self._slot_of = [slots.get(c) for c in range(len(self.names))]
        self._outside_manual = self.config.outside_data == "manual"
        self._handover_at = len(feature_names(model))  # the features come first
        self._bid_order: dict[bytes, list[int]] = {}  # scores -> candidates by score
        # Memories travel flattened inside the tick's input and output vectors. A
        # controller that wins starts from fresh memory (made inside its tick), so until
        # then a blank of the right size stands in.
        flat = [ravel_pytree(c.init_memory()) for c in self.controllers]
        self._unravel = [unravel for _, unravel in flat]
        self._blank_memory = [np.asarray(vector, np.float32) for vector, _ in flat]
        self._mj = mj = model.mj_model
        self.layout = tick_layout(len(self.names), mj.nu, mj.nq)
        self._ok_at, self._done_at, self._winner_at, self._time_at = (
            self.layout[k].start for k in ("ok", "done", "winner", "time"))
        self._ctrl_at, self._springs_at, self._margins_at, self._memory_at = (
            self.layout[k] for k in ("ctrl", "springs", "margins", "memory"))

    # -- the compiled part -------------------------------------------------------------

    def _tick_impl(self, index: int, sensed, flat_state, bid: bool = True):
        """`bid=False` leaves the bid out (eligible all false, winner -1): to time it."""
        model, controller, unravel = self.model, self.controllers[index], self._unravel[index]
        tick = unpack_input(model.mj_model, sensed, flat_state, len(self.names),
                            len(self._blank_memory[index]), len(self._terrain))
        if len(self._terrain):  # the props come in as input: one program serves every scene
            model = dataclasses.replace(model, terrain=tick.terrain)
        obs, state = sensing.read(model, tick.mj_state), tick.state
        margins = jnp.stack([jnp.asarray(f(obs, state), jnp.float32)
                             for f in self.margin_fns])  # learned slots: replaced below
        fresh = controller.init_memory(physics.joint_angles(model, state.qpos))
        memory = jax.tree.map(lambda a, b: jnp.where(tick.reset, a, b), fresh,
                              unravel(tick.memory))
        command, memory = controller.act(obs, state, memory, tick.time_active)
        ok = jnp.asarray(controller.expected(obs, state, memory), bool)
        done = jnp.asarray(controller.post(obs, state, memory), bool)
        tau = physics.pd_torque(model, state.qpos, state.qvel, command)
        springs = physics.limit_spring_torque(model, state.qpos, state.qvel)
        decision = (decide(index, self.default_index, bool(controller.sustains), margins,
                           tick.scores, ok, done) if bid and self._learned is None else
                    (margins, jnp.zeros(len(self.names), bool), jnp.int32(-1), ok, done))
        vector = pack_output(decision, tau, springs, state, obs, ravel_pytree(memory)[0])
        if self._learned is None:
            return vector
        # The learned margins are programs of their own, one per machine (`_machines`):
        # their support vectors are constants far larger than SMALL_BUFFER, and here they
        # would hand every kernel of the tick to XLA's thread pool.
        x = features(model, state, obs)
        flags = jnp.stack([ok, done, index, bool(controller.sustains)]).astype(jnp.float32)
        handover = jnp.concatenate([x, margins, tick.scores, flags,
                                    self._learned.inside(x).astype(jnp.float32)])
        return vector, handover

    def _learned_bid_impl(self, handover, learned):
        """From a tick's handover and every learned machine's margin there: every margin
        (learned ones where their data reaches) and the bid on them, as the first `n + 2`
        entries of a tick's output (`tick_layout`)."""
        n = len(self.names)
        _, margins, scores, flags, inside = jnp.split(
            handover, self._handover_at + np.cumsum([0, n, n, 4]))
        inside, slots = inside > 0.5, self.learned_slots
        outside = (fused.take(margins, slots) if self.config.outside_data == "manual"
                   else jnp.full(len(slots), -1.0, jnp.float32))
        margins = fused.set_at(margins, slots, jnp.where(inside, learned, outside))
        ok, done, sustains = flags[0] > 0.5, flags[1] > 0.5, flags[3] > 0.5
        margins, eligible, winner, _, _ = decide(flags[2], self.default_index, sustains,
                                                 margins, scores, ok, done)
        return jnp.concatenate([jnp.ravel(jnp.asarray(p, jnp.float32))
                                for p in pack_decision(margins, eligible, winner)])

    def _machine_impl(self, slot: int, handover):
        """Learned machine `slot`'s margin at a tick's handover: its own program, a chain
        of a few kernels, which XLA runs on the calling thread."""
        return machine_value(self._learned, slot)(handover[:self._handover_at])

    def _learned_winner(self, handover) -> int:
        """The learned bid's winner (the same as `_learned_decision`'s), evaluating only
        the machines that can still win: the controllers in order of score (ties to the
        one listed first), each learned machine only when its data reaches the state and
        no controller with a higher score is eligible. While balance holds the figure
        that is one machine of twelve. The rules are `decide`'s."""
        values = np.asarray(handover)
        n, at = len(self.names), self._handover_at
        margins, scores = values[at:at + n], values[at + n:at + 2 * n]
        flags, inside = values[at + 2 * n:at + 2 * n + 4], values[at + 2 * n + 4:]
        ok, done, active, sustains = flags[0] > 0.5, flags[1] > 0.5, int(flags[2]), flags[3] > 0.5
        key = scores.tobytes()
        order = self._bid_order.get(key)
        if order is None:  # the scores change only when a command, a bar or a win does
            order = [int(c) for c in np.argsort(-scores, kind="stable") if scores[c] > -np.inf]
            if len(self._bid_order) > 64:
                self._bid_order.clear()
            self._bid_order[key] = order
        for c in order:
            own = c == active
            if own and done:
                if ok and sustains:
                    return c
                continue
            slot = self._slot_of[c]
            if slot is None:
                allowed = margins[c] > 0
            elif inside[slot] > 0.5:
                allowed = float(self._machines[slot](handover)) > 0
            else:
                allowed = self._outside_manual and margins[c] > 0
            if allowed and (ok or not own):
                return c
        return self.default_index

    def _learned_decision(self, handover) -> np.ndarray:
        """Every margin, learned ones from every machine, and the bid on them (the
        decision vector the record shows; its winner is `_learned_winner`'s)."""
        learned = np.array([self._machines[i](handover) for i in range(self._learned.count)],
                           np.float32)
        return np.asarray(self._learned_bid(handover, learned))

    def _tick(self, index: int):
        """Controller `index`'s compiled tick (compiled the first time it runs)."""
        if index not in self._ticks:
            self._ticks[index] = jax.jit(functools.partial(self._tick_impl, index))
        return self._ticks[index]

    def tick_programs(self) -> dict[str, tuple[Callable, tuple]]:
        """The active controller's compiled programs and their inputs at the current
        state, to time them: `tick`; with learned pre-conditions `learned_bid` (the bid as
        it runs on-line: the machines that can still win) and `learned_margins` (every
        machine and the bid on them, as the record shows them), else `tick_without_bid`
        (the tick compiled without `decide`). Calling them changes nothing."""
        index = self.active
        sensed, flat = (v.copy() for v in self._pack_input[index](self.memories[index]))
        tick = self._tick(index)
        programs = {"tick": (tick, (sensed, flat))}
        if self._learned is not None:
            handover = tick(sensed, flat)[1]
            programs["learned_bid"] = (self._learned_winner, (handover,))
            programs["learned_margins"] = (self._learned_decision, (handover,))
        else:
            without = jax.jit(functools.partial(self._tick_impl, index, bid=False))
            programs["tick_without_bid"] = (without, (sensed, flat))
        return programs

    def warm_up(self) -> None:
        """Compiles every controller's tick now, so that stepping is not interrupted
        (and timings not skewed) by a compile when a controller first wins."""
        for i in range(len(self.controllers)):
            self._call(i, True)

    # -- running -----------------------------------------------------------------------

    def reset(self, qpos, qvel, commands: Sequence[UserCommand] = (),
              only: str | None = None, record_window: int | None = None,
              on_flush: Callable | None = None) -> None:
        """Places the figure at (qpos, qvel), with `default` active, and queues commands.
        `only`: that controller stays active throughout and no bids run (to test one).
        `record_window`, `on_flush`: the record holds at most twice that many steps and
        hands older ones to `on_flush` (`Record`), so a run of any length fits in memory."""
        for command in commands:
            if command.controller not in self.names and command.controller != STOP:
                raise UserError(f"command {command.time}:{command.controller}: unknown "
                                f"controller; this run has {', '.join(sorted(self.names))} "
                                f"(and {STOP}, which stops the active controller)")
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
        self.post_holds = False  # the last step's: the active controller's post-conditions
        self._update_scores(0.0)
        self.record = Record(self.names, self.priorities, self.layout,
                             learned_bid=None if self._learned is None else self._learned_decision,
                             learned=tuple(self.names[i] for i in self.learned_slots),
                             window=record_window, on_flush=on_flush)

    def _bind(self, data: mujoco.MjData) -> None:
        """Views of the MjData fields each step touches (attribute access costs a wrapper),
        and the tick input packers that read them."""
        self.data = d = data
        self._head = InputHead.blank(len(self.names))
        self._pack_input = [InputPacker(d, self.model.pelvis_body, self._head, len(m),
                                        self._terrain) for m in self._blank_memory]
        self._qpos, self._qvel, self._ctrl = d.qpos, d.qvel, d.ctrl
        self._springs = actuated_view(d.qfrc_applied, self.model.actuated_dofs)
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
            # A voluntary controller that sustains (stand-to-sit keeps the figure seated)
            # stays in the bid while it is active, asked for or not.
            holding = i == self.active and self._sustains[i]
            allowed = barred <= time and (i == request or not voluntary or holding)
            scores[i] = priority + (boost if i == request else 0.0) if allowed else -math.inf
        upcoming = [b for b in self.barred_until if b > time]
        self._scores_until = min(upcoming) if upcoming else math.inf  # a bar then expires

    def _tick_vector(self, active: int, reset: bool):
        """Runs controller `active`'s tick on the current MjData. Returns its output, which
        carries its new memory (not yet stored), and with learned pre-conditions the
        handover for the learned bid (else None)."""
        head = self._head.values
        head[0] = time = self.data.time
        head[1], head[2] = time - self.activated_at, reset
        tick = self._ticks.get(active) or self._tick(active)
        out = tick(*self._pack_input[active](self.memories[active]))
        if self._learned is None:
            return np.asarray(out), None
        return np.asarray(out[0]), out[1]

    def _call(self, active: int, reset: bool) -> TickOut:
        out, handover = self._tick_vector(active, reset)
        if handover is None:
            return unpack_output(out, out, self.layout)
        return unpack_output(out, self._learned_decision(handover), self.layout)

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
            if command.controller == STOP:
                self._stop_active()
                continue
            self.request, self.request_time = self.names.index(command.controller), time
            self._log("command", f"user asks for {command.controller}")
            arrived = True
        if (self.request is not None and self.request != self.active
                and time - self.request_time > self.config.command_timeout):
            self._log("refused", f"{self.names[self.request]}: its pre-conditions did not "
                      f"hold within {self.config.command_timeout:g} s of the command")
            self.request = None
            self._update_scores(time)
        if arrived:
            self._update_scores(time)
        return arrived

    def _stop_active(self) -> None:
        name = self.names[self.active]
        stopped = self.controllers[self.active].stop(self.memory(self.active))
        if stopped is None:
            self._log("refused", f"stop: the active controller, {name}, does not stop on "
                      "command")
            return
        self.set_memory(self.active, stopped)
        self._log("command", f"user asks {name} to stop")

    def _clear_request(self, time: float) -> None:
        self.request = None
        self._update_scores(time)

    def step(self) -> None:
        """One supervisor step: act, bid if needed, advance the physics by dt.

        The tick has already decided the bid (`decide`); the host only bids (takes its
        winner) when a user command arrived or a request waits, the active controller
        succeeded or failed, or only the default controller is active. A request that
        cannot be met yet leaves the active controller in charge."""
        time, active = self.data.time, self.active
        force_bid = (self.pending or self.request is not None) and self._take_commands(time)
        if time >= self._scores_until:
            self._update_scores(time)
        out, handover = self._tick_vector(active, False)
        failed, done = out[self._ok_at] < 0.5, out[self._done_at] > 0.5
        # While a request waits, every step bids: the asked-for controller takes over as
        # soon as its pre-conditions hold, and only it may interrupt the active one.
        waiting = self.request is not None and self.request != active
        bid = (force_bid or waiting or failed or done or active == self.default_index) \
            and self.only is None
        # With learned pre-conditions the host bids, only when a bid is due, and asks the
        # machines only who wins; the record computes every margin when it is read.
        decision = out if handover is None else None
        if bid:
            winner = (int(out[self._winner_at]) if handover is None
                      else int(self._learned_winner(handover)))
            if failed and time - self.activated_at <= self.config.guard_seconds:
                self.barred_until[active] = time + self.config.guard_cooldown
                self._log("guard", f"{self.names[active]} failed right after winning; "
                          f"barred for {self.config.guard_cooldown:.2f} s")
                self._update_scores(time)
            if not (failed or done) and active != self.default_index and winner != self.request:
                winner = active
            if winner != active:
                reason = ("command" if force_bid or winner == self.request else "failure"
                          if failed else "success" if done else "bid")
                self._log("transition", f"{self.names[active]} -> {self.names[winner]} "
                          f"({reason})")
                if self.request is not None and active == self.request:
                    self._clear_request(time)
                self.active, self.activated_at = winner, time
                if self._voluntary[winner] or self._voluntary[active]:
                    self._update_scores(time)
                out = self._tick_vector(winner, True)[0]
            elif (done or failed) and self.request == active:
                self._clear_request(time)
        self.memories[self.active] = out[self._memory_at]
        self._ctrl[:] = out[self._ctrl_at]
        self._springs[:] = out[self._springs_at]
        self._pelvis_force[:] = self.force  # the only force applied
        self.manual_margins = out[self._margins_at]
        self.post_holds = bool(out[self._done_at] > 0.5)
        self.record.append(out, decision, bid, self.active, out[self._time_at], handover)
        mujoco.mj_step(self._mj, self.data)
        # NaN fails every comparison, so these also catch NaN and inf.
        qvel, qpos = self._qvel, self._qpos
        if not (qvel.dot(qvel) < 1e8 and qpos.dot(qpos) < 1e8) or self._bad_qacc.number > 0:
            self.diverged = True
            self._log("diverged", "the simulation diverged (NaN or exploding state)")

    def command(self, command: UserCommand) -> None:
        """Queues a user command while running (at `command.time`, or now if that passed)."""
        if command.controller not in self.names and command.controller != STOP:
            raise UserError(f"command {command.time}:{command.controller}: unknown controller")
        self.pending = sorted([*self.pending, command])

    def run(self, seconds: float, push=None, progress=None, on_step=None) -> Record:
        """Steps for `seconds`. `push(time) -> force (3,)` gives the pelvis force per step;
        `on_step(supervisor)` runs after each step (a scenario's own logic)."""
        steps = int(round(seconds / self.model.dt))
        for _ in range(steps):
            self.force = np.zeros(3) if push is None else np.asarray(push(self.data.time))
            self.step()
            if on_step is not None:
                on_step(self)
            if progress is not None:
                progress.update(1)
            if self.diverged:
                break
        return self.record
