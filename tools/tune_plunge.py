"""Tune plunge-and-roll's poses and timings through the supervisor, the way its defaults
were found.

A candidate runs the whole planar repertoire (manual pre-conditions) in each of `SCENES`
(flat ground and flights of stairs of several heights, the figure standing at several
distances behind the top edge), asked for plunge-and-roll at 0.3 s, and scores by how
many of those runs end upright and balanced within `SECONDS` (the roll, then the
automatic get-up), then by the mean time. A (1+1) random search from the defaults (or
`--config`), two worker processes.

    python tools/tune_plunge.py score
    python tools/tune_plunge.py search --iterations 30 --seed 1 --out plunge.json
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import multiprocessing

import numpy as np
from random_search import one_plus_one

SECONDS, HOLD, COMMAND = 12.0, 0.5, 0.3
# (steps, rise m, toes behind the top edge m); steps 0: flat ground. The first five were
# the first search's; `--layouts K` adds K drawn at random (from `--layout-seed`) in the
# stunt's ranges, the toes 0-0.4 m behind the edge.
SCENES = ((0, 0.0, 0.0), (4, 0.15, 0.05), (3, 0.2, 0.25), (5, 0.12, 0.15), (4, 0.18, 0.4))


def drawn_layouts(count: int, seed: int) -> tuple:
    rng = np.random.default_rng(seed)
    return tuple((int(rng.integers(3, 6)), round(float(rng.uniform(0.12, 0.18)), 3),
                  round(float(rng.uniform(0.0, 0.4)), 3)) for _ in range(count))
POSE_FIELDS = ("gather", "dive", "tuck", "open")
JOINT_RANGE_DEG = {"hip": (-165, 45), "knee": (0, 165), "ankle": (-45, 50),
                   "shoulder": (-80, 160), "elbow": (0, 120), "waist": (-45, 90),
                   "neck": (-50, 90)}


@functools.lru_cache(maxsize=2)
def _repertoire(overrides_json: str):
    """The planar repertoire with a candidate plunge-and-roll: one object per candidate, so
    every layout of its evaluation shares the supervisor's compiled ticks."""
    from controllers import make_controller
    from controllers.plunge_and_roll import PlungeAndRoll, default_config
    from controllers.registry import controller_names
    from mjx_compose.model import load_model

    base = load_model("planar")
    config = dataclasses.replace(default_config(), **{
        k: tuple(v) if isinstance(v, list) else v for k, v in json.loads(overrides_json).items()})
    trial = PlungeAndRoll(base, config)
    return [trial if n == trial.name else make_controller(base, n)
            for n in controller_names("planar")]


def _score_scene(args) -> tuple[bool, float]:
    from controllers.plunge_and_roll import standing_on
    from mjx_compose.app.scenarios import run_until_balanced
    from mjx_compose.model import load_model, with_scene
    from mjx_compose.scene import NO_SCENE, Scene, stairs
    from mjx_compose.supervisor import Supervisor, UserCommand

    overrides, (steps, rise, gap) = args
    scene = Scene(stairs(0.21 + gap, steps, rise)) if steps else NO_SCENE
    supervisor = Supervisor(with_scene("planar", scene),
                            _repertoire(json.dumps(overrides, sort_keys=True)))
    supervisor.reset(*standing_on(load_model("planar"), scene),
                     [UserCommand(COMMAND, "plunge-and-roll")])
    return run_until_balanced(supervisor, SECONDS, HOLD, after=COMMAND + 1.0)


def _score_stunt(args) -> tuple[bool, float]:
    """One stunt (`mjx-compose run --scenario stunt --seed SEED`) with the candidate."""
    from mjx_compose.app import scenarios as sc
    from mjx_compose.model import with_scene
    from mjx_compose.supervisor import Supervisor

    overrides, seed = args
    layout = sc.scenario_layout("stunt", seed)
    model = with_scene("planar", sc.scenario_scene(layout))
    supervisor = Supervisor(model, _repertoire(json.dumps(overrides, sort_keys=True)))
    watch = sc.StuntWatch(supervisor.names, model.pelvis_body, layout.stairs_distance)
    supervisor.reset(*sc.start_state(model, "stunt", seed, layout.level))
    record = supervisor.run(sc.STUNT_SECONDS, on_step=watch)
    done = sc.stunt_completed(record, watch)
    return done, float(record.chain()[-1]["start"]) if done else sc.STUNT_SECONDS


def evaluate(pool, config: dict, scenes=SCENES) -> tuple[int, float]:
    if isinstance(scenes, range):  # stunt seeds
        results = pool.map(_score_stunt, [(config, seed) for seed in scenes])
        return sum(done for done, _ in results), float(np.mean([t for _, t in results]))
    results = pool.map(_score_scene, [(config, scene) for scene in scenes])
    return sum(done for done, _ in results), float(np.mean(
        [t if done else SECONDS + 1.0 for done, t in results]))


def perturb(config: dict, rng, scale: float) -> dict:
    from controllers.plunge_and_roll import POSE_JOINTS

    new = {k: list(v) if isinstance(v, (list, tuple)) else v for k, v in config.items()}
    for key in POSE_FIELDS:
        for i, joint in enumerate(POSE_JOINTS):
            if rng.random() < 0.3:
                lo, hi = JOINT_RANGE_DEG[joint]
                new[key][i] = round(float(np.clip(new[key][i] + rng.normal(0, 10 * scale),
                                                  lo, hi)), 1)
    for key, lo, hi in (("gather_seconds", 0.2, 1.0), ("dive_seconds", 0.3, 1.5)):
        if rng.random() < 0.4:
            new[key] = round(float(np.clip(new[key] * np.exp(rng.normal(0, 0.15 * scale)),
                                           lo, hi)), 3)
    new["blends"] = [round(float(np.clip(b * np.exp(rng.normal(0, 0.15 * scale)), 0.05, 0.8)),
                           3) if rng.random() < 0.4 else b for b in new["blends"]]
    return new


def defaults() -> dict:
    from controllers.plunge_and_roll import default_config

    c = default_config()
    return {k: list(getattr(c, k)) if k in POSE_FIELDS + ("blends",) else getattr(c, k)
            for k in (*POSE_FIELDS, "gather_seconds", "dive_seconds", "blends")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("mode", choices=("score", "search"))
    parser.add_argument("--config", help="a JSON file ({'config': {...}} or fields) to start from")
    parser.add_argument("--iterations", type=int, default=30)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="plunge.json")
    parser.add_argument("--layouts", type=int, default=0)
    parser.add_argument("--layout-seed", type=int, default=1)
    parser.add_argument("--stunt-seeds", help="FIRST:END: score by whole stunts on these seeds "
                        "instead of plunge layouts")
    args = parser.parse_args()
    scenes = SCENES + drawn_layouts(args.layouts, args.layout_seed)
    if args.stunt_seeds:
        first, end = (int(v) for v in args.stunt_seeds.split(":"))
        scenes = range(first, end)
    start = defaults()
    if args.config:
        loaded = json.load(open(args.config))
        start.update(loaded.get("config", loaded))
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        if args.mode == "score" and isinstance(scenes, range):
            print(evaluate(pool, start, scenes))
            return
        if args.mode == "score":
            for scene, result in zip(scenes, pool.map(_score_scene,
                                                      [(start, s) for s in scenes])):
                print(f"steps, rise, gap {scene}: balanced {result[0]} at {result[1]:.2f} s")
            return
        one_plus_one(lambda c: evaluate(pool, c, scenes), perturb, start, args.iterations,
                     np.random.default_rng(args.seed), args.out,
                     {"scenes": scenes if not isinstance(scenes, range) else
                      f"stunt seeds {scenes.start}-{scenes.stop - 1}"})


if __name__ == "__main__":
    main()
