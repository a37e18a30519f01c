"""A figure's get-up scenarios over many seeds: lying face down at rest (the skeleton
facing the way the seed draws, `scenarios.lying_heading`), within 10 s; face up at rest,
within 15 s (the skeleton rolls onto its front first); and lying where a fall left it
(`getup-random`: pushed over in a direction the seed draws, only `default` acting), within
15 s; and the skeleton's `supine-rise` (lying face up in a pose the seed draws, rising
without rolling over: supine-to-crouch in place of roll-over), within 15 s. The skeleton also lies face down or up rolled 1-5 degrees
about its long axis (the seed draws the roll): a get-up that only works from a start that is
exactly symmetric fails there. How often it ends upright and balanced, and how long it
takes; the supervisor's real-time factor, and the same work's physics alone in MuJoCo C
(`mujoco.rollout`) as the peer. Writes benchmarks/results/getup_<model>.json.

    python benchmarks/getup.py [--model skeleton|planar] [--runs 100] [--first-seed 9000]
        [--scenarios supine-rise --add] [--learned-only DIR]

Seeds: the get-up's settings were chosen on the starts of docs/tuning.md; the default
seeds 9000-9099 draw headings and falls no tuning looked at.
"""

from __future__ import annotations

import argparse
import pathlib
import statistics
import time

import envelope
import mjx_compose  # noqa: F401  (JAX set-up before jax is imported)
import numpy as np
from controllers import make_controller, poses
from controllers.registry import automatic_names, known_names
from mjx_compose.app.scenarios import (GETUP_RANDOM_SECONDS, GETUP_SUPINE_SECONDS,
                                       load_preconditions, lying_heading, run_until_balanced,
                                       scenario_repertoire, start_state)
from mjx_compose.model import load_model
from mjx_compose.physics import turned
from mjx_compose.supervisor import Supervisor, SupervisorConfig
from supervisor import physics_peer

RESULTS = pathlib.Path(__file__).parent / "results"
HOLD = 0.5
SECONDS = {"getup-prone": 10.0, "getup-supine": GETUP_SUPINE_SECONDS,
           "getup-prone-rolled": 10.0, "getup-supine-rolled": GETUP_SUPINE_SECONDS,
           "getup-random": GETUP_RANDOM_SECONDS, "supine-rise": GETUP_SUPINE_SECONDS}
SCENARIOS = tuple(SECONDS)
# The scenarios that swap an alternate into the repertoire (`scenarios.scenario_repertoire`)
# run on a supervisor of their own.
OWN_REPERTOIRE = ("supine-rise",)
ROLL_DEG = (1.0, 5.0)


def scenarios(model) -> tuple[str, ...]:
    """The planar robot's lying starts are the same for every seed and it cannot roll; its
    falls differ."""
    return SCENARIOS if not model.planar else ("getup-random",)


def rolled_lying_state(model, face_down: bool, seed: int):
    """Lying at rest as in getup-prone (or getup-supine), rolled by `ROLL_DEG` degrees
    (either way, drawn from the seed) about the long axis before it settles."""
    rng = np.random.default_rng([seed, 5])
    roll = np.deg2rad(rng.uniform(*ROLL_DEG) * rng.choice([-1.0, 1.0]))
    angles = poses.prone_pose(model) if face_down else poses.supine_pose(model)
    qpos = poses.placed_qpos(model, angles, np.pi / 2 if face_down else -np.pi / 2, roll=roll)
    qpos, qvel = poses.settled_state(model, qpos, angles)
    return turned(model, qpos, lying_heading(seed)), qvel


def scenario_start(model, scenario: str, seed: int):
    if scenario.endswith("-rolled"):
        return rolled_lying_state(model, scenario == "getup-prone-rolled", seed)
    return start_state(model, scenario, seed)


def _supervisor(model, scenario: str, seed: int, preconditions=None) -> Supervisor:
    """The scenario's automatic repertoire, reset to its start: on manual pre-conditions,
    or with a folder of learned ones on those alone (`--learned-only`)."""
    _, alternates = scenario_repertoire(model.name, scenario)
    names = automatic_names(model.name, alternates)
    learned = {} if preconditions is None else load_preconditions(model, preconditions,
                                                                  known_names(model.name))
    learned = {n: pre for n, pre in learned.items() if n in names}
    missing = [n for n in names if n != "default" and n not in learned]
    if preconditions is not None and missing:
        raise SystemExit(f"{preconditions} has no learned pre-condition for {', '.join(missing)}")
    supervisor = Supervisor(model, [make_controller(model, n) for n in names], learned,
                            SupervisorConfig(outside_data="manual" if preconditions is None
                                             else "no"))
    supervisor.reset(*start_state(model, scenario, seed))
    return supervisor


def bench(supervisor: Supervisor, model, scenario: str, seeds: list[int]) -> dict:
    times, failures, sim, wall = [], {}, 0.0, 0.0
    for seed in seeds:
        supervisor.reset(*scenario_start(model, scenario, seed))
        began = time.perf_counter()
        balanced, at = run_until_balanced(supervisor, SECONDS[scenario], HOLD)
        wall += time.perf_counter() - began
        sim += supervisor.data.time
        if balanced:
            times.append(at - HOLD)
        else:
            failures[str(seed)] = " > ".join(l["controller"] for l in supervisor.record.chain())
    out = {"runs": len(seeds), "seeds": [seeds[0], seeds[-1]], "seconds": SECONDS[scenario],
           "balanced_fraction": round(len(times) / len(seeds), 3),
           "seconds_to_balance": ({"median": round(statistics.median(times), 2),
                                   "max": round(max(times), 2)} if times else None),
           "real_time_factor": round(sim / wall, 2), "failures": failures}
    print(f"{scenario}: ended balanced {out['balanced_fraction']:.0%} of {len(seeds)}, "
          f"{out['seconds_to_balance']}", flush=True)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--first-seed", type=int, default=9000)
    parser.add_argument("--model", choices=("skeleton", "planar"), default="skeleton")
    parser.add_argument("--out", type=pathlib.Path, default=None,
                        help="default: benchmarks/results/getup_<model>.json")
    parser.add_argument("--scenarios", help="comma-separated (default: all the model's)")
    parser.add_argument("--add", action="store_true",
                        help="keep the scenarios already in --out that this run does not "
                        "rerun; each new one records its own command")
    parser.add_argument("--learned-only", metavar="DIR",
                        help="run --scenarios on these learned pre-conditions alone instead, "
                        "into the file's `learned_only` (implies --add)")
    args = parser.parse_args()
    args.add = args.add or args.learned_only is not None
    if args.runs < 1 or args.first_seed < 1:
        parser.error("--runs and --first-seed must be positive (seed 0 lies along +x)")
    model = load_model(args.model)
    wanted = args.scenarios.split(",") if args.scenarios else list(scenarios(model))
    unknown = set(wanted) - set(scenarios(model))
    if unknown:
        parser.error(f"unknown scenarios for the {args.model}: {', '.join(sorted(unknown))}")
    out = args.out or RESULTS / f"getup_{args.model}.json"
    kept = envelope.read(out)["results"] if args.add and out.exists() else {}
    if args.learned_only:
        learned_only = dict(kept.get("learned_only", {}))
        for scenario in wanted:
            supervisor = _supervisor(model, scenario, args.first_seed, args.learned_only)
            supervisor.warm_up()
            learned_only[scenario] = {**bench(supervisor, model, scenario, list(range(
                args.first_seed, args.first_seed + args.runs))), "run": envelope.provenance(),
                "learn": envelope.learn_summary(args.learned_only)}
        envelope.write(out, "getup", {**kept, "learned_only": learned_only})
        return
    supervisor = _supervisor(model, "getup-random", args.first_seed)
    began = time.perf_counter()
    supervisor.warm_up()
    compile_s = time.perf_counter() - began
    seeds = list(range(args.first_seed, args.first_seed + args.runs))
    results = {"model": args.model, "hold_s": HOLD,
               "compile_s": round(compile_s, 2),
               **{scenario: bench(_supervisor(model, scenario, args.first_seed)
                                  if scenario in OWN_REPERTOIRE else supervisor,
                                  model, scenario, seeds)
                  for scenario in wanted},
               # The first get-up from supine, its first 5 s (the roll, the push-up, the rise).
               "physics_peer": physics_peer(supervisor, model, 5.0,
                                            start_state(model, "getup-supine", args.first_seed))}
    peer = results["physics_peer"]
    print(f"MuJoCo C alone: real-time factor {peer['mujoco_c_real_time_factor']}; the "
          f"supervisor {peer['supervisor_real_time_factor']} "
          f"({peer['supervisor_over_mujoco_c']} of C)")
    if args.add:
        for scenario in wanted:
            results[scenario]["run"] = envelope.provenance()
        results.update({k: v for k, v in kept.items()
                        if (k in SCENARIOS and k not in wanted) or k == "learned_only"})
    envelope.write(out, "getup", results)


if __name__ == "__main__":
    main()
