"""Scenarios for the supervisor: `mjx-compose run --scenario NAME`.

  push-recovery  standing and balanced; at 0.5 s a 0.2 s push on the pelvis of random
                 magnitude (`PUSH_BANDS`, all bands by default) and direction (forward or
                 backward on the planar robot, any horizontal direction on the skeleton),
                 or the given force and direction;
  getup-prone    lying face down at rest;
  getup-supine   lying face up at rest.
Every scenario runs the model's whole registered repertoire under the supervisor and
reports the chain of active controllers and whether the figure ended upright and balanced.
"""

from __future__ import annotations

import math
import pathlib
import time
from typing import Sequence

import numpy as np

from mjx_compose.app.viewer import rerun_command
from mjx_compose.errors import UserError, unknown_name
from mjx_compose.model import Model, load_model
from mjx_compose.supervisor import Record, Supervisor, SupervisorConfig, UserCommand

SCENARIOS = ("push-recovery", "getup-prone", "getup-supine")
PUSH_BANDS = {"small": (40.0, 120.0), "medium": (120.0, 250.0), "large": (250.0, 450.0)}
PUSH_START, PUSH_DURATION = 0.5, 0.2
# A run holds at most twice this many simulated seconds of its record in memory; older
# steps go to the recording as the run goes, so a run of any length fits (about 4.5 KB a
# step: 10 s hold 5,000 steps, 22 MB).
RECORD_WINDOW_SECONDS = 10.0


def random_push(model: Model, seed: int, band: str | None = None) -> tuple[float, float]:
    """(force N, direction degrees) for a push-recovery run; reproducible from `seed`."""
    lo, hi = PUSH_BANDS[band] if band else (PUSH_BANDS["small"][0], PUSH_BANDS["large"][1])
    rng = np.random.default_rng(seed)
    force = float(rng.uniform(lo, hi))
    direction = float(rng.choice([0.0, 180.0]) if model.planar else rng.uniform(0.0, 360.0))
    return force, direction


def start_state(model: Model, scenario: str) -> tuple[np.ndarray, np.ndarray]:
    from controllers import poses

    if scenario == "push-recovery":
        return poses.standing_state(model)
    if not model.planar:
        raise UserError(f"scenario {scenario!r} needs the planar robot's get-up repertoire; "
                        "the skeleton has balance and default only")
    return poses.lying_state(model, face_down=scenario == "getup-prone")


def load_preconditions(model: Model, folder, names: Sequence[str]) -> dict:
    """Learned pre-conditions from `folder`: one saved pre-condition per sub-folder (or the
    folder itself), matched to controllers by the controller name they were trained for."""
    from learning.precondition import load

    folder = pathlib.Path(folder)
    if not folder.is_dir():
        raise UserError(f"--preconditions {folder}: not a folder (or use 'manual')")
    candidates = [folder] if (folder / "precondition.json").exists() else sorted(
        p for p in folder.iterdir() if (p / "precondition.json").exists())
    if not candidates:
        raise UserError(f"--preconditions {folder}: no learned pre-conditions inside")
    learned = {}
    for path in candidates:
        pre = load(path, model=model.name)
        if pre.controller not in names:
            raise UserError(f"{path}: learned for controller {pre.controller!r}, which this "
                            f"model's repertoire does not have")
        learned[pre.controller] = pre
    return learned


def ended_balanced(record: Record) -> bool:
    """The balance controller active, with its manual pre-conditions (upright, both feet
    down, COM inside the support, slow) holding, over the last 0.5 s. The manual ones are
    the physical test, whichever pre-conditions drove the run: a learned classifier does
    not grade itself."""
    a = record.tick_arrays()
    if "balance" not in record.names or len(a["time"]) == 0:
        return False
    b = record.names.index("balance")
    tail = a["time"] >= a["time"][-1] - 0.5
    return bool(np.all(a["active"][tail] == b) and np.all(a["manual_margin"][tail, b] > 0))


def run_until_balanced(supervisor: Supervisor, seconds: float, hold: float, push=None,
                       after: float = 0.0) -> tuple[bool, float]:
    """Steps a reset supervisor until balance has been active with its manual
    pre-conditions true (as in `ended_balanced`) for `hold` s (ending after `after` s of
    simulated time), or `seconds` pass, or the simulation diverges. `push(time) -> force`
    drives the pelvis. Returns (balanced, time)."""
    balance = supervisor.names.index("balance")
    held_since = None
    while supervisor.data.time < seconds - 1e-9:
        t = supervisor.data.time
        if push is not None:
            supervisor.force = push(t)
        supervisor.step()
        if supervisor.diverged:
            return False, t
        holding = supervisor.active == balance and supervisor.manual_margins[balance] > 0
        held_since = (held_since if held_since is not None else t) if holding else None
        if held_since is not None and t > after and t - held_since >= hold:
            return True, t
    return False, seconds


def run_scenario(model_name: str, scenario: str, seed: int = 0, seconds: float = 10.0,
                 commands: Sequence[UserCommand] = (), preconditions=None,
                 push_force: float | None = None, push_direction: float | None = None,
                 push_band: str | None = None, rrd=None, progress: bool = False,
                 push_start: float = PUSH_START, push_duration: float = PUSH_DURATION,
                 learned_only: bool = False) -> tuple[dict, Record]:
    """`learned_only`: every controller but `default` bids on its learned margin alone
    (outside a learned pre-condition's data its controller is not eligible); else a
    manual pre-condition answers there, and for controllers without a learned one."""
    from controllers import make_controller
    from controllers.registry import controller_names

    model = load_model(model_name)
    if scenario not in SCENARIOS:
        raise unknown_name("scenario", scenario, SCENARIOS)
    if push_band is not None and push_band not in PUSH_BANDS:
        raise unknown_name("push band", push_band, PUSH_BANDS)
    if not (math.isfinite(seconds) and seconds > 0):
        raise UserError(f"--seconds must be a positive number, got {seconds}")
    names = controller_names(model_name)
    learned = {} if preconditions in (None, "manual") else load_preconditions(
        model, preconditions, names)
    if learned_only:
        missing = [n for n in names if n != "default" and n not in learned]
        if missing:
            raise UserError(f"--learned-only needs a learned pre-condition for every controller "
                            f"but default; {preconditions} has none for {', '.join(missing)}")
    supervisor = Supervisor(model, [make_controller(model_name, n) for n in names], learned,
                            SupervisorConfig(outside_data="no" if learned_only else "manual"))
    qpos, qvel = start_state(model, scenario)
    push, force, direction = None, 0.0, 0.0
    if scenario == "push-recovery":
        force, direction = random_push(model, seed, push_band)
        force = force if push_force is None else push_force
        direction = direction if push_direction is None else push_direction
        for name, value in (("--push-force", force), ("--push-start", push_start),
                            ("--push-duration", push_duration)):
            if not (math.isfinite(value) and value >= 0):
                raise UserError(f"{name} must be a non-negative number, got {value}")
        push = pelvis_push(model, force, direction, push_start, push_duration)
    supervisor.reset(qpos, qvel, commands,
                     record_window=int(round(RECORD_WINDOW_SECONDS / model.dt)))
    logger = None
    if rrd is not None:  # streamed as the run goes (the record keeps a bounded window)
        from viz.run_view import RunLogger

        logger = RunLogger(model, rrd, names, supervisor.priorities, sorted(learned),
                           title=f"{model_name}-{scenario}-{seed}")
    answered = LearnedShare(names, learned)
    supervisor.record.on_flush = answered.counting(None if logger is None else logger.log_steps)
    supervisor.warm_up()  # compile first: time the stepping only
    bar = _progress(progress, seconds, model)
    start = time.perf_counter()
    record = supervisor.run(seconds, push, bar)
    wall = time.perf_counter() - start
    if bar is not None:
        bar.close()
    simulated = len(record) * model.dt
    result = {
        "model": model_name, "scenario": scenario, "seed": seed,
        "push_force_n": round(force, 2), "push_direction_deg": round(direction, 1),
        "push_start_s": push_start, "push_duration_s": push_duration,
        "preconditions": {n: "learned" if n in learned else "manual" for n in names},
        "learned_only": learned_only,
        "learned_answered": answered.shares(record),
        "chain": record.chain(),
        "events": [e._asdict() for e in record.events],
        "ended_balanced": ended_balanced(record),
        "diverged": supervisor.diverged,
        "simulated_s": round(simulated, 3), "wall_s": round(wall, 3),
        "real_time_factor": round(simulated / wall, 2) if wall > 0 else None,
    }
    if logger is not None:
        result["rrd"] = str(logger.close(record))
    return result, record


class LearnedShare:
    """For each learned pre-condition, the share of steps on which it answered: the state
    lay within its training data, so its margin, not the manual one, was the bid's."""

    def __init__(self, names: Sequence[str], learned):
        self.slots = {n: names.index(n) for n in learned}
        self.answered = dict.fromkeys(self.slots, 0)
        self.steps = 0

    def count(self, arrays: dict) -> None:
        for name, i in self.slots.items():
            self.answered[name] += int(np.sum(arrays["margin"][:, i]
                                              != arrays["manual_margin"][:, i]))
        self.steps += len(arrays["time"])

    def counting(self, then=None):
        """An `on_flush` that counts the steps let go, then hands them to `then`."""
        def on_flush(arrays, first_step):
            self.count(arrays)
            if then is not None:
                then(arrays, first_step)
        return on_flush

    def shares(self, record: Record) -> dict:
        """With the steps `record` still holds."""
        if not self.slots:
            return {}
        held = record.arrays()
        steps = self.steps + len(held["time"])
        return {name: round((self.answered[name] + int(np.sum(
            held["margin"][:, i] != held["manual_margin"][:, i]))) / max(steps, 1), 4)
            for name, i in self.slots.items()}


def pelvis_push(model: Model, force: float, direction: float, start: float = PUSH_START,
                duration: float = PUSH_DURATION):
    """time -> pelvis force (3,): `force` N toward `direction` (deg) from `start` for
    `duration` seconds."""
    from mjx_compose.app.single import push_vector

    vector = push_vector(model, force, direction).astype(np.float64)
    zero = np.zeros(3)
    return lambda t: vector if start <= t < start + duration else zero


def _progress(enabled: bool, seconds: float, model: Model):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=int(round(seconds / model.dt)), unit="step", desc="simulating",
                leave=False)


def describe(result: dict) -> str:
    lines = [f"{result['model']} / {result['scenario']} (seed {result['seed']})"]
    if result["scenario"] == "push-recovery":
        lines[0] += (f": push {result['push_force_n']:.0f} N toward "
                     f"{result['push_direction_deg']:.0f} deg for "
                     f"{result['push_duration_s']:.2f} s at {result['push_start_s']:.2f} s")
    manual = [n for n, kind in result["preconditions"].items() if kind == "manual"]
    learned = [n for n, kind in result["preconditions"].items() if kind == "learned"]
    if learned and result.get("learned_only"):
        lines.append(f"learned pre-conditions only ({', '.join(learned)}); outside its "
                     f"training data a controller is not eligible; default bids as always")
    elif learned:
        lines.append(f"learned pre-conditions: {', '.join(learned)}; manual (no learned "
                     f"one given): {', '.join(manual)}")
        shares = ", ".join(f"{n} {100 * v:.0f}%" for n, v in result["learned_answered"].items())
        lines.append(f"a learned margin answers only where the state lies within its training "
                     f"data, else the manual one does; it answered on {shares} of the steps")
    for link in result["chain"]:
        lines.append(f"  {link['start']:6.2f} - {link['end']:6.2f} s  {link['controller']}")
    if result["model"] == "skeleton":
        lines.append("(the skeleton's repertoire is balance and default only so far: it does "
                     "not step, fall or get up)")
    verdict = "ended upright and balanced" if result["ended_balanced"] else \
        "did NOT end balanced"
    if result["diverged"]:
        verdict += " (simulation diverged)"
    lines.append(f"{verdict}; {result['simulated_s']:.1f} s simulated in {result['wall_s']:.1f} s "
                 f"(real-time factor {result['real_time_factor']})")
    if "rrd" in result:
        lines.append(f"recording: {result['rrd']}  (open it with: {rerun_command(result['rrd'])})")
    return "\n".join(lines)
