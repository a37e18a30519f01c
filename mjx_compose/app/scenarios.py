"""Scenarios for the supervisor: `mjx-compose run --scenario NAME`.

  push-recovery  standing and balanced; at 0.5 s a 0.2 s push on the pelvis of random
                 magnitude (`PUSH_BANDS`, all bands by default) and direction (forward or
                 backward on the planar robot, any horizontal direction on the skeleton),
                 or the given force and direction;
  getup-prone    lying face down at rest (the skeleton facing a way the seed draws,
                 `lying_heading`);
  getup-supine   lying face up at rest (likewise);
  getup-random   lying where a fall left it (`fallen_state`: pushed over from standing in
                 a direction the seed draws, held only by `default`'s loose pose);
  supine-rise    lying face up at rest in a pose the seed draws (`supine_rise_state`), the
                 skeleton equipped with supine-to-crouch in place of roll-over: it rises
                 from its back without rolling over;
  kip            lying as in supine-rise, the skeleton equipped with the kip as well; the
                 user asks for the kip at `KIP_COMMAND` s: it kicks up into the air and
                 lands on its feet; crouch-to-stand and balance take it from there (where
                 the kip fails, the automatic repertoire gets it up);
  sit-and-rise   standing and balanced in front of a chair (its seat's front edge
                 `chair_gap` m behind the ankles, `seat_height` m high); the user asks for
                 stand-to-sit at `SIT_COMMAND` s and for sit-to-crouch `SIT_SECONDS` later;
                 crouch-to-stand and balance take it from there;
  chair          sit-and-rise on a chair the seed draws (its seat height and gap,
                 `STUNT_RANGES`: what the chair controllers are sampled on);
  walk           standing and balanced (the seed varies the start: a small forward or
                 backward sway), the user asks for `walk` at `WALK_COMMAND` s and, once the
                 figure has walked `walk_distance` m, for a stop; with a push force or band,
                 one push (the seed draws its time, `WALK_PUSH_WINDOW`, and direction) while
                 it walks;
  plunge         standing on the landing of a flight of stairs, the top edge
                 `stairs_distance` m ahead of the ankles (`stair_steps` 0: flat ground); the
                 user asks for plunge-and-roll at `PLUNGE_COMMAND` s; the automatic
                 repertoire gets the figure up from where it lands;
  stunt          the skeleton's (`SkeletonStuntWatch`): sit-and-rise on a chair the seed
                 draws, then once balanced a push from behind (`SKELETON_STUNT_PUSH_N`,
                 `SKELETON_STUNT_PUSH_DEG`) that fells it; it falls forward, away from the
                 chair, and gets up on its own. The
                 planar robot's, the paper's Fig. 1: on a landing with a chair behind the
                 figure and the
                 top of the stairs ahead (the seed draws the start's sway, the seat height,
                 the chair's gap, the distance to the stairs and their steps and rise;
                 `STUNT_RANGES`), the user (`StuntWatch`) asks it to sit, to rise, to walk
                 to the stairs and stop short of the edge, and to plunge; it rolls down the
                 stairs, lands on its back and gets up on its own.
Every scenario runs the model's whole registered repertoire under the supervisor and
reports the chain of active controllers and whether the figure ended upright and balanced.
"""

from __future__ import annotations

import functools
import math
import pathlib
import time
from typing import NamedTuple, Sequence

import numpy as np

from mjx_compose.app.viewer import rerun_command
from mjx_compose.errors import UserError, unknown_name
from mjx_compose.model import Model, load_model, with_scene
from mjx_compose.physics import turned
from mjx_compose.scene import SEAT_HEIGHT, Box, Scene, chair, figure_clear_of, stairs
from mjx_compose.supervisor import Record, Supervisor, SupervisorConfig, UserCommand

SCENARIOS = ("push-recovery", "getup-prone", "getup-supine", "getup-random", "supine-rise",
             "kip", "sit-and-rise", "chair", "walk", "plunge", "stunt")
SITTING = ("sit-and-rise", "chair")  # the scenarios that sit down and rise
PUSH_BANDS = {"small": (40.0, 120.0), "medium": (120.0, 250.0), "large": (250.0, 450.0)}
PUSH_START, PUSH_DURATION = 0.5, 0.2
SIT_COMMAND, SIT_SECONDS = 0.5, 4.0  # s
WALK_COMMAND = 0.5  # s
WALK_DISTANCE = 10.0  # m
WALK_PUSH_WINDOW = (2.5, 6.0)  # s: when a push during the walk may come
PLUNGE_COMMAND = 0.5  # s
KIP_COMMAND = 0.0  # s: as the run starts, before roll-over has moved the figure
# The kip's 4 s at most, then room for the get-up by rolling over where it failed.
KIP_SECONDS = 20.0
PLUNGE_STAIRS = (4, 0.15, 0.26)  # steps, rise m, top edge ahead of the ankles m
# The stunt's random variations: (low, high) of each, uniform (steps: whole numbers).
STUNT_RANGES = {"seat_height": (0.40, 0.43), "chair_gap": (0.15, 0.25),
                "stairs_distance": (2.0, 3.0), "stair_steps": (3, 5), "stair_rise": (0.12, 0.18)}
STUNT_SECONDS = 35.0
GETUP_RANDOM_SECONDS = 15.0
# Lying face up the skeleton first rolls over onto its front (about 5 s).
GETUP_SUPINE_SECONDS = 15.0
# A push the skeleton's balance cannot hold fells it (it has no protective step), and
# getting up takes 10-15 s.
PUSH_RECOVERY_SECONDS = {"planar": 10.0, "skeleton": 20.0}
FALL_PUSH_N, FALL_SETTLE_SECONDS = (300.0, 450.0), 4.0  # getup-random's fall
PLUNGE_SECONDS = 12.0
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


class Layout(NamedTuple):
    """Where a scenario's props stand (None: the scenario has no such prop)."""

    seat_height: float | None = None  # m
    chair_gap: float | None = None  # m: the seat's front edge behind the start's ankles
    stairs_distance: float | None = None  # m: the top edge ahead of the start's ankles
    stair_steps: int | None = None
    stair_rise: float | None = None  # m

    @property
    def level(self) -> float:
        """The height of the ground the figure starts on (the landing's, with stairs)."""
        return (self.stair_steps or 0) * (self.stair_rise or 0.0)


STUNT_CONTROLLERS = ("stand-to-sit", "sit-to-crouch", "walk", "plunge-and-roll")
# The controllers each scenario needs beyond the automatic repertoire: the voluntary ones
# it asks for, and the alternates it swaps in (`controllers.registry.ALTERNATES`).
SCENARIO_CONTROLLERS = {"walk": ("walk",), "sit-and-rise": ("stand-to-sit", "sit-to-crouch"),
                        "chair": ("stand-to-sit", "sit-to-crouch"),
                        "supine-rise": ("supine-to-crouch",), "kip": ("kip",),
                        "plunge": ("plunge-and-roll",), "stunt": STUNT_CONTROLLERS}
# The skeleton's stunt (it neither walks nor plunges): the chair's controllers, and the
# chain it counts as completed (others may come between them); the push that fells it.
SKELETON_STUNT_CONTROLLERS = ("stand-to-sit", "sit-to-crouch")
SKELETON_STUNT_CHAIN = ("stand-to-sit", "sit-to-crouch", "balance", "fall")
SKELETON_STUNT_PUSH_N = (500.0, 650.0)
# From behind, within this far of straight ahead (degrees): it falls forward, away from
# the chair (falling onto or beside it, the get-up runs into it).
SKELETON_STUNT_PUSH_DEG = 45.0
SKELETON_STUNT_SECONDS = 50.0
# supine-rise's lying poses: each joint uniform in (low, high) degrees, both sides alike,
# and the figure rolled up to this far onto either side.
SUPINE_RISE_RANGES = {"shoulder": (0.0, 30.0), "elbow": (0.0, 40.0), "hip": (-20.0, 0.0),
                      "knee": (0.0, 30.0), "ankle": (20.0, 40.0)}
SUPINE_RISE_ROLL_DEG = 5.0


def scenario_controllers(model_name: str, scenario: str) -> tuple[str, ...]:
    """The controllers the scenario needs beyond the automatic repertoire, for the model."""
    if model_name == "skeleton" and scenario == "stunt":
        return SKELETON_STUNT_CONTROLLERS
    return SCENARIO_CONTROLLERS.get(scenario, ())


def scenario_repertoire(model_name: str, scenario: str) -> tuple[list[str], list[str]]:
    """The controllers a scenario's supervisor runs, and the alternates it swapped in."""
    from controllers.registry import ALTERNATES, repertoire

    alternates = [n for n in scenario_controllers(model_name, scenario)
                  if n in ALTERNATES[model_name]]
    return repertoire(model_name, alternates), alternates


def scenario_layout(scenario: str, seed: int = 0, seat_height=None, chair_gap=None,
                    stairs_distance=None, stair_steps=None, stair_rise=None,
                    model_name: str = "planar") -> Layout:
    """The props' layout: the given values; for the rest the scenario's defaults, or for
    the chair and the stunt draw from `seed` (`STUNT_RANGES`; the skeleton's stunt has the
    chair alone)."""
    given = dict(seat_height=seat_height, chair_gap=chair_gap, stairs_distance=stairs_distance,
                 stair_steps=stair_steps, stair_rise=stair_rise)
    if scenario == "sit-and-rise":
        defaults = dict(seat_height=SEAT_HEIGHT, chair_gap=0.2)
    elif scenario == "chair" or (scenario == "stunt" and model_name == "skeleton"):
        defaults = dict(zip(("seat_height", "chair_gap"), random_chair(seed)))
    elif scenario == "plunge":
        defaults = dict(zip(("stair_steps", "stair_rise", "stairs_distance"), PLUNGE_STAIRS))
    elif scenario == "stunt":
        rng = np.random.default_rng([seed, 3])
        defaults = {k: int(rng.integers(lo, hi + 1)) if k == "stair_steps"
                    else float(rng.uniform(lo, hi)) for k, (lo, hi) in STUNT_RANGES.items()}
    else:
        defaults = {}
    values = {k: v if v is not None and k in defaults else defaults.get(k)
              for k, v in given.items()}
    for name, value in given.items():
        if value is not None and name not in defaults:
            raise UserError(f"--{name.replace('_', '-')} is for the scenarios with that prop "
                            f"(sit-and-rise, chair and stunt: chair; plunge and the planar "
                            f"robot's stunt: stairs), not {scenario!r}")
    if scenario == "stunt" and model_name == "planar" and not values["stair_steps"]:
        raise UserError("the stunt needs stairs: --stair-steps 1-12")
    return Layout(**values)


def random_chair(seed: int) -> tuple[float, float]:
    """The seat height and the chair's gap (m) the `chair` scenario draws for `seed`."""
    rng = np.random.default_rng([seed, 4])
    return (round(float(rng.uniform(*STUNT_RANGES["seat_height"])), 4),
            round(float(rng.uniform(*STUNT_RANGES["chair_gap"])), 4))


def scenario_scene(layout: Layout) -> Scene:
    """The props of a layout (bad values are refused with the flag to fix)."""
    boxes = ()
    if layout.stair_steps:
        if not (math.isfinite(layout.stairs_distance) and layout.stairs_distance >= FEET_EXTENT[1]):
            raise UserError(f"--stairs-distance must be at least {FEET_EXTENT[1]} m (the top "
                            f"edge ahead of the toes), got {layout.stairs_distance}")
        boxes += stairs(layout.stairs_distance, layout.stair_steps, layout.stair_rise,
                        landing=layout.stairs_distance + 1.5)
    if layout.seat_height is not None:
        gap = layout.chair_gap
        if not (math.isfinite(gap) and 0.0 <= gap <= 0.5):
            raise UserError(f"--chair-gap must be 0-0.5 m (the seat's front edge behind the "
                            f"ankles), got {gap}")
        boxes += chair(-gap, layout.seat_height, layout.level)
    scene = Scene(boxes)
    figure_clear_of(scene, FEET_EXTENT[0], FEET_EXTENT[1], layout.level)
    return scene


def start_state(model: Model, scenario: str, seed: int = 0, level: float = 0.0
                ) -> tuple[np.ndarray, np.ndarray]:
    """The scenario's start, standing on ground `level` m high where it stands."""
    from controllers import poses

    if scenario in ("push-recovery", "plunge", *SITTING) or (scenario == "stunt"
                                                              and not model.planar):
        qpos, qvel = poses.standing_state(model)
    elif scenario in ("walk", "stunt"):
        qpos, qvel = swaying_state(model, seed)
    elif scenario == "getup-random":
        return fallen_state(model, seed)
    elif scenario in ("supine-rise", "kip"):
        return supine_rise_state(model, seed)
    else:
        qpos, qvel = poses.lying_state(model, face_down=scenario == "getup-prone")
        if model.planar:
            return qpos, qvel
        return turned(model, qpos, lying_heading(seed)), qvel
    qpos = qpos.copy()
    qpos[1 if model.planar else 2] += level
    return qpos, qvel


def lying_heading(seed: int) -> float:
    """The way a lying skeleton faces in a get-up scenario (rad): uniform, drawn from the
    seed (seed 0: along +x)."""
    return 0.0 if seed == 0 else float(np.random.default_rng([seed, 3]).uniform(-np.pi, np.pi))


def supine_rise_state(model: Model, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Lying face up at rest: the joints drawn from `SUPINE_RISE_RANGES`, rolled up to
    `SUPINE_RISE_ROLL_DEG` onto either side, facing a way the seed draws (`lying_heading`);
    settled under PD servos holding the drawn pose."""
    from controllers import poses

    rng = np.random.default_rng([seed, 5])
    angles = model.pose({j: float(rng.uniform(lo, hi))
                         for j, (lo, hi) in SUPINE_RISE_RANGES.items()})
    roll = 0.0 if model.planar else float(rng.uniform(-1, 1)) * SUPINE_RISE_ROLL_DEG
    qpos = poses.placed_qpos(model, angles, -np.pi / 2, roll=np.deg2rad(roll))
    qpos, qvel = poses.settled_state(model, qpos, angles)
    return (qpos, qvel) if model.planar else (turned(model, qpos, lying_heading(seed)), qvel)


def fallen_state(model: Model, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Lying in a pose a fall left: standing, pushed on the pelvis at `PUSH_START` for
    `PUSH_DURATION` s with `FALL_PUSH_N` N toward a direction the seed draws (the planar
    robot: forward or backward), only `default` acting, `FALL_SETTLE_SECONDS` s later."""
    from controllers import make_controller, poses

    rng = np.random.default_rng([seed, 4])
    force = float(rng.uniform(*FALL_PUSH_N))
    direction = float(rng.choice([0.0, 180.0]) if model.planar else rng.uniform(0.0, 360.0))
    supervisor = Supervisor(model, [make_controller(model.name, "default")])
    supervisor.reset(*poses.standing_state(model), record_window=1)
    supervisor.run(FALL_SETTLE_SECONDS, pelvis_push(model, force, direction))
    return supervisor.data.qpos.copy(), supervisor.data.qvel.copy()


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


class StuntWatch:
    """The stunt's user, after every step: asks for stand-to-sit at `SIT_COMMAND` s and
    for sit-to-crouch `SIT_SECONDS` later; once balance has held `SETTLED` s after that,
    for walk; once the COM is `stop_before` m short of the top edge, for a stop; once
    balance has held `SETTLED` s after the stop, for plunge-and-roll. A walk or plunge
    that was refused, or a walk that ended without its stop (a fall), is asked for again
    once balance holds again."""

    SETTLED = 1.0  # s
    RETRY = 4.0  # s after a request that its controller never took up
    STAGES = ("stand-to-sit", "sit-to-crouch", "walk", "stop", "plunge-and-roll", "done")

    def __init__(self, names: Sequence[str], pelvis_body: int, top_edge: float,
                 stop_before: float = 1.0):
        self.names, self.pelvis = list(names), pelvis_body
        self.top_edge, self.stop_before = top_edge, stop_before
        self.stage, self.asked, self.asked_at, self.taken_up = 0, {}, 0.0, False
        self.balanced_since = None
        self.stopped_at = None  # COM x when the plunge was asked for

    def _ask(self, supervisor: Supervisor, what: str, then: int) -> None:
        t = float(supervisor.data.time)
        supervisor.command(UserCommand(t, what))
        self.asked.setdefault(what, round(t, 3))
        self.stage, self.asked_at, self.taken_up = then, t, False

    def __call__(self, supervisor: Supervisor) -> None:
        t, active = supervisor.data.time, self.names[supervisor.active]
        if active != "balance":
            self.balanced_since = None
        elif self.balanced_since is None:
            self.balanced_since = t
        settled = self.balanced_since is not None and t - self.balanced_since >= self.SETTLED
        x = float(supervisor.data.subtree_com[self.pelvis, 0])
        stage = self.STAGES[self.stage]
        plunge_at = self.STAGES.index("plunge-and-roll")
        if active in ("walk", "plunge-and-roll"):
            self.taken_up = True
        if stage == "stand-to-sit" and t >= SIT_COMMAND:
            self._ask(supervisor, stage, self.stage + 1)
        elif stage == "sit-to-crouch" and t >= SIT_COMMAND + SIT_SECONDS:
            self._ask(supervisor, stage, self.stage + 1)
        elif stage == "walk" and settled:
            self._ask(supervisor, stage, self.stage + 1)
        elif stage == "stop" and active == "walk" and x >= self.top_edge - self.stop_before:
            self._ask(supervisor, stage, self.stage + 1)
        elif stage == "stop" and settled and (self.taken_up or t - self.asked_at > self.RETRY):
            self._ask(supervisor, "walk", self.stage)
        elif stage == "plunge-and-roll" and settled:
            self.stopped_at = x
            self._ask(supervisor, stage, self.stage + 1)
        elif stage == "done" and settled and not self.taken_up \
                and t - self.asked_at > self.RETRY:
            self._ask(supervisor, "plunge-and-roll", plunge_at + 1)

    def summary(self) -> dict:
        return {"top_edge_m": round(self.top_edge, 3), "asked": self.asked,
                "stopped_m_before_edge": None if self.stopped_at is None
                else round(self.top_edge - self.stopped_at, 3)}


class SkeletonStuntWatch:
    """The skeleton's stunt's user, after every step: asks for stand-to-sit at
    `SIT_COMMAND` s and for sit-to-crouch `SIT_SECONDS` later; once balance has held
    `SETTLED` s after that, pushes the pelvis with `force` N toward `direction_deg` for
    `PUSH_DURATION` s (`push`, the run's push, follows it)."""

    SETTLED = 1.0  # s

    def __init__(self, model: Model, names: Sequence[str], force: float, direction_deg: float):
        self.model, self.names = model, list(names)
        self.force, self.direction = force, direction_deg
        self.asked, self.push_start, self.balanced_since = {}, None, None
        self._push = None

    def push(self, t: float) -> np.ndarray:
        return np.zeros(3) if self._push is None else self._push(t)

    def __call__(self, supervisor: Supervisor) -> None:
        t, active = supervisor.data.time, self.names[supervisor.active]
        for name, at in (("stand-to-sit", SIT_COMMAND),
                         ("sit-to-crouch", SIT_COMMAND + SIT_SECONDS)):
            if name not in self.asked and t >= at:
                supervisor.command(UserCommand(float(t), name))
                self.asked[name] = round(float(t), 3)
        if active != "balance":
            self.balanced_since = None
        elif self.balanced_since is None:
            self.balanced_since = t
        if (self.push_start is None and "sit-to-crouch" in self.asked
                and self.balanced_since is not None and t - self.balanced_since >= self.SETTLED):
            self.push_start = float(t) + self.model.dt
            self._push = pelvis_push(self.model, self.force, self.direction, self.push_start,
                                     PUSH_DURATION)

    def summary(self) -> dict:
        return {"asked": self.asked, "push_force_n": round(self.force, 2),
                "push_direction_deg": round(self.direction, 1),
                "push_start_s": None if self.push_start is None else round(self.push_start, 3)}


def skeleton_stunt_push(seed: int) -> tuple[float, float]:
    """The skeleton's stunt's push for `seed`: (N, degrees)."""
    rng = np.random.default_rng([seed, 6])
    direction = rng.uniform(-SKELETON_STUNT_PUSH_DEG, SKELETON_STUNT_PUSH_DEG) % 360.0
    return float(rng.uniform(*SKELETON_STUNT_PUSH_N)), float(direction)


def skeleton_stunt_completed(record: Record, watch: SkeletonStuntWatch) -> bool:
    """It sat, rose to balance, was pushed, fell (`SKELETON_STUNT_CHAIN` in turn, others
    between them) and ended upright and balanced."""
    chain, at = [link["controller"] for link in record.chain()], 0
    for name in chain:
        if at < len(SKELETON_STUNT_CHAIN) and name == SKELETON_STUNT_CHAIN[at]:
            at += 1
    pushed = watch.push_start is not None
    return at == len(SKELETON_STUNT_CHAIN) and pushed and ended_balanced(record)


def kip_landed(record: Record) -> bool:
    """The kip succeeded: it handed the figure straight to crouch-to-stand (landed on its
    feet in the squat)."""
    chain = [link["controller"] for link in record.chain()]
    return any(a == "kip" and b == "crouch-to-stand" for a, b in zip(chain, chain[1:]))


FALLEN_PELVIS_HEIGHT = 0.6  # m: a pelvis this low has fallen (standing: 1.03, squat: 0.38)


def precondition_folders(value) -> list[str]:
    """The folders a `--preconditions` value names (several, comma-separated)."""
    return [part for part in str(value).split(",") if part]


def load_preconditions(model: Model, folder, names: Sequence[str]) -> dict:
    """Learned pre-conditions from `folder`: one saved pre-condition per sub-folder (or the
    folder itself), matched to controllers by the controller name they were trained for.
    `folder` may name several, comma-separated: a controller learned in more than one
    takes the last one's (two learns combined: one of the repertoire, one of a controller
    added later). The same files give the same objects (cached), so the runs of one
    process share their compiled programs instead of compiling the learned bid once per
    run."""
    if len(precondition_folders(folder)) > 1:
        learned = {}
        for part in precondition_folders(folder):
            learned.update(load_preconditions(model, part, names))
        return learned
    folder = pathlib.Path(folder)
    if not folder.is_dir():
        raise UserError(f"--preconditions {folder}: not a folder (or use 'manual')")
    candidates = [folder] if (folder / "precondition.json").exists() else sorted(
        p for p in folder.iterdir() if (p / "precondition.json").exists())
    if not candidates:
        raise UserError(f"--preconditions {folder}: no learned pre-conditions inside")
    stamps = tuple((str(p.resolve()), (p / "precondition.json").stat().st_mtime_ns,
                    (p / "arrays.npz").stat().st_mtime_ns if (p / "arrays.npz").exists()
                    else 0) for p in candidates)
    return _load_candidates(model.name, stamps, tuple(names))


@functools.lru_cache(maxsize=4)
def _load_candidates(model_name: str, stamps: tuple, names: tuple) -> dict:
    from learning.precondition import load

    candidates = [pathlib.Path(path) for path, _, _ in stamps]
    learned = {}
    for path in candidates:
        pre = load(path, model=model_name)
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


STUNT_CHAIN = ("stand-to-sit", "sit-to-crouch", "walk", "plunge-and-roll")


def stunt_completed(record: Record, watch: StuntWatch) -> bool:
    """The stunt's controllers took the figure in turn (`STUNT_CHAIN`, others between
    them), the plunge was asked for on the landing (not after a fall down the stairs),
    and the figure ended upright and balanced."""
    chain, at = [link["controller"] for link in record.chain()], 0
    for name in chain:
        if at < len(STUNT_CHAIN) and name == STUNT_CHAIN[at]:
            at += 1
    on_landing = watch.stopped_at is not None and watch.stopped_at < watch.top_edge
    return at == len(STUNT_CHAIN) and on_landing and ended_balanced(record)


def run_until_balanced(supervisor: Supervisor, seconds: float, hold: float, push=None,
                       after: float = 0.0) -> tuple[bool, float]:
    """Steps a reset supervisor until balance has been active with its manual
    pre-conditions true (as in `ended_balanced`) for `hold` s of simulated time after the
    first `after` s (a push's end: balance holding while it pushes says nothing yet), or
    `seconds` pass, or the simulation diverges. `push(time) -> force` drives the pelvis.
    Returns (balanced, time)."""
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
        held_since = (held_since if held_since is not None else max(t, after)) if holding else None
        if held_since is not None and t - held_since >= hold:
            return True, t
    return False, seconds


def run_scenario(model_name: str, scenario: str, seed: int = 0, seconds: float | None = None,
                 commands: Sequence[UserCommand] = (), preconditions=None,
                 push_force: float | None = None, push_direction: float | None = None,
                 push_band: str | None = None, rrd=None, progress: bool = False,
                 push_start: float | None = None, push_duration: float = PUSH_DURATION,
                 learned_only: bool = False, walk_distance: float = WALK_DISTANCE,
                 seat_height: float | None = None, chair_gap: float | None = None,
                 stairs_distance: float | None = None, stair_steps: int | None = None,
                 stair_rise: float | None = None, keep_record: bool = False,
                 capture=None) -> tuple[dict, Record]:
    """`learned_only`: every controller but `default` bids on its learned margin alone
    (outside a learned pre-condition's data its controller is not eligible); else a manual
    pre-condition answers there, and for controllers without a learned one.
    `preconditions`: a folder, or controller -> `Precondition`. `seconds` None: the
    scenario's default length. The props' values: None for the scenario's default
    (`scenario_layout`). `capture`: a `harvest.HandoverCapture` to feed."""
    from controllers import make_controller
    from controllers.registry import automatic_names, known_names

    load_model(model_name)  # checks the name
    if scenario not in SCENARIOS:
        raise unknown_name("scenario", scenario, SCENARIOS)
    layout = scenario_layout(scenario, seed, seat_height, chair_gap, stairs_distance,
                             stair_steps, stair_rise, model_name)
    scene = scenario_scene(layout)
    model = with_scene(model_name, scene)
    if push_band is not None and push_band not in PUSH_BANDS:
        raise unknown_name("push band", push_band, PUSH_BANDS)
    if not (math.isfinite(walk_distance) and walk_distance > 0):
        raise UserError(f"--walk-distance must be a positive number, got {walk_distance}")
    if seconds is None:
        seconds = {"walk": walk_distance_seconds(walk_distance), "plunge": PLUNGE_SECONDS,
                   "stunt": STUNT_SECONDS if model.planar else SKELETON_STUNT_SECONDS,
                   "getup-random": GETUP_RANDOM_SECONDS,
                   "getup-supine": GETUP_SUPINE_SECONDS, "supine-rise": GETUP_SUPINE_SECONDS,
                   "kip": KIP_SECONDS,
                   "push-recovery": PUSH_RECOVERY_SECONDS[model_name]}.get(scenario, 10.0)
    if not (math.isfinite(seconds) and seconds > 0):
        raise UserError(f"--seconds must be a positive number, got {seconds}")
    needs = scenario_controllers(model_name, scenario)
    names, alternates = scenario_repertoire(model_name, scenario)
    missing = [n for n in needs if n not in names]
    if missing:
        raise UserError(f"scenario {scenario!r} needs {' and '.join(missing)}; the "
                        f"{model_name} model's repertoire is {', '.join(names)}")
    learned = {} if preconditions in (None, "manual") else dict(preconditions) \
        if isinstance(preconditions, dict) else load_preconditions(
            model, preconditions, known_names(model_name))
    learned = {n: pre for n, pre in learned.items() if n in names}
    if learned_only:
        wanted = [n for n in automatic_names(model_name, alternates) if n != "default"] + [
            n for n in needs if n not in alternates]
        missing = [n for n in wanted if n not in learned]
        if missing:
            raise UserError(f"--learned-only needs a learned pre-condition for every controller "
                            f"that bids on its own but default, and for those the scenario "
                            f"asks for; {preconditions} has none for {', '.join(missing)}")
    supervisor = Supervisor(model, [make_controller(model_name, n) for n in names], learned,
                            SupervisorConfig(outside_data="no" if learned_only else "manual"))
    qpos, qvel = start_state(model, scenario, seed, layout.level)
    push, force, direction = None, 0.0, 0.0
    pushed = scenario == "push-recovery" or (scenario == "walk" and (
        push_force is not None or push_band is not None))
    skeleton_stunt = scenario == "stunt" and not model.planar
    if skeleton_stunt:
        force, direction = skeleton_stunt_push(seed)
        force = force if push_force is None else push_force
        direction = direction if push_direction is None else push_direction
        if not (math.isfinite(force) and force >= 0):
            raise UserError(f"--push-force must be a non-negative number, got {force}")
    if scenario in SITTING:
        commands = [UserCommand(SIT_COMMAND, "stand-to-sit"),
                    UserCommand(SIT_COMMAND + SIT_SECONDS, "sit-to-crouch"), *commands]
    if scenario == "plunge":
        commands = [UserCommand(PLUNGE_COMMAND, "plunge-and-roll"), *commands]
    if scenario == "kip":
        commands = [UserCommand(KIP_COMMAND, "kip"), *commands]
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
                     record_window=None if keep_record
                     else int(round(RECORD_WINDOW_SECONDS / model.dt)))
    logger = None
    if rrd is not None:  # streamed as the run goes (the record keeps a bounded window)
        from viz.run_view import RunLogger

        logger = RunLogger(model, rrd, names, supervisor.priorities, sorted(learned),
                           title=f"{model_name}-{scenario}-{seed}")
    answered = LearnedShare(names, learned)
    supervisor.record.on_flush = answered.counting(None if logger is None else logger.log_steps)
    watch = None
    if scenario == "walk":
        watch = WalkWatch(walk_distance, names.index("walk"), model.pelvis_body)
    elif skeleton_stunt:
        watch = SkeletonStuntWatch(model, names, force, direction)
        push = watch.push
    elif scenario == "stunt":
        watch = StuntWatch(names, model.pelvis_body, layout.stairs_distance)
    supervisor.warm_up()  # compile first: time the stepping only
    on_step = watch
    if capture is not None:
        capture.begin(supervisor, seed)
        on_step = capture if watch is None else _both(watch, capture)
    bar = _progress(progress, seconds, model)
    start = time.perf_counter()
    record = supervisor.run(seconds, push, bar, on_step=on_step)
    wall = time.perf_counter() - start
    if bar is not None:
        bar.close()
    simulated = len(record) * model.dt
    result = {
        "model": model_name, "scenario": scenario, "seed": seed,
        "scene": [box._asdict() for box in scene.boxes],
        "layout": {k: v for k, v in layout._asdict().items() if v is not None},
        **({"lying_heading_deg": round(math.degrees(lying_heading(seed)), 1)}
           if scenario in ("getup-prone", "getup-supine", "supine-rise", "kip")
           and not model.planar
           else {}),
        "push_force_n": round(force, 2), "push_direction_deg": round(direction, 1),
        "push_start_s": round(push_start, 3) if pushed else None,
        "push_duration_s": push_duration if pushed else None,
        "preconditions": {n: "learned" if n in learned else "manual" for n in names},
        "learned_only": learned_only,
        "learned_answered": answered.shares(record),
        "chain": record.chain(),
        "events": [e._asdict() for e in record.events],
        "ended_balanced": ended_balanced(record),
        **({scenario: watch.summary()} if watch is not None else {}),
        **({"stunt_completed": skeleton_stunt_completed(record, watch) if skeleton_stunt
            else stunt_completed(record, watch)} if scenario == "stunt" else {}),
        **({"kip_landed": kip_landed(record)} if scenario == "kip" else {}),
        "diverged": supervisor.diverged,
        "simulated_s": round(simulated, 3), "wall_s": round(wall, 3),
        "real_time_factor": round(simulated / wall, 2) if wall > 0 else None,
    }
    if logger is not None:
        result["rrd"] = str(logger.close(record, result["ended_balanced"]))
    return result, record


def _both(first, then):
    def on_step(supervisor):
        first(supervisor)
        then(supervisor)
    return on_step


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
    if "stunt" in result and result["model"] == "skeleton":
        st, lay = result["stunt"], result["layout"]
        pushed = (f"pushed {st['push_force_n']:.0f} N toward {st['push_direction_deg']:.0f} "
                  f"degrees at {st['push_start_s']:.1f} s" if st["push_start_s"] is not None
                  else "never balanced after rising: not pushed")
        lines.append(f"stunt: seat {lay['seat_height']:.2f} m, {lay['chair_gap']:.2f} m behind; "
                     "asked " + ", ".join(f"{k} at {v:.1f} s" for k, v in st["asked"].items())
                     + f"; {pushed}")
        lines.append("stunt completed (sat, rose, pushed over, fell, got up)"
                     if result["stunt_completed"] else "stunt NOT completed")
    elif "stunt" in result:
        st, lay = result["stunt"], result["layout"]
        lines.append(f"stunt: seat {lay['seat_height']:.2f} m, stairs {lay['stair_steps']} x "
                     f"{lay['stair_rise']:.2f} m, {lay['stairs_distance']:.2f} m ahead; asked "
                     + ", ".join(f"{k} at {v:.1f} s" for k, v in st["asked"].items()))
        if st["stopped_m_before_edge"] is not None:
            lines.append(f"stopped {st['stopped_m_before_edge']:.2f} m before the top edge")
        lines.append("stunt completed (sat, rose, walked, plunged, got up)"
                     if result["stunt_completed"] else "stunt NOT completed")
    if "walk" in result:
        w = result["walk"]
        lines.append(f"walked {w['distance_m']:g} m in {w['walking_s']:.1f} s "
                     f"({w['speed_mps']:.2f} m/s), then asked to stop" if w["reached"] else
                     f"did NOT walk {w['distance_m']:g} m")
        if w["fell"]:
            lines.append("fell on the way (the pelvis came below "
                         f"{FALLEN_PELVIS_HEIGHT} m)")
    if "kip_landed" in result:
        lines.append("kip: landed on its feet in the squat" if result["kip_landed"]
                     else "kip did NOT land on its feet")
    verdict = "ended upright and balanced" if result["ended_balanced"] else \
        "did NOT end balanced"
    if result["diverged"]:
        verdict += " (simulation diverged)"
    lines.append(f"{verdict}; {result['simulated_s']:.1f} s simulated in {result['wall_s']:.1f} s "
                 f"(real-time factor {result['real_time_factor']})")
    if "rrd" in result:
        lines.append(f"recording: {result['rrd']}  (open it with: {rerun_command(result['rrd'])})")
    return "\n".join(lines)
