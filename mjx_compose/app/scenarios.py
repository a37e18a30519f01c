"""Scenarios for the supervisor: `mjx-compose run --scenario NAME`.

  push-recovery  standing and balanced; at 0.5 s a 0.2 s push on the pelvis of random
                 magnitude (`PUSH_BANDS`, all bands by default) and direction (forward or
                 backward on the planar robot, any horizontal direction on the skeleton),
                 or the given force and direction;
  getup-prone    lying face down at rest;
  getup-supine   lying face up at rest;
  sit-and-rise   standing and balanced in front of a chair (its seat's front edge
                 `chair_gap` m behind the ankles, `seat_height` m high); the user asks for
                 stand-to-sit at `SIT_COMMAND` s and for sit-to-crouch `SIT_SECONDS` later;
                 crouch-to-stand and balance take it from there;
  walk           standing and balanced (the seed varies the start: a small forward or
                 backward sway), the user asks for `walk` at `WALK_COMMAND` s and, once the
                 figure has walked `walk_distance` m, for a stop; with a push force or band,
                 one push (the seed draws its time, `WALK_PUSH_WINDOW`, and direction) while
                 it walks.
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
from mjx_compose.model import Model, load_model, with_scene
from mjx_compose.scene import NO_SCENE, SEAT_HEIGHT, Box, Scene, chair, figure_clear_of
from mjx_compose.supervisor import Record, Supervisor, SupervisorConfig, UserCommand

SCENARIOS = ("push-recovery", "getup-prone", "getup-supine", "sit-and-rise", "walk")
PUSH_BANDS = {"small": (40.0, 120.0), "medium": (120.0, 250.0), "large": (250.0, 450.0)}
PUSH_START, PUSH_DURATION = 0.5, 0.2
SIT_COMMAND, SIT_SECONDS = 0.5, 4.0  # s
WALK_COMMAND = 0.5  # s
WALK_DISTANCE = 10.0  # m
WALK_PUSH_WINDOW = (2.5, 6.0)  # s: when a push during the walk may come
# The walk scenario's default length: the distance at this slow a pace, and time to stop.
WALK_SLOWEST_PACE, WALK_STOP_SECONDS = 0.5, 5.0  # m/s, s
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


def start_state(model: Model, scenario: str, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    from controllers import poses

    if scenario in ("push-recovery", "sit-and-rise"):
        return poses.standing_state(model)
    if scenario == "walk":
        return swaying_state(model, seed)
    if not model.planar:
        raise UserError(f"scenario {scenario!r} needs the planar robot's get-up repertoire; "
                        "the skeleton has balance and default only")
    return poses.lying_state(model, face_down=scenario == "getup-prone")


def scenario_scene(scenario: str, seat_height: float, chair_gap: float) -> Scene:
    """The props a scenario places: sit-and-rise's chair; the flat floor otherwise."""
    if scenario != "sit-and-rise":
        return NO_SCENE
    if not (math.isfinite(chair_gap) and 0.0 <= chair_gap <= 0.5):
        raise UserError(f"--chair-gap must be 0-0.5 m (the seat's front edge behind the "
                        f"ankles), got {chair_gap}")
    scene = Scene(chair(-chair_gap, seat_height))
    figure_clear_of(scene, FEET_EXTENT[0], FEET_EXTENT[1], 0.0)
    return scene


FEET_EXTENT = (-0.06, 0.21)  # m: heels to toes, the ankles at x = 0 (standing)


def swaying_state(model: Model, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Standing at the equilibrium lean, swaying: the whole body turning about the ankles
    at up to 0.1 rad/s (the COM moving up to about 0.1 m/s) forward or backward."""
    from controllers import poses

    qpos, qvel = poses.standing_state(model)
    rate = float(np.random.default_rng([seed, 1]).uniform(-0.1, 0.1))
    qvel = qvel.copy()
    qvel[2] = rate  # pelvis pitch rate, the legs turning with it about the ankles
    qvel[model.actuated_dofs[model.flexion_indices("ankle")]] = -rate
    qvel[0] = rate * 0.96  # the pelvis, 0.96 m above the ankles, moves with the turn
    return qpos, qvel


def walk_distance_seconds(distance: float) -> float:
    return WALK_COMMAND + distance / WALK_SLOWEST_PACE + WALK_STOP_SECONDS


class WalkWatch:
    """The walk scenario's own logic, after every step: asks for a stop once the COM is
    `distance` m ahead of where the walk began, and measures the walk."""

    def __init__(self, distance: float, walk_index: int, pelvis_body: int):
        self.distance, self.walk, self.pelvis = distance, walk_index, pelvis_body
        self.start = self.stop = None  # (time, COM x)
        self.lowest_pelvis = math.inf

    def __call__(self, supervisor: Supervisor) -> None:
        d = supervisor.data
        x = float(d.subtree_com[self.pelvis, 0])
        self.lowest_pelvis = min(self.lowest_pelvis, float(d.xpos[self.pelvis, 2]))
        if self.start is None and supervisor.active == self.walk:
            self.start = (d.time, x)
        if self.start is not None and self.stop is None and x - self.start[1] >= self.distance:
            self.stop = (d.time, x)
            supervisor.command(UserCommand(d.time, "stop"))

    def summary(self) -> dict:
        walked = self.start is not None and self.stop is not None
        out = {"distance_m": self.distance, "reached": walked,
               "fell": bool(self.lowest_pelvis < FALLEN_PELVIS_HEIGHT)}
        if walked:
            seconds = self.stop[0] - self.start[0]
            out.update(walking_s=round(seconds, 3),
                       speed_mps=round((self.stop[1] - self.start[1]) / seconds, 3))
        return out


FALLEN_PELVIS_HEIGHT = 0.6  # m: a pelvis this low has fallen (standing: 1.03, squat: 0.38)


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
                 push_start: float | None = None, push_duration: float = PUSH_DURATION,
                 learned_only: bool = False, walk_distance: float = WALK_DISTANCE,
                 seat_height: float = SEAT_HEIGHT, chair_gap: float = 0.2
                 ) -> tuple[dict, Record]:
    """`learned_only`: every controller but `default` and the voluntary ones bids on its
    learned margin alone (outside a learned pre-condition's data its controller is not
    eligible); else a manual pre-condition answers there, and for controllers without a
    learned one. `seconds` None: the scenario's default length."""
    from controllers import make_controller
    from controllers.registry import automatic_names, controller_names

    load_model(model_name)  # checks the name
    if scenario not in SCENARIOS:
        raise unknown_name("scenario", scenario, SCENARIOS)
    scene = scenario_scene(scenario, seat_height, chair_gap)
    model = with_scene(model_name, scene)
    if push_band is not None and push_band not in PUSH_BANDS:
        raise unknown_name("push band", push_band, PUSH_BANDS)
    if not (math.isfinite(walk_distance) and walk_distance > 0):
        raise UserError(f"--walk-distance must be a positive number, got {walk_distance}")
    if seconds is None:
        seconds = walk_distance_seconds(walk_distance) if scenario == "walk" else 10.0
    if not (math.isfinite(seconds) and seconds > 0):
        raise UserError(f"--seconds must be a positive number, got {seconds}")
    names = controller_names(model_name)
    needs = {"walk": ("walk",), "sit-and-rise": ("stand-to-sit", "sit-to-crouch")}
    missing = [n for n in needs.get(scenario, ()) if n not in names]
    if missing:
        raise UserError(f"scenario {scenario!r} needs {' and '.join(missing)}; the "
                        f"{model_name} model's repertoire is {', '.join(names)}")
    learned = {} if preconditions in (None, "manual") else load_preconditions(
        model, preconditions, names)
    if learned_only:
        missing = [n for n in automatic_names(model_name) if n != "default" and n not in learned]
        if missing:
            raise UserError(f"--learned-only needs a learned pre-condition for every controller "
                            f"that bids on its own but default; {preconditions} has none for "
                            f"{', '.join(missing)}")
    supervisor = Supervisor(model, [make_controller(model_name, n) for n in names], learned,
                            SupervisorConfig(outside_data="no" if learned_only else "manual"))
    qpos, qvel = start_state(model, scenario, seed)
    push, force, direction = None, 0.0, 0.0
    pushed = scenario == "push-recovery" or (scenario == "walk" and (
        push_force is not None or push_band is not None))
    if scenario == "sit-and-rise":
        commands = [UserCommand(SIT_COMMAND, "stand-to-sit"),
                    UserCommand(SIT_COMMAND + SIT_SECONDS, "sit-to-crouch"), *commands]
    if scenario == "walk":
        commands = [UserCommand(WALK_COMMAND, "walk"), *commands]
        if push_start is None:
            push_start = float(np.random.default_rng([seed, 2]).uniform(*WALK_PUSH_WINDOW))
    push_start = PUSH_START if push_start is None else push_start
    if pushed:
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
    watch = (WalkWatch(walk_distance, names.index("walk"), model.pelvis_body)
             if scenario == "walk" else None)
    supervisor.warm_up()  # compile first: time the stepping only
    bar = _progress(progress, seconds, model)
    start = time.perf_counter()
    record = supervisor.run(seconds, push, bar, on_step=watch)
    wall = time.perf_counter() - start
    if bar is not None:
        bar.close()
    simulated = len(record) * model.dt
    result = {
        "model": model_name, "scenario": scenario, "seed": seed,
        "scene": [box._asdict() for box in scene.boxes],
        "push_force_n": round(force, 2), "push_direction_deg": round(direction, 1),
        "push_start_s": round(push_start, 3) if pushed else None,
        "push_duration_s": push_duration if pushed else None,
        "preconditions": {n: "learned" if n in learned else "manual" for n in names},
        "learned_only": learned_only,
        "learned_answered": answered.shares(record),
        "chain": record.chain(),
        "events": [e._asdict() for e in record.events],
        "ended_balanced": ended_balanced(record),
        **({"walk": watch.summary()} if watch is not None else {}),
        "diverged": supervisor.diverged,
        "simulated_s": round(simulated, 3), "wall_s": round(wall, 3),
        "real_time_factor": round(simulated / wall, 2) if wall > 0 else None,
    }
    if logger is not None:
        result["rrd"] = str(logger.close(record, result["ended_balanced"]))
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
    if result.get("scene"):
        lines.append("props: " + Scene(tuple(Box(**b) for b in result["scene"])).describe())
    if result["push_start_s"] is not None:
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
    for event in result["events"]:
        if event["kind"] == "refused":
            lines.append(f"  {event['time']:6.2f} s  refused: {event['text']}")
    if "walk" in result:
        w = result["walk"]
        lines.append(f"walked {w['distance_m']:g} m in {w['walking_s']:.1f} s "
                     f"({w['speed_mps']:.2f} m/s), then asked to stop" if w["reached"] else
                     f"did NOT walk {w['distance_m']:g} m")
        if w["fell"]:
            lines.append("fell on the way (the pelvis came below "
                         f"{FALLEN_PELVIS_HEIGHT} m)")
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
