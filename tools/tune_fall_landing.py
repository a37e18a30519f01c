"""Tune the pose a forward fall blends into once on hands and knees (`FallConfig.landing`,
`landing_blend`), the way its defaults were found.

What that pose does for the get-up (kneel at once for kneel-to-crouch, or go down onto the
chest in a way prone-to-kneel rises from well) depends on the whole chain, so a candidate
is scored through the supervisor (whole planar repertoire, manual pre-conditions) on
push-recovery runs, medium and large pushes, whose seeds the benchmark does not use: runs
that end upright and balanced within 10 s, then the mean time (a failure counts 11 s).

    python tools/tune_fall_landing.py search --seeds 1000:1050 --iterations 30 --out fall.json
    python tools/tune_fall_landing.py score --seeds 2000:2100 [--config fall.json]

Each candidate is a new controller object, so each costs one supervisor compile per
worker besides the simulation (about 50 s per candidate for 100 runs on 2 cores).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing

import numpy as np
from random_search import one_plus_one

BANDS = ("medium", "large")
# deg, in fall.LANDING_JOINTS order
LANDING_RANGE_DEG = ((-165, 45), (0, 165), (-45, 50), (-80, 160), (0, 120), (-45, 90))


def _score(args) -> tuple[int, float]:
    import controllers.fall as fall
    from controllers import make_controller, poses
    from controllers.registry import controller_names
    from mjx_compose.model import load_model
    from mjx_compose.app.scenarios import (PUSH_DURATION, PUSH_START, pelvis_push, random_push,
                                       run_until_balanced)
    from mjx_compose.supervisor import Supervisor

    config, runs = args
    model = load_model("planar")
    fall_config = dataclasses.replace(fall.default_config(), landing=tuple(config["landing"]),
                                      landing_blend=config["landing_blend"])
    supervisor = Supervisor(model, [fall.Fall(model, fall_config) if name == "fall"
                                    else make_controller("planar", name)
                                    for name in controller_names("planar")])
    successes, seconds = 0, 0.0
    for band, seed in runs:
        supervisor.reset(*poses.standing_state(model))
        push = pelvis_push(model, *random_push(model, seed, band))
        ok, t = run_until_balanced(supervisor, 10.0, 0.5, push, after=PUSH_START + PUSH_DURATION)
        successes += ok
        seconds += t if ok else 11.0
    return successes, seconds


def _evaluate(pool, config: dict, seeds: list[int]) -> tuple[int, float]:
    runs = [(band, seed) for band in BANDS for seed in seeds]
    halves = pool.map(_score, [(config, runs[0::2]), (config, runs[1::2])])
    return sum(h[0] for h in halves), round(sum(h[1] for h in halves) / len(runs), 3)


def _perturb(config: dict, rng, scale: float) -> dict:
    landing = list(config["landing"])
    for i, (lo, hi) in enumerate(LANDING_RANGE_DEG):
        if rng.random() < 0.4:
            landing[i] = round(float(np.clip(landing[i] + rng.normal(0, 12 * scale), lo, hi)), 1)
    blend = config["landing_blend"]
    if rng.random() < 0.3:
        blend = round(float(np.clip(blend * np.exp(rng.normal(0, 0.3 * scale)), 0.05, 1.0)), 3)
    return {"landing": landing, "landing_blend": blend}


def _defaults() -> dict:
    import controllers.fall as fall

    c = fall.default_config()
    return {"landing": list(c.landing), "landing_blend": c.landing_blend}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("job", choices=("search", "score"))
    parser.add_argument("--seeds", default="1000:1050", help="LO:HI, per band")
    parser.add_argument("--iterations", type=int, default=30)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--config", help="score: a search's JSON (default: the defaults)")
    parser.add_argument("--out", help="search: where the best candidate goes")
    args = parser.parse_args()
    lo, hi = (int(s) for s in args.seeds.split(":"))
    seeds = list(range(lo, hi))
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        if args.job == "score":
            config = json.load(open(args.config))["config"] if args.config else _defaults()
            ok, seconds = _evaluate(pool, config, seeds)
            print(f"{ok} of {len(BANDS) * len(seeds)} pushes end balanced within 10 s "
                  f"(mean {seconds} s)")
            return
        if not args.out:
            parser.error("search needs --out")
        one_plus_one(lambda config: _evaluate(pool, config, seeds), _perturb, _defaults(),
                     args.iterations, np.random.default_rng(args.seed), args.out,
                     {"seeds": args.seeds})

if __name__ == "__main__":
    main()
