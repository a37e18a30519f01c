"""Hand-over harvesting: the states in which a supervisor hands the figure to each
controller, captured from scenario runs, as start sets for the sampler.

At every moment a controller takes over, the state the bid saw is captured, and so are
the states `offsets` seconds before and after it (near misses: where the bid could have
handed over instead). Push recovery: run `seed` draws its push from band
`BANDS[seed % 3]`, so any run of consecutive seeds cycles through the bands, and a run
ends once balanced. The stunt (sit, rise, walk, plunge down stairs, get up; a layout
drawn from its seed) hands the figure to the voluntary controllers as well, and to the
automatic ones where they follow them; so, on a model without the stunt, does the chair
scenario (sit on and rise from a chair its seed draws). States captured among props are
moved into the scene their controller is sampled in that fits those props best
(`Controller.sample_scenes`, `mjx_compose.reframe`: a chair of the nearest seat height);
those with no place there are dropped.

Holds (`learn`'s harvest): while a sustaining controller keeps the figure after its
post-conditions hold (sit-to-crouch's squat, prone-to-kneel's kneel), waiting for the
next controller to bid, the supervisor could hand over at any moment: every `HOLD_EVERY`
s of such a hold (up to `HOLD_LIMIT` states) the state is also captured for each
automatic controller whose manual pre-conditions hold there. Under manual pre-conditions
a hold lasts a step; under learned ones it lasts as long as the next controller's learned
pre-condition says no, so these are the states a learned pre-condition misses.

Waits (`learn`'s harvest, too): while a user's command waits for its controller's
pre-conditions (the stunt asks for sit-to-crouch while the figure sits), every `HOLD_EVERY`
s (up to `HOLD_LIMIT` states) the state is captured for the asked-for controller where its
manual pre-conditions hold. Under manual pre-conditions such a command is granted at once;
under learned ones it waits, or is refused, where the learned pre-condition says no.
"""

from __future__ import annotations

import collections
from typing import NamedTuple, Sequence

import numpy as np

from controllers.registry import automatic_names
from mjx_compose.app.scenarios import PUSH_DURATION, PUSH_START
from mjx_compose.errors import UserError
from mjx_compose.model import load_model, with_scene
from mjx_compose.starts import StartSet
from mjx_compose.supervisor import Supervisor, SupervisorConfig

BANDS = ("small", "medium", "large")
HARVESTED_SCENARIOS = ("push-recovery", "stunt", "chair", "supine-rise", "kip")
# The states the evaluation labels: the hand-over and 50/100/200 ms either side.
EVALUATION_OFFSETS = (-0.2, -0.1, -0.05, 0.0, 0.05, 0.1, 0.2)
# For training starts: every 10 ms within 200 ms of a hand-over.
TRAINING_OFFSETS = tuple(np.round(np.arange(-0.2, 0.2001, 0.01), 3))
HOLD_EVERY = 0.05  # s
HOLD_LIMIT = 20  # states per hold (its first second)
HOLD_OFFSET = float("nan")  # the offset recorded for a state captured in a hold
HOLD_SECONDS = 0.5


class Harvest(NamedTuple):
    starts: dict  # controller -> StartSet
    offsets: dict  # controller -> (k,) seconds from its hand-over of each state
    seeds: dict  # controller -> (k,) the run each state came from
    handovers: dict  # controller -> hand-overs seen
    runs: int
    balanced: int  # runs that ended upright and balanced (the stunt: completed)
    dropped: dict = {}  # controller -> captured states with no place in its own scene
    holds: dict = {}  # controller -> states captured in holds (`HOLD_OFFSET`)
    waits: dict = {}  # controller -> states captured while a command for it waited
    scenes: dict = {}  # controller -> (k,) which of its `sample_scenes` each state is in


class HandoverCapture:
    """A supervisor's `on_step` hook that captures, at every hand-over to a controller
    of `names`, the state the bid saw and the states `offsets` s before and after it;
    with `hold_for`, also the states of holds for those controllers, and with `waits`, the
    states in which a command waits (module docstring). `begin(supervisor)` after each
    reset."""

    def __init__(self, names: Sequence[str], dt: float, offsets: Sequence[float],
                 hold_for: Sequence[str] = (), waits: bool = False):
        self.dt, self.names = dt, list(names)
        self.shifts = np.round(np.asarray(offsets) / dt).astype(int)
        self.rows = {n: [] for n in self.names if n != "default"}
        self.handovers = dict.fromkeys(self.rows, 0)
        self.hold_for = [self.names.index(n) for n in hold_for if n in self.rows]
        self.hold_every = max(int(round(HOLD_EVERY / dt)), 1)
        self.holds = dict.fromkeys(self.rows, 0)  # states captured in holds
        self.capture_waits, self.waits = waits, dict.fromkeys(self.rows, 0)
        self.seed = 0
        self.recent = collections.deque(maxlen=int(max(0, -self.shifts.min())) + 1)

    def begin(self, supervisor: Supervisor, seed: int = 0) -> None:
        self.seed, self.step, self.due, self.active = seed, 0, [], supervisor.active
        self.held = 0  # steps of the current activation with its post-conditions holding
        self.request, self.waited = None, 0  # the waiting command, and its steps so far
        self.recent.clear()
        self.recent.append(self._state(supervisor))

    @property
    def waiting(self) -> bool:
        """Whether captures after a hand-over are still to come."""
        return bool(self.due)

    def __call__(self, supervisor: Supervisor) -> None:
        active, self.step = supervisor.active, self.step + 1
        if active != self.active and self.names[active] in self.rows:
            name = self.names[active]
            self.handovers[name] += 1
            for shift in self.shifts:  # recent[-1] is the state the bid of this step saw
                if shift <= 0 and -shift < len(self.recent):
                    self.rows[name].append((*self.recent[-1 + shift], shift * self.dt,
                                            self.seed))
                elif shift > 0:
                    self.due.append((self.step - 1 + shift, name, shift * self.dt))
        if active != self.active:
            self.held = 0
        self.active = active
        state = self._state(supervisor)
        for item in [d for d in self.due if d[0] == self.step]:
            self.rows[item[1]].append((*state, item[2], self.seed))
            self.due.remove(item)
        if self.hold_for and supervisor.post_holds and self.names[active] != "default":
            self._capture_hold(supervisor, state)
        if self.capture_waits:
            self._capture_wait(supervisor, state)
        self.recent.append(state)

    def _capture_hold(self, supervisor: Supervisor, state) -> None:
        self.held += 1
        if self.held % self.hold_every or self.held // self.hold_every > HOLD_LIMIT:
            return
        for i in self.hold_for:
            if i != self.active and supervisor.manual_margins[i] > 0:
                self.rows[self.names[i]].append((*state, HOLD_OFFSET, self.seed))
                self.holds[self.names[i]] += 1

    def _capture_wait(self, supervisor: Supervisor, state) -> None:
        request = supervisor.request
        if request is None or request == self.active:
            self.request = None
            return
        if request != self.request:
            self.request, self.waited = request, 0
        self.waited += 1
        name = self.names[request]
        if self.waited % self.hold_every or self.waited // self.hold_every > HOLD_LIMIT \
                or name not in self.rows or supervisor.manual_margins[request] <= 0:
            return
        self.rows[name].append((*state, HOLD_OFFSET, self.seed))
        self.waits[name] += 1

    @staticmethod
    def _state(supervisor: Supervisor):
        return supervisor.data.qpos.copy(), supervisor.data.qvel.copy()

    def take(self) -> dict:
        """The rows captured since the last `take`, per controller."""
        rows, self.rows = self.rows, {n: [] for n in self.rows}
        return rows


def harvest(model_name: str, seeds: Sequence[int], preconditions: dict | None = None,
            outside_data: str = "manual", offsets: Sequence[float] = EVALUATION_OFFSETS,
            progress: bool = False, label: str = "harvesting",
            scenario: str = "push-recovery", holds: bool = False) -> Harvest:
    """Runs `scenario` under a supervisor (manual pre-conditions, or `preconditions`
    answering as `outside_data` says) for each seed and collects the hand-over states
    (and with `holds`, the states of holds and waits: module docstring)."""
    if scenario not in HARVESTED_SCENARIOS:
        raise UserError(f"cannot harvest scenario {scenario!r}; known: "
                        f"{', '.join(HARVESTED_SCENARIOS)}")
    run = _push_recovery_runs if scenario == "push-recovery" else _scenario_runs
    bar = _bar(progress, len(seeds), label)
    collected, capture, balanced, dropped = run(model_name, seeds, preconditions,
                                                outside_data, offsets, bar, scenario, holds)
    if bar is not None:
        bar.close()
    return _assemble(model_name, collected, capture, len(seeds), balanced, dropped, {
        "kind": "harvest", "scenario": scenario, "seeds": [int(seeds[0]), int(seeds[-1])],
        "runs": len(seeds), "offsets_s": list(map(float, offsets)),
        "preconditions": "manual" if not preconditions else "learned",
        "outside_data": outside_data})


def _capture(model_name, names, dt, offsets, holds: bool, alternates=()) -> HandoverCapture:
    return HandoverCapture(names, dt, offsets,
                           automatic_names(model_name, alternates) if holds else (), waits=holds)


def _push_recovery_runs(model_name, seeds, preconditions, outside_data, offsets, bar,
                        scenario, holds):
    from controllers import make_controller
    from controllers.registry import controller_names
    from mjx_compose.app.scenarios import (PUSH_RECOVERY_SECONDS, pelvis_push, random_push,
                                           start_state)

    model = load_model(model_name)
    names = controller_names(model_name)
    learned = {n: pre for n, pre in (preconditions or {}).items() if n in names}
    supervisor = Supervisor(model, [make_controller(model_name, n) for n in names],
                            learned, SupervisorConfig(outside_data=outside_data))
    qpos0, qvel0 = start_state(model, scenario)
    supervisor.reset(qpos0, qvel0)
    supervisor.warm_up()
    capture = _capture(model_name, names, model.dt, offsets, holds)
    collected = {n: [] for n in capture.rows}
    balanced = 0
    for seed in seeds:
        force, direction = random_push(model, seed, BANDS[seed % len(BANDS)])
        push = pelvis_push(model, force, direction)
        supervisor.reset(qpos0, qvel0, record_window=int(round(1.0 / model.dt)))
        capture.begin(supervisor, seed)
        balanced += _one_run(supervisor, push, capture, PUSH_RECOVERY_SECONDS[model_name])
        for name, rows in capture.take().items():
            collected[name] += [(*row, 0) for row in rows]  # the flat floor: scene 0
        _tick(bar, balanced)
    return collected, capture, balanced, {}


def _one_run(supervisor, push, capture: HandoverCapture, seconds: float) -> bool:
    """Steps one reset run of at most `seconds` (it ends once balanced for `HOLD_SECONDS`),
    capturing hand-over states. Returns whether it ended balanced."""
    dt, balance = supervisor.model.dt, supervisor.names.index("balance")
    held, settled_after = 0, PUSH_START + PUSH_DURATION + HOLD_SECONDS
    for _ in range(int(round(seconds / dt))):
        supervisor.force = push(supervisor.data.time)
        supervisor.step()
        if supervisor.diverged:
            return False
        capture(supervisor)
        holding = supervisor.active == balance and supervisor.manual_margins[balance] > 0
        held = held + 1 if holding else 0
        if held * dt >= HOLD_SECONDS and not capture.waiting \
                and supervisor.data.time > settled_after:
            return True
    return False


def _scenario_runs(model_name, seeds, preconditions, outside_data, offsets, bar, scenario,
                   holds):
    """Whole scenario runs (`run_scenario`), each state moved into the sample scene of its
    controller nearest the run's props."""
    from controllers import make_controller
    from mjx_compose.app.scenarios import run_scenario, scenario_repertoire
    from mjx_compose.reframe import nearest_scene, reframe

    base = load_model(model_name)
    names, alternates = scenario_repertoire(model_name, scenario)
    targets = {n: sample_scene_models(model_name, make_controller(model_name, n))
               for n in names}
    capture = _capture(model_name, names, base.dt, offsets, holds, alternates)
    collected = {n: [] for n in capture.rows}
    dropped = dict.fromkeys(capture.rows, 0)
    balanced = 0
    for seed in seeds:
        result, _ = run_scenario(model_name, scenario, seed, preconditions=preconditions,
                                 learned_only=outside_data == "no", capture=capture)
        source = with_scene(model_name, _scene_of(result))
        for name, rows in capture.take().items():
            k = nearest_scene(source, targets[name]) if rows else 0
            for qpos, qvel, offset, run_seed in rows:
                moved = reframe(source, targets[name][k], qpos, qvel)
                if moved is None:
                    dropped[name] += 1
                else:
                    collected[name].append((*moved, offset, run_seed, k))
        balanced += bool(result.get("stunt_completed", result["ended_balanced"]))
        _tick(bar, balanced)
    return collected, capture, balanced, dropped


def sample_scene_models(model_name: str, controller) -> list:
    """The models among whose props `controller` is sampled (`Controller.sample_scenes`)."""
    return [load_model(model_name) if scene is None else with_scene(model_name, scene)
            for scene in controller.sample_scenes()]


def _scene_of(result: dict):
    from mjx_compose.scene import Box, Scene

    return Scene(tuple(Box(**b) for b in result["scene"]))


def _tick(bar, balanced: int) -> None:
    if bar is not None:
        bar.update(1)
        bar.set_postfix(balanced=f"{balanced}/{bar.n}")


def _assemble(model_name, collected, capture, runs, balanced, dropped, source) -> Harvest:
    starts, offsets, seeds, scenes = {}, {}, {}, {}
    for name, rows in collected.items():
        if not rows:
            continue
        qpos, qvel, offset, seed, scene = zip(*rows)
        starts[name] = StartSet(np.asarray(qpos, np.float32), np.asarray(qvel, np.float32),
                                model_name, {**source, "controller": name})
        offsets[name] = np.round(np.asarray(offset, np.float64), 4)
        seeds[name] = np.asarray(seed, np.int64)
        scenes[name] = np.asarray(scene, np.int64)
    holds = {n: c for n, c in capture.holds.items() if c}
    waits = {n: c for n, c in capture.waits.items() if c}
    return Harvest(starts, offsets, seeds, capture.handovers, runs, balanced, dropped, holds,
                   waits, scenes)


def require_handovers(result: Harvest, names: Sequence[str]) -> None:
    """`UserError` when none of `names` was ever handed the figure."""
    if not any(n in result.starts for n in names):
        raise UserError(f"no hand-overs to {', '.join(names)} in {result.runs} runs: nothing "
                        f"to sample from (more --runs, or other seeds)")


def _bar(enabled: bool, total: int, label: str):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="run", desc=label, dynamic_ncols=True, leave=False)
