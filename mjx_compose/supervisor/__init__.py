"""The supervisor of docs/paper.md, section V: controllers bid for one figure every step.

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
learned pre-conditions (SVMs on the sampler's feature vector, a `learned.MarginBank`)
the host bids instead when a bid is due, calling each machine's own program only while
it can still win (in order of score, until one is eligible); the record evaluates every
machine, with the same programs, when its margins are read (`Record.resolve`). A tick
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

The package, one concept a module: `commands` (user commands), `config`, `packing` (the
tick's input and output vectors), `bidding` (the bid), `learned` (the protocol learned
pre-conditions implement), `record` (`Record`) and `host` (`Supervisor`, the loop).
"""

from mjx_compose.supervisor.bidding import decide, manual_margin
from mjx_compose.supervisor.commands import UserCommand, parse_command
from mjx_compose.supervisor.config import SupervisorConfig, default_config
from mjx_compose.supervisor.host import Supervisor
from mjx_compose.supervisor.learned import MarginBank, make_bank
from mjx_compose.supervisor.packing import SMALL_BUFFER, TickOut, tick_layout
from mjx_compose.supervisor.record import Event, Record

__all__ = ["Event", "MarginBank", "Record", "SMALL_BUFFER", "Supervisor", "SupervisorConfig",
           "TickOut", "UserCommand", "decide", "default_config", "make_bank", "manual_margin",
           "parse_command", "tick_layout"]
