"""The paper's stunt (Fig. 1) over many random layouts: sit, rise, walk to the stairs,
plunge and roll down them, get up. Writes benchmarks/results/stunt.json. With `--model
skeleton`, the skeleton's stunt (sit and rise on a chair the seed draws, pushed over by a
push the seed draws, fall, get up; `scenarios.SkeletonStuntWatch`), to
benchmarks/results/stunt_skeleton.json (no picture).

    python benchmarks/stunt.py [--runs 100] [--first-seed 8000]
        [--preconditions runs/planar-learned/preconditions]
    python benchmarks/stunt.py --model skeleton --first-seed 9000

Each seed draws the start's sway, the seat height, the chair's gap, the distance to the
stairs and their steps and rise (`scenarios.STUNT_RANGES`); no tuning looked at these
seeds (plunge-and-roll's searches ran on plunge layouts and stunt seeds 100-139,
`tools/tune_plunge.py`). A run counts when `stunt_completed`: the four voluntary
controllers took the figure in turn, the plunge was asked for on the landing, and it
ended upright and balanced. With `--preconditions`, the same seeds run a second time with
learned pre-conditions only (`--learned-only`). Writes docs/stunt.png, the first seed's
stunt as one picture.
"""

from __future__ import annotations

import argparse
import multiprocessing
import pathlib
import time

import envelope

ROOT = pathlib.Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "stunt.json"
PICTURE = ROOT / "docs" / "stunt.png"


def draw(seed: int, path: pathlib.Path) -> None:
    """The stunt of `seed` as one picture (`viz.strobe`)."""
    import mjx_compose  # noqa: F401
    from mjx_compose.app.scenarios import run_scenario, scenario_layout, scenario_scene
    from mjx_compose.model import with_scene
    from viz.strobe import draw_strobe, key_poses

    result, record = run_scenario("planar", "stunt", seed, keep_record=True)
    arrays = record.arrays()
    model = with_scene("planar", scenario_scene(scenario_layout("stunt", seed)))
    poses = key_poses(arrays["qpos"], arrays["active"], record.names)
    lay = result["layout"]
    draw_strobe(model, poses, path, title=(
        f"mjx-compose run --scenario stunt --seed {seed}: {lay['stair_steps']} steps of "
        f"{lay['stair_rise']:.2f} m; {'completed' if result['stunt_completed'] else 'NOT completed'}"))


def _run(args) -> dict:
    import mjx_compose  # noqa: F401  (JAX set-up before jax is imported)
    from mjx_compose.app.scenarios import run_scenario

    model_name, seed, preconditions = args
    result, _ = run_scenario(model_name, "stunt", seed, None, preconditions=preconditions,
                             learned_only=preconditions is not None)
    stunt = result["stunt"]
    return {"seed": seed, "completed": result["stunt_completed"],
            "ended_balanced": result["ended_balanced"], "layout": result["layout"],
            **({"stopped_m_before_edge": stunt["stopped_m_before_edge"]}
               if model_name == "planar" else
               {"push": {k: stunt[k] for k in ("push_force_n", "push_direction_deg",
                                               "push_start_s")}}),
            "chain": " > ".join(link["controller"] for link in result["chain"]),
            "refused": [e["text"] for e in result["events"] if e["kind"] == "refused"],
            "real_time_factor": result["real_time_factor"]}


def _series(pool, model_name, seeds, preconditions, label: str) -> dict:
    runs = []
    for run in pool.imap(_run, [(model_name, seed, preconditions) for seed in seeds]):
        runs.append(run)
        if len(runs) % 10 == 0:
            done = sum(r["completed"] for r in runs)
            print(f"{label}: {done}/{len(runs)} completed", flush=True)
    out = {"runs": len(runs), "completed": sum(r["completed"] for r in runs),
           "completed_share": round(sum(r["completed"] for r in runs) / len(runs), 4),
           "failures": [r for r in runs if not r["completed"]]}
    if model_name == "planar":
        out["stopped_m_before_edge"] = [r["stopped_m_before_edge"] for r in runs]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--first-seed", type=int, default=8000)
    parser.add_argument("--preconditions", help="also run learned-only with these")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--model", choices=("planar", "skeleton"), default="planar")
    parser.add_argument("--out", type=pathlib.Path, default=None,
                        help="default: benchmarks/results/stunt.json (the skeleton: "
                        "stunt_skeleton.json)")
    parser.add_argument("--learned-only", action="store_true",
                        help="with --preconditions, run only the learned-only series and keep "
                        "the manual one already in --out")
    parser.add_argument("--picture", type=pathlib.Path, default=PICTURE,
                        help="the planar robot's first stunt as one picture")
    args = parser.parse_args()
    planar = args.model == "planar"
    out = args.out or (RESULTS if planar else RESULTS.with_name("stunt_skeleton.json"))
    seeds = list(range(args.first_seed, args.first_seed + args.runs))
    start = time.perf_counter()
    if args.learned_only and not (args.preconditions and out.exists()):
        parser.error("--learned-only needs --preconditions and a manual series in --out")
    kept = envelope.read(out) if args.learned_only else {}
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        series = ({"manual": {"run": {k: kept.get(k) for k in ("command", "commit", "date")},
                              **kept["results"]["manual"]}} if args.learned_only
                  else {"manual": _series(pool, args.model, seeds, None, "manual")})
        if args.preconditions:
            series["learned_only"] = _series(pool, args.model, seeds, args.preconditions,
                                             "learned-only")
    envelope.write(out, "stunt", {"model": args.model, "seeds": [seeds[0], seeds[-1]], **series,
                                  "preconditions": args.preconditions,
                                  "learn": envelope.learn_summary(args.preconditions),
                                  **({"picture": str(args.picture.relative_to(ROOT))}
                                     if planar else {}),
                                  "wall_s": round(time.perf_counter() - start, 1)})
    for name, s in series.items():
        print(f"{name}: {s['completed']}/{s['runs']} stunts completed")
    if planar:
        draw(seeds[0], args.picture)
        print(f"wrote {args.picture}")


if __name__ == "__main__":
    main()
