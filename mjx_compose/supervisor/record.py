"""`Record`: what happened each step of a supervisor run, for the Rerun view and tests."""

from __future__ import annotations

import dataclasses
from typing import Callable, NamedTuple

import numpy as np

from mjx_compose.supervisor.packing import SENSED_SHAPES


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
        for key, shape in SENSED_SHAPES.items():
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
