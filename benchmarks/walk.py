"""The walk scenario over many seeds: how often the planar robot walks 10 m without a fall
and stops balanced, at what speed; and, with a small push during the walk, how often it
ends balanced all the same (by balance, a protective step, or a fall and a get-up).
Writes benchmarks/results/walk.json. (The supervisor's cost against MuJoCo C alone is
`benchmarks/supervisor.py`'s; the real-time factor here is for information.)

    python benchmarks/walk.py [--runs 100] [--first-seed 6000] [--push-bands small,medium]

Seeds: the walk's gains were set from the standing state (no sway), stops asked at 3.0-3.5 s
(`docs/tuning.md`); the default seeds 6000-6099 vary the start (a sway of up to 0.1 rad/s)
and the push, and no tuning looked at them.
"""

from __future__ import annotations

import argparse
import pathlib
import statistics
import time

import envelope
import mjx_compose  # noqa: F401  (JAX set-up before jax is imported)
from controllers import make_controller
from controllers.registry import controller_names
from mjx_compose.app.scenarios import (PUSH_BANDS, PUSH_DURATION, WALK_COMMAND,
                                       WALK_DISTANCE, WALK_PUSH_WINDOW, WalkWatch,
                                       ended_balanced, pelvis_push, random_push,
                                       swaying_state, walk_distance_seconds)
from mjx_compose.model import load_model
from mjx_compose.supervisor import Supervisor, UserCommand

import numpy as np

RESULTS = pathlib.Path(__file__).parent / "results" / "walk.json"


def walk_once(supervisor: Supervisor, model, seed: int, band: str | None) -> dict:
    """One walk scenario run (as `mjx-compose run --scenario walk --seed S [--push-band B]`)."""
    push = None
    if band is not None:
        force, direction = random_push(model, seed, band)
        start = float(np.random.default_rng([seed, 2]).uniform(*WALK_PUSH_WINDOW))
        push = pelvis_push(model, force, direction, start, PUSH_DURATION)
    watch = WalkWatch(WALK_DISTANCE, supervisor.names.index("walk"), model.pelvis_body)
    supervisor.reset(*swaying_state(model, seed), [UserCommand(WALK_COMMAND, "walk")])
    record = supervisor.run(walk_distance_seconds(WALK_DISTANCE), push, on_step=watch)
    return {**watch.summary(), "ended_balanced": ended_balanced(record),
            "chain": " > ".join(link["controller"] for link in record.chain())}


def bench(supervisor, model, seeds, band) -> dict:
    runs, sim, wall = [], 0.0, 0.0
    for seed in seeds:
        start = time.perf_counter()
        runs.append(walk_once(supervisor, model, seed, band))
        wall += time.perf_counter() - start
        sim += supervisor.data.time
    speeds = [r["speed_mps"] for r in runs if r["reached"]]
    clean = [r["reached"] and not r["fell"] and r["ended_balanced"] for r in runs]
    out = {"runs": len(runs), "seeds": [seeds[0], seeds[-1]],
           "push_band": band, "push_range_n": PUSH_BANDS[band] if band else None,
           "walked_without_fall_fraction": round(
               sum(r["reached"] and not r["fell"] for r in runs) / len(runs), 3),
           "walked_and_stopped_balanced_fraction": round(sum(clean) / len(runs), 3),
           "ended_balanced_fraction": round(sum(r["ended_balanced"] for r in runs) / len(runs), 3),
           "speed_mps": ({"mean": round(statistics.mean(speeds), 3),
                          "min": round(min(speeds), 3), "max": round(max(speeds), 3)}
                         if speeds else None),
           "real_time_factor": round(sim / wall, 2),
           "failures": {str(s): r["chain"] for s, r in zip(seeds, runs)
                        if not r["ended_balanced"]}}
    print(f"push {band or 'none'}: walked {WALK_DISTANCE:g} m without a fall "
          f"{out['walked_without_fall_fraction']:.0%}, then stopped balanced "
          f"{out['walked_and_stopped_balanced_fraction']:.0%}, ended balanced "
          f"{out['ended_balanced_fraction']:.0%}; speed {out['speed_mps']}")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--first-seed", type=int, default=6000)
    parser.add_argument("--push-bands", default="small,medium",
                        help=f"comma-separated, of {', '.join(PUSH_BANDS)}")
    parser.add_argument("--out", type=pathlib.Path, default=RESULTS)
    args = parser.parse_args()
    bands = args.push_bands.split(",")
    if not set(bands) <= set(PUSH_BANDS):
        parser.error(f"--push-bands: known bands are {', '.join(PUSH_BANDS)}")
    model = load_model("planar")
    supervisor = Supervisor(model, [make_controller(model, n)
                                    for n in controller_names("planar")])
    start = time.perf_counter()
    supervisor.reset(*swaying_state(model, 0))
    supervisor.warm_up()
    compile_s = time.perf_counter() - start
    seeds = list(range(args.first_seed, args.first_seed + args.runs))
    results = {"distance_m": WALK_DISTANCE, "compile_s": round(compile_s, 2),
               "flat": bench(supervisor, model, seeds, None),
               "pushed": {band: bench(supervisor, model, seeds, band) for band in bands}}
    envelope.write(args.out, "walk", results)


if __name__ == "__main__":
    main()
