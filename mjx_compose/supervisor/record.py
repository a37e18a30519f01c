"""`Record`: what happened each step of a supervisor run, for the Rerun view and tests."""

from __future__ import annotations

import dataclasses
from typing import Callable, NamedTuple

import numpy as np

from mjx_compose.supervisor.packing import SENSED_SHAPES, eligible_flags


class Event(NamedTuple):
    time: float
    kind: str  # "command", "transition", "guard", "refused", "diverged"
    text: str


@dataclasses.dataclass
class Record:
    """What happened each step: the tick's output (time, qpos and the sensed fields, at
    `layout`), the margins and eligibility the bid saw, whether a bid ran, and who was
    active after it.

    With a `window` (steps), a run of any length holds at most twice that many steps:
    once `2 * window` are held, the oldest `window` go to `on_flush(arrays, first_step)`
    (the `arrays()` of those steps, e.g. to stream a recording) and are dropped. The chain
    of active controllers and the events cover the whole run either way."""

    names: list
    priorities: np.ndarray  # (n,)
    layout: dict  # where each field sits in a tick's output (`tick_layout`)
    ticks: list = dataclasses.field(default_factory=list)  # each held step's tick output
    decisions: list = dataclasses.field(default_factory=list)  # its margins and bid (the
    # tick's output itself, or the learned bid's; None until `resolve`d)
    bid: list = dataclasses.field(default_factory=list)  # a bid ran this step
    active: list = dataclasses.field(default_factory=list)  # winner's index
    events: list = dataclasses.field(default_factory=list)
    # With learned pre-conditions the learned bid runs on-line only when a bid is due; the
    # other steps keep its input here (held step -> handover) until their margins are read.
    pending: dict = dataclasses.field(default_factory=dict)
    learned_bid: Callable | None = None  # handover -> decision vector
    learned: tuple = ()  # the controllers whose pre-conditions are learned
    window: int | None = None  # steps held in memory at least; None: every step
    on_flush: Callable | None = None  # (arrays, first_step) for the steps let go
    flushed: int = 0  # steps let go
    segments: list = dataclasses.field(default_factory=list)  # [active, start s, end s]

    def __len__(self) -> int:
        """Steps recorded, held or let go."""
        return self.flushed + len(self.ticks)

    def append(self, tick: np.ndarray, decision, bid: bool, active: int, time: float,
               handover=None) -> None:
        """Records one step (`decision` None: the learned bid of `handover` is pending)."""
        if decision is None:
            self.pending[len(self.ticks)] = handover
        self.ticks.append(tick)
        self.decisions.append(decision)
        self.bid.append(bid)
        self.active.append(active)
        last = self.segments[-1] if self.segments else None
        if last is not None and last[0] == active:
            last[2] = time
        else:
            self.segments.append([active, time, time])
        if self.window is not None and len(self.ticks) >= 2 * self.window:
            self.flush(self.window)

    def flush(self, count: int | None = None) -> None:
        """Lets the oldest `count` held steps go (all by default), handing their arrays to
        `on_flush` first."""
        count = len(self.ticks) if count is None else min(count, len(self.ticks))
        if count == 0:
            return
        for i in [i for i in self.pending if i < count]:
            self.decisions[i] = np.asarray(self.learned_bid(self.pending.pop(i)))
        if self.on_flush is not None:
            self.on_flush(self._arrays(slice(0, count)), self.flushed)
        for held in (self.ticks, self.decisions, self.bid, self.active):
            del held[:count]
        self.pending = {i - count: h for i, h in self.pending.items()}
        self.flushed += count

    def resolve(self) -> None:
        """Runs the learned bid of every held step that skipped it on-line (the same
        compiled program, so the margins are those the step would have seen)."""
        for i, handover in self.pending.items():
            self.decisions[i] = np.asarray(self.learned_bid(handover))
        self.pending.clear()

    def _stacked_ticks(self, steps: slice = slice(None)) -> np.ndarray:
        """(steps, fields) the tick outputs without their memory."""
        width = self.layout["memory"].start
        return np.asarray([t[:width] for t in self.ticks[steps]], np.float32).reshape(-1, width)

    def tick_arrays(self) -> dict[str, np.ndarray]:
        """What the ticks alone hold: time, active, and the manual margins (the physical
        tests; learned pre-conditions replace some of them in `arrays()["margin"]`)."""
        ticks, layout = self._stacked_ticks(), self.layout
        return {"time": ticks[:, layout["time"].start].astype(np.float64),
                "active": np.asarray(self.active, np.int64),
                "manual_margin": ticks[:, layout["margins"]]}

    def arrays(self) -> dict[str, np.ndarray]:
        """Per held step: the decisions (time, margin, eligible, bid, active), the manual
        margins, qpos, and the sensed com_pos (3,), com_margin, support (8, 3) ground
        points, support_valid (8,) and contacts (11,) flags."""
        self.resolve()
        return self._arrays(slice(None))

    def _arrays(self, steps: slice) -> dict[str, np.ndarray]:
        layout, ticks = self.layout, self._stacked_ticks(steps)
        decided = layout["winner"].stop
        decisions = np.asarray([d[:decided] for d in self.decisions[steps]], np.float32
                               ).reshape(-1, decided)
        out = {"time": ticks[:, layout["time"].start].astype(np.float64),
               "margin": decisions[:, layout["margins"]],
               "eligible": eligible_flags(decisions[:, layout["eligible"]],
                                          layout["margins"].stop),
               "bid": np.asarray(self.bid[steps], bool),
               "active": np.asarray(self.active[steps], np.int64),
               "manual_margin": ticks[:, layout["margins"]], "qpos": ticks[:, layout["qpos"]]}
        for key, shape in SENSED_SHAPES.items():
            values = ticks[:, layout[key]].reshape((len(ticks),) + shape)
            out[key] = values > 0.5 if key in ("support_valid", "contacts") else values
        out["support"] = np.pad(out["support"], ((0, 0), (0, 0), (0, 1)))  # on the ground
        return out

    def chain(self) -> list[dict]:
        """The sequence of active controllers over the whole run: name, start and end
        time (of its first and last step)."""
        return [{"controller": self.names[a], "start": round(float(start), 3),
                 "end": round(float(end), 3)} for a, start, end in self.segments]
