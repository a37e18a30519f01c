"""Tune a get-up controller's poses and timings (kneel-to-crouch's or supine-to-kneel's),
the way their defaults were found.

The starts that matter are the ones the push-recovery chain really produces, so the search
runs through the supervisor (the whole planar repertoire, manual pre-conditions) from the
states in which the controller took over during push-recovery falls (or, with `collect
--scenario getup-random`, in get-ups from where a limp fall left the figure), and scores a
candidate by how many of those starts end upright and balanced (balance active, its
pre-conditions true for `HOLD` s) in the time that run had left (of push recovery's 10 s,
of getup-random's 15 s), then by the mean time it took (a failure counts that time plus
1 s). `--states` takes several collections, comma-separated.

    # 1. takeover states from push-recovery runs whose seeds the benchmark does not use
    python tools/tune_getup.py collect --controller supine-to-kneel --seeds 1000:1600 \
        --out supine.npz
    # 2. a (1+1) random search from the current defaults, on a training subset
    python tools/tune_getup.py search --controller supine-to-kneel --states supine.npz \
        --train 120 --iterations 40 --out best.json
    # 3. the held-out starts, defaults against the search's best
    python tools/tune_getup.py score --controller supine-to-kneel --states supine.npz \
        --skip 120 --config best.json
    # or one config entry at a time, over all the starts (how supine-to-kneel's landing
    # blend, `blends[3]`, was chosen: 0.2-0.3 s all end balanced, 0.42 s stalls some rolls)
    python tools/tune_getup.py scan --controller supine-to-kneel --states supine.npz \
        --field blends --index 3 --values 0.2,0.25,0.3,0.35,0.42,0.55

Each candidate is a new controller object, so each costs one supervisor compile per
worker (a few seconds) besides the simulation. Two worker processes (one per core).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import json
import multiprocessing

import numpy as np
from random_search import one_plus_one

SECONDS, HOLD = 10.0, 0.5  # the benchmark's push-recovery run
JOINT_RANGE_DEG = {"hip": (-165, 45), "knee": (0, 165), "ankle": (-45, 50),
                   "shoulder": (-80, 160), "elbow": (0, 120), "waist": (-45, 90),
                   "neck": (-50, 90)}
# name: (module, class, the config's pose fields)
TUNABLE = {"kneel-to-crouch": ("controllers.kneel_to_crouch", "KneelToCrouch",
                               ("tuck", "sit_back", "squat")),
           "supine-to-kneel": ("controllers.supine_to_kneel", "SupineToKneel",
                               ("tuck", "over", "push", "land"))}


def _supervisor(name: str, overrides: dict | None = None):
    from controllers import make_controller
    from controllers.registry import controller_names
    from mjx_compose.model import load_model
    from mjx_compose.supervisor import Supervisor

    module, cls, _ = TUNABLE[name]
    module = importlib.import_module(module)
    model = load_model("planar")
    config = dataclasses.replace(module.default_config(),
                                 **{k: tuple(v) for k, v in (overrides or {}).items()})
    controllers = [getattr(module, cls)(model, config) if n == name
                   else make_controller("planar", n) for n in controller_names("planar")]
    return model, Supervisor(model, controllers)


def _collect(args) -> list[tuple]:
    """(seed, takeover time, qpos, qvel, the run's seconds) of the first time the controller
    took over in each run: push-recovery (odd seeds medium pushes, even large) or
    getup-random (lying where a limp fall left the figure)."""
    from mjx_compose.app.scenarios import (GETUP_RANDOM_SECONDS, fallen_state, pelvis_push,
                                           random_push, start_state)

    name, scenario, seeds = args
    model, supervisor = _supervisor(name)
    index = supervisor.names.index(name)
    seconds = SECONDS if scenario == "push-recovery" else GETUP_RANDOM_SECONDS
    found = []
    for seed in seeds:
        if scenario == "push-recovery":
            force, direction = random_push(model, seed, "medium" if seed % 2 else "large")
            push = pelvis_push(model, force, direction)
            supervisor.reset(*start_state(model, "push-recovery"))
        else:
            push = lambda time: np.zeros(3)  # noqa: E731
            supervisor.reset(*fallen_state(model, seed))
        while supervisor.data.time < seconds - 2.0 and not supervisor.diverged:
            supervisor.force = push(supervisor.data.time)
            supervisor.step()
            if supervisor.active == index:
                found.append((seed, supervisor.data.time, supervisor.data.qpos.copy(),
                              supervisor.data.qvel.copy(), seconds))
                break
    return found


def _score(args) -> tuple[int, float]:
    """(starts that end balanced in the time left, mean seconds; a failure counts that + 1)."""
    from mjx_compose.app.scenarios import run_until_balanced

    name, overrides, time, qpos, qvel, run_seconds = args
    _, supervisor = _supervisor(name, overrides)
    successes, seconds = 0, []
    for t0, qp, qv, length in zip(time, qpos, qvel, run_seconds):
        supervisor.reset(qp, qv)
        left = length - t0
        done, t = run_until_balanced(supervisor, left, HOLD)
        successes += done
        seconds.append(t if done else left + 1.0)
    return successes, float(np.mean(seconds))


def _perturb(name: str, config: dict, rng, scale: float) -> dict:
    joints = importlib.import_module(TUNABLE[name][0]).POSE_JOINTS
    new = {k: list(v) for k, v in config.items()}
    for key in TUNABLE[name][2]:
        for i, joint in enumerate(joints):
            if rng.random() < 0.4:
                lo, hi = JOINT_RANGE_DEG[joint]
                new[key][i] = round(float(np.clip(new[key][i] + rng.normal(0, 8 * scale),
                                                  lo, hi)), 1)
    for key, lo, hi in (("durations", 0.1, 1.0), ("blends", 0.05, 0.8)):
        new[key] = [round(float(np.clip(d * np.exp(rng.normal(0, 0.12 * scale)), lo, hi)), 3)
                    if rng.random() < 0.5 else d for d in new[key]]
    return new


def _defaults(name: str) -> dict:
    c = importlib.import_module(TUNABLE[name][0]).default_config()
    return {k: list(getattr(c, k)) for k in (*TUNABLE[name][2], "durations", "blends")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="job", required=True)
    jobs = {job: sub.add_parser(job) for job in ("collect", "search", "score", "scan")}
    for job in jobs.values():
        job.add_argument("--controller", choices=sorted(TUNABLE), default="kneel-to-crouch")
    jobs["collect"].add_argument("--seeds", default="1000:1300")
    jobs["collect"].add_argument("--scenario", choices=("push-recovery", "getup-random"),
                                 default="push-recovery")
    jobs["collect"].add_argument("--out", required=True)
    for job in ("search", "score", "scan"):
        jobs[job].add_argument("--states", required=True, help="comma-separated: collect's files")
    search, score = jobs["search"], jobs["score"]
    search.add_argument("--train", type=int, default=120)
    search.add_argument("--iterations", type=int, default=60)
    search.add_argument("--scale", type=float, default=1.0)
    search.add_argument("--seed", type=int, default=0)
    search.add_argument("--out", required=True)
    score.add_argument("--skip", type=int, default=0, help="leave out the first SKIP states")
    score.add_argument("--config", help="a search's JSON (default: the current defaults)")
    scan = jobs["scan"]
    scan.add_argument("--field", required=True, help="a pose, durations or blends")
    scan.add_argument("--index", type=int, required=True, help="which entry of the field")
    scan.add_argument("--values", required=True, help="comma-separated values to try")
    args = parser.parse_args()
    name = args.controller

    with multiprocessing.get_context("spawn").Pool(2) as pool:
        if args.job == "collect":
            lo, hi = (int(s) for s in args.seeds.split(":"))
            seeds = list(range(lo, hi))
            found = sum(pool.map(_collect, [(name, args.scenario, seeds[0::2]),
                                            (name, args.scenario, seeds[1::2])]), [])
            np.savez(args.out, seed=np.array([f[0] for f in found]),
                     time=np.array([f[1] for f in found]),
                     qpos=np.stack([f[2] for f in found]), qvel=np.stack([f[3] for f in found]),
                     seconds=np.array([f[4] for f in found]))
            print(f"{len(found)} {name} takeovers from {len(seeds)} {args.scenario} runs "
                  f"-> {args.out}")
            return
        files = [np.load(path) for path in args.states.split(",")]
        time, qpos, qvel, run_seconds = (
            np.concatenate([f[key] if key in f else np.full(len(f["time"]), SECONDS)
                            for f in files]) for key in ("time", "qpos", "qvel", "seconds"))
        order = np.random.default_rng(0).permutation(len(time))
        time, qpos, qvel, run_seconds = time[order], qpos[order], qvel[order], run_seconds[order]

        def evaluate(config, lo, hi):
            mid = (lo + hi) // 2
            halves = pool.map(_score, [(name, config, time[a:b], qpos[a:b], qvel[a:b],
                                        run_seconds[a:b]) for a, b in ((lo, mid), (mid, hi))])
            return (sum(h[0] for h in halves),
                    round(float(np.average([h[1] for h in halves],
                                           weights=[mid - lo, hi - mid])), 3))

        if args.job == "scan":
            for value in (float(v) for v in args.values.split(",")):
                config = _defaults(name)
                if args.field not in config:
                    parser.error(f"--field must be one of {', '.join(config)}")
                config[args.field][args.index] = value
                ok, seconds = evaluate(config, 0, len(qpos))
                print(f"{args.field}[{args.index}] = {value}: {ok} of {len(qpos)} end balanced "
                      f"(mean {seconds} s)", flush=True)
            return
        if args.job == "score":
            config = json.load(open(args.config))["config"] if args.config else {}
            n = len(qpos) - args.skip
            ok, seconds = evaluate(config, args.skip, len(qpos))
            print(f"{ok} of {n} {name} starts end balanced in the time their run had left "
                  f"(mean {seconds} s)")
            return
        one_plus_one(lambda config: evaluate(config, 0, args.train),
                     lambda config, rng, scale: _perturb(name, config, rng, args.scale * scale),
                     _defaults(name), args.iterations, np.random.default_rng(args.seed),
                     args.out, {"controller": name, "train": args.train})

if __name__ == "__main__":
    main()
