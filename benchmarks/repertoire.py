"""The repertoire as the supervisor uses it: every hand-over over a set of scenario runs, as
a graph (controllers as nodes, hand-overs as edges with their counts and the share that
succeeded), drawn to docs/repertoire.png; and how often each scenario ended balanced.
Writes benchmarks/results/repertoire.json (the skeleton: repertoire_skeleton.json and
docs/repertoire_skeleton.png).

    python benchmarks/repertoire.py [--pushes 100] [--walks 50]
    python benchmarks/repertoire.py --model skeleton [--pushes 50] [--chairs 25] [--getups 10]

Runs (seeds no tuning looked at), manual pre-conditions throughout. The planar robot: push
recovery, `--pushes` seeds from 2000 in each band; the walk scenario, `--walks` seeds from
6000, each with a small push; sit-and-rise on 25 chairs (seats 0.38-0.48 m high, their
front edges 0.1-0.3 m behind the ankles); both get-up scenarios. The skeleton (20 s push
runs, any direction): push recovery, `--pushes` seeds from 9200 in each band; the chair
scenario, `--chairs` seeds from 9200; getup-prone, getup-supine, getup-random, supine-rise
and the stunt, `--getups` seeds from 9200 each.
"""

from __future__ import annotations

import argparse
import itertools
import pathlib
import time

import envelope
import mjx_compose  # noqa: F401  (JAX set-up before jax is imported)
import numpy as np
from controllers import make_controller, poses
from controllers.registry import controller_names
from mjx_compose.app.scenarios import (PUSH_BANDS, PUSH_DURATION, PUSH_RECOVERY_SECONDS,
                                       PUSH_START, WALK_COMMAND,
                                       WALK_DISTANCE, WALK_PUSH_WINDOW, WalkWatch,
                                       ended_balanced, pelvis_push, random_push,
                                       run_scenario, run_until_balanced, swaying_state,
                                       walk_distance_seconds)
from mjx_compose.model import load_model
from mjx_compose.supervisor import Supervisor, UserCommand
from viz.repertoire_graph import HandoverGraph, draw_png

ROOT = pathlib.Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "repertoire.json"
PICTURE = ROOT / "docs" / "repertoire.png"
SEAT_HEIGHTS, CHAIR_GAPS = (0.38, 0.40, 0.42, 0.45, 0.48), (0.1, 0.15, 0.2, 0.25, 0.3)
SKELETON_SEEDS = 9200
# supine-rise swaps supine-to-crouch in for roll-over; the stunt sits, rises, is pushed over.
SKELETON_GETUPS = ("getup-prone", "getup-supine", "getup-random", "supine-rise", "stunt")


def push_runs(supervisor, model, graph, seeds) -> dict:
    out = {}
    for band in PUSH_BANDS:
        ok = 0
        for seed in seeds:
            force, direction = random_push(model, seed, band)
            supervisor.reset(*poses.standing_state(model))
            balanced, _ = run_until_balanced(supervisor, PUSH_RECOVERY_SECONDS[model.name], 0.5,
                                             pelvis_push(model, force, direction),
                                             after=PUSH_START + PUSH_DURATION)
            graph.add_run(supervisor.record.events, balanced)
            ok += balanced
        out[band] = {"runs": len(seeds), "ended_balanced": ok}
        print(f"push {band}: {ok}/{len(seeds)} balanced", flush=True)
    return out


def walk_runs(supervisor, model, graph, seeds) -> dict:
    ok = 0
    for seed in seeds:
        force, direction = random_push(model, seed, "small")
        start = float(np.random.default_rng([seed, 2]).uniform(*WALK_PUSH_WINDOW))
        watch = WalkWatch(WALK_DISTANCE, supervisor.names.index("walk"), model.pelvis_body)
        supervisor.reset(*swaying_state(model, seed), [UserCommand(WALK_COMMAND, "walk")])
        record = supervisor.run(walk_distance_seconds(WALK_DISTANCE),
                                pelvis_push(model, force, direction, start, PUSH_DURATION),
                                on_step=watch)
        balanced = ended_balanced(record)
        graph.add_run(record.events, balanced)
        ok += balanced
    print(f"walk: {ok}/{len(seeds)} balanced", flush=True)
    return {"runs": len(seeds), "ended_balanced": ok}


def scenario_runs(graph) -> dict:
    out = {}
    for seat, gap in itertools.product(SEAT_HEIGHTS, CHAIR_GAPS):
        result, _ = run_scenario("planar", "sit-and-rise", seat_height=seat, chair_gap=gap)
        graph.add_run(result["events"], result["ended_balanced"])
        out.setdefault("sit-and-rise", []).append(
            {"seat_height_m": seat, "chair_gap_m": gap, "ended_balanced": result["ended_balanced"],
             "chain": " > ".join(link["controller"] for link in result["chain"])})
    for name in ("getup-prone", "getup-supine"):
        result, _ = run_scenario("planar", name)
        graph.add_run(result["events"], result["ended_balanced"])
        out[name] = {"ended_balanced": result["ended_balanced"],
                     "chain": " > ".join(link["controller"] for link in result["chain"])}
    sit = out["sit-and-rise"]
    print(f"sit-and-rise: {sum(r['ended_balanced'] for r in sit)}/{len(sit)} balanced", flush=True)
    return out


def seeded_runs(model_name: str, graph, scenario: str, seeds) -> dict:
    """`scenario` once per seed: how many ended balanced, and the chains of those that did
    not."""
    failed = {}
    for seed in seeds:
        result, _ = run_scenario(model_name, scenario, seed)
        graph.add_run(result["events"], result["ended_balanced"])
        if not result["ended_balanced"]:
            failed[seed] = " > ".join(link["controller"] for link in result["chain"])
    print(f"{scenario}: {len(seeds) - len(failed)}/{len(seeds)} balanced", flush=True)
    return {"runs": len(seeds), "ended_balanced": len(seeds) - len(failed), "failures": failed}


def skeleton_runs(supervisor, model, graph, args) -> dict:
    seeds = list(range(SKELETON_SEEDS, SKELETON_SEEDS + args.pushes))
    out = {"push-recovery": push_runs(supervisor, model, graph, seeds),
           "chair": seeded_runs(model.name, graph, "chair",
                                range(SKELETON_SEEDS, SKELETON_SEEDS + args.chairs))}
    for name in SKELETON_GETUPS:
        out[name] = seeded_runs(model.name, graph, name,
                                range(SKELETON_SEEDS, SKELETON_SEEDS + args.getups))
    return out


def planar_runs(supervisor, model, graph, args) -> dict:
    return {"push-recovery": push_runs(supervisor, model, graph,
                                       list(range(2000, 2000 + args.pushes))),
            "walk": walk_runs(supervisor, model, graph, list(range(6000, 6000 + args.walks))),
            **scenario_runs(graph)}


def _shown(path: pathlib.Path) -> str:
    """`path` relative to the repository where it lies inside it."""
    path = path.resolve()
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", choices=("planar", "skeleton"), default="planar")
    parser.add_argument("--pushes", type=int, default=None,
                        help="push runs per band (default: planar 100, skeleton 50)")
    parser.add_argument("--walks", type=int, default=50, help="planar: walk runs")
    parser.add_argument("--chairs", type=int, default=25, help="skeleton: chair runs")
    parser.add_argument("--getups", type=int, default=10, help="skeleton: runs per get-up")
    parser.add_argument("--out", type=pathlib.Path, default=None)
    parser.add_argument("--picture", type=pathlib.Path, default=None)
    args = parser.parse_args()
    planar = args.model == "planar"
    args.pushes = args.pushes or (100 if planar else 50)
    suffix = "" if planar else f"_{args.model}"
    out = args.out or RESULTS.with_name(f"repertoire{suffix}.json")
    picture = args.picture or PICTURE.with_name(f"repertoire{suffix}.png")
    model = load_model(args.model)
    supervisor = Supervisor(model, [make_controller(model, n)
                                    for n in controller_names(args.model)])
    supervisor.reset(*poses.standing_state(model))
    supervisor.warm_up()
    graph, start = HandoverGraph(), time.perf_counter()
    scenarios = (planar_runs if planar else skeleton_runs)(supervisor, model, graph, args)
    draw_png(graph, picture)
    seeds = {} if planar else {"first_seed": SKELETON_SEEDS}
    envelope.write(out, "repertoire", {"model": args.model, **seeds, "graph": graph.to_dict(),
                                       "scenarios": scenarios,
                                       "picture": _shown(picture),
                                       "wall_s": round(time.perf_counter() - start, 1)})
    print(f"wrote {out} and {picture}")


if __name__ == "__main__":
    main()
