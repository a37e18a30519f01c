"""Tune roll-over's roll (its reach, push and over poses and their timings), the way they
were found.

The starts lie face up at rest, in the supine pose and in lie-flat's star, flat or tilted
toward the near side (the right: the roll toward the left is its mirror image). A
candidate's poses, then the controller's face-down phases, are played in MuJoCo C with its
PD servos and the joint-limit springs (`pose_player.play_phases`); a start counts when the
pelvis ends facing down within roll-over's `face_down_deg`. The score is the count, then
how far down the pelvis faces on average.

    python tools/tune_roll_over.py search --iterations 300 --out roll.json
    python tools/tune_roll_over.py score --config roll.json   # 24 other starts

(The defaults were found by this search with lie-flat's star in place of the face-down
phases, from the search starts; docs/tuning.md.)
"""

from __future__ import annotations

import argparse
import json
import multiprocessing

import numpy as np
from pose_player import play_phases
from random_search import one_plus_one

POSES = ("reach", "push", "over")
# degrees, in ROLL_JOINTS order: the joints' ranges
LOW = (-80, -90, 0, -160, -60, 0, -80, -90, -160, -60, 0, -55, -50, -45, -60)
HIGH = (160, 90, 120, 45, 20, 165, 160, 90, 45, 20, 165, 55, 50, 90, 60)
_WORKER: dict = {}


def current_config() -> dict:
    from controllers.roll_over import default_config

    c = default_config()
    return {**{n: list(getattr(c, n)) for n in POSES},
            "durations": list(c.durations), "blends": list(c.blends)}


def lying_starts(supine_rolls_deg, star_rolls_deg=(), cycle_rolls_deg=()) -> list:
    """Lying face up at rest, tilted toward the right side by each roll (degrees): in the
    supine pose, in lie-flat's star, and cycling through supine, star and a relaxed pose."""
    import mjx_compose  # noqa: F401
    from controllers import poses
    from controllers.lie_flat import default_config, star_pose
    from mjx_compose.model import load_model

    model = load_model("skeleton")
    relaxed = model.pose({"hip": -20, "knee": 30, "elbow": 30, "waist": 10})
    kinds = [poses.supine_pose(model), star_pose(model, default_config()), relaxed]
    pairs = ([(kinds[0], r) for r in supine_rolls_deg] + [(kinds[1], r) for r in star_rolls_deg]
             + [(kinds[k % 3], r) for k, r in enumerate(cycle_rolls_deg)])
    out = []
    for angles, roll in pairs:
        qpos = poses.placed_qpos(model, angles, -np.pi / 2, roll=np.deg2rad(roll))
        out.append(poses.settled_state(model, qpos, angles))
    return out


def _init() -> None:
    import mujoco

    import mjx_compose  # noqa: F401
    from controllers import poses
    from controllers.roll_over import default_config, side_pose
    from mjx_compose.model import load_model

    model = load_model("skeleton")
    c = default_config()
    # the face-down phases as the controller plays them after the roll
    arms = (c.land_arms, c.bend_arms, c.hands_in_arms)
    tail = [(poses.face_down_pose(model, a, c.thighs_apart_deg), duration, blend)
            for a, duration, blend in zip(arms, [*c.face_down_durations, np.inf],
                                          c.face_down_blends)]
    _WORKER.update(model=model, mujoco=mujoco, side_pose=side_pose, tail=tail,
                   kp=model.per_joint(poses.GROUND_KP), kd=model.per_joint(poses.GROUND_KD))


def play(config: dict, start) -> float:
    """How far down the pelvis faces at the end (-1: straight down)."""
    model, mujoco = _WORKER["model"], _WORKER["mujoco"]
    roll = [(_WORKER["side_pose"](model, tuple(config[n]), "r"), config["durations"][i],
             config["blends"][i]) for i, n in enumerate(POSES)]
    phases = roll + _WORKER["tail"]
    data = mujoco.MjData(model.mj_model)
    data.qpos[:], data.qvel[:] = start
    seconds = sum(d for _, d, _ in phases[:-1]) + 1.0
    play_phases(model, data, phases, _WORKER["kp"], _WORKER["kd"], seconds)
    return float(data.xmat[model.pelvis_body].reshape(3, 3)[2, 0])


def _play(args):
    return play(*args)


def perturb(config: dict, rng, scale: float) -> dict:
    c = json.loads(json.dumps(config))
    for name in POSES:
        c[name] = [float(np.clip(v + rng.normal(0, 25 * scale), lo, hi))
                   if rng.random() < 0.3 else v for v, lo, hi in zip(c[name], LOW, HIGH)]
    for key in ("durations", "blends"):
        c[key] = [float(np.clip(v * np.exp(rng.normal(0, 0.3 * scale)), 0.1, 1.5))
                  if rng.random() < 0.3 else v for v in c[key]]
    return c


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("mode", choices=("search", "score"))
    parser.add_argument("--config", help="a search's JSON (default: the controller's)")
    parser.add_argument("--iterations", type=int, default=300)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--out", default="roll.json")
    args = parser.parse_args()
    config = current_config()
    if args.config:
        loaded = json.load(open(args.config))
        config = loaded.get("config", loaded)
    if args.mode == "score":  # other starts: tilted -1 to 8 degrees, the pose drawn in turn
        starts = lying_starts((), (), np.random.default_rng(77).uniform(-1.0, 8.0, 24))
    else:
        starts = lying_starts((0.0, 2.0, 5.0), (0.0, 4.0))
    from controllers.roll_over import default_config

    face_down = np.cos(np.deg2rad(default_config().face_down_deg))
    pool = multiprocessing.get_context("spawn").Pool(2, _init)

    def evaluate(c):
        facing = np.array(pool.map(_play, [(c, s) for s in starts]))
        return int((facing < -face_down).sum()), float(facing.mean()) + 1.0

    if args.mode == "score":
        print(f"{evaluate(config)[0]} of {len(starts)} ended face down")
        return
    one_plus_one(evaluate, perturb, config, args.iterations, np.random.default_rng(args.seed),
                 args.out, {"starts": "lying face up, tilted 0, 2, 5 degrees; star 0, 4"})


if __name__ == "__main__":
    main()
