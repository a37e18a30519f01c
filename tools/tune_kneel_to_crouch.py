"""Tune kneel-to-crouch's poses and timings the way its defaults were found.

The kneels that matter are the ones the get-up chain really produces, so the search runs
through the supervisor (the whole planar repertoire, manual pre-conditions) from the
states in which kneel-to-crouch took over during push-recovery falls, and scores a
candidate by how many of those starts end upright and balanced (balance active, its
pre-conditions true for `HOLD` s) within `T_MAX` s, then by the mean time it took.

    # 1. kneels from push-recovery runs whose seeds the benchmark does not use
    python tools/tune_kneel_to_crouch.py collect --seeds 1000:1300 --out kneels.npz
    # 2. a (1+1) random search from the current defaults, on a training subset
    python tools/tune_kneel_to_crouch.py search --states kneels.npz --train 120 \
        --iterations 60 --out best.json
    # 3. the held-out kneels, defaults against the search's best
    python tools/tune_kneel_to_crouch.py score --states kneels.npz --skip 120 --config best.json

Each candidate is a new controller object, so each costs one supervisor compile per
worker (a few seconds) besides the simulation. Two worker processes (one per core).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing

import numpy as np
from random_search import one_plus_one

T_MAX, HOLD = 4.3, 0.3  # s: the time a push-recovery run has left once kneeling
POSES = ("tuck", "sit_back", "squat")
JOINT_RANGE_DEG = {"hip": (-165, 45), "knee": (0, 165), "ankle": (-45, 50),
                   "shoulder": (-80, 160), "elbow": (0, 120), "waist": (-45, 90)}


def _supervisor(overrides: dict | None = None):
    import controllers.kneel_to_crouch as k2c
    from controllers import make_controller
    from controllers.registry import controller_names
    from mjx_compose.model import load_model
    from mjx_compose.supervisor import Supervisor

    model = load_model("planar")
    config = dataclasses.replace(k2c.default_config(),
                                 **{k: tuple(v) for k, v in (overrides or {}).items()})
    controllers = [k2c.KneelToCrouch(model, config) if name == "kneel-to-crouch"
                   else make_controller("planar", name) for name in controller_names("planar")]
    return model, Supervisor(model, controllers)


def _collect(seeds: list[int]) -> list[tuple]:
    from mjx_compose.scenarios import pelvis_push, random_push, start_state

    model, supervisor = _supervisor()
    kneel = supervisor.names.index("kneel-to-crouch")
    found = []
    for seed in seeds:
        force, direction = random_push(model, seed, "medium" if seed % 2 else "large")
        push = pelvis_push(model, force, direction)
        supervisor.reset(*start_state(model, "push-recovery"))
        while supervisor.data.time < 8.0 and not supervisor.diverged:
            supervisor.force = push(supervisor.data.time)
            supervisor.step()
            if supervisor.active == kneel:
                found.append((seed, supervisor.data.qpos.copy(), supervisor.data.qvel.copy()))
                break
    return found


def _score(args) -> tuple[int, float]:
    """(starts that end balanced within T_MAX, mean seconds; a failure counts T_MAX + 1)."""
    from mjx_compose.scenarios import run_until_balanced

    overrides, qpos, qvel = args
    _, supervisor = _supervisor(overrides)
    successes, seconds = 0, []
    for qp, qv in zip(qpos, qvel):
        supervisor.reset(qp, qv)
        done, t = run_until_balanced(supervisor, T_MAX, HOLD)
        successes += done
        seconds.append(t if done else T_MAX + 1.0)
    return successes, float(np.mean(seconds))


def _perturb(config: dict, rng, scale: float) -> dict:
    from controllers.kneel_to_crouch import POSE_JOINTS

    new = {k: list(v) for k, v in config.items()}
    for key in POSES:
        for i, joint in enumerate(POSE_JOINTS):
            if rng.random() < 0.4:
                lo, hi = JOINT_RANGE_DEG[joint]
                new[key][i] = round(float(np.clip(new[key][i] + rng.normal(0, 8 * scale),
                                                  lo, hi)), 1)
    for key, lo, hi in (("durations", 0.1, 1.0), ("blends", 0.05, 0.8)):
        new[key] = [round(float(np.clip(d * np.exp(rng.normal(0, 0.12 * scale)), lo, hi)), 3)
                    if rng.random() < 0.5 else d for d in new[key]]
    return new


def _defaults() -> dict:
    import controllers.kneel_to_crouch as k2c

    c = k2c.default_config()
    return {k: list(getattr(c, k)) for k in (*POSES, "durations", "blends")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="job", required=True)
    collect = sub.add_parser("collect")
    collect.add_argument("--seeds", default="1000:1300")
    collect.add_argument("--out", required=True)
    search = sub.add_parser("search")
    search.add_argument("--states", required=True)
    search.add_argument("--train", type=int, default=120)
    search.add_argument("--iterations", type=int, default=60)
    search.add_argument("--scale", type=float, default=1.0)
    search.add_argument("--seed", type=int, default=0)
    search.add_argument("--out", required=True)
    score = sub.add_parser("score")
    score.add_argument("--states", required=True)
    score.add_argument("--skip", type=int, default=0, help="leave out the first SKIP states")
    score.add_argument("--config", help="a search's JSON (default: the current defaults)")
    args = parser.parse_args()

    with multiprocessing.get_context("spawn").Pool(2) as pool:
        if args.job == "collect":
            lo, hi = (int(s) for s in args.seeds.split(":"))
            seeds = list(range(lo, hi))
            found = sum(pool.map(_collect, [seeds[0::2], seeds[1::2]]), [])
            np.savez(args.out, seed=np.array([f[0] for f in found]),
                     qpos=np.stack([f[1] for f in found]), qvel=np.stack([f[2] for f in found]))
            print(f"{len(found)} kneels from {len(seeds)} pushes -> {args.out}")
            return
        states = np.load(args.states)
        order = np.random.default_rng(0).permutation(len(states["seed"]))
        qpos, qvel = states["qpos"][order], states["qvel"][order]

        def evaluate(config, lo, hi):
            mid = (lo + hi) // 2
            halves = pool.map(_score, [(config, qpos[lo:mid], qvel[lo:mid]),
                                       (config, qpos[mid:hi], qvel[mid:hi])])
            return (sum(h[0] for h in halves),
                    round(float(np.average([h[1] for h in halves],
                                           weights=[mid - lo, hi - mid])), 3))

        if args.job == "score":
            config = json.load(open(args.config))["config"] if args.config else {}
            n = len(qpos) - args.skip
            ok, seconds = evaluate(config, args.skip, len(qpos))
            print(f"{ok} of {n} kneels end balanced within {T_MAX} s (mean {seconds} s)")
            return
        one_plus_one(lambda config: evaluate(config, 0, args.train),
                     lambda config, rng, scale: _perturb(config, rng, args.scale * scale),
                     _defaults(), args.iterations, np.random.default_rng(args.seed), args.out,
                     {"train": args.train})

if __name__ == "__main__":
    main()
