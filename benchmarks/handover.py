"""Learned pre-conditions on the states the supervisor hands over in (`mjx-compose
evaluate`), with what `learn` cost per controller. Writes benchmarks/results/handover.json.

    mjx-compose learn --model planar --out runs/planar-learned
    python benchmarks/handover.py --learned runs/planar-learned --runs 300 --first-seed 5000 \
        [--stunt-runs 50 --stunt-first-seed 8000] [--mujoco-check 100] [--processes 2]

`learn` harvests push-recovery seeds 0-199 (two rounds of 100) and stunt seeds 0-79 (two
rounds of 40), so push seeds from 5000 on and stunt seeds from 8000 on are runs it never
saw. Both chains are judged: the hand-overs of a supervisor on manual pre-conditions, and
those of one on the learned ones alone; the stunt's hand the voluntary controllers the
figure too.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import pathlib

import envelope
import mjx_compose  # noqa: F401  (JAX set-up before jax is imported)
from mjx_compose.app import evaluate_job

RESULTS = pathlib.Path(__file__).parent / "results" / "handover.json"


def _evaluate(job) -> tuple[str, dict]:
    """One chain of one scenario, in a process of its own: a process that compiles every
    controller's labelling and tick programs for both chains and both scenarios runs out
    of JIT memory."""
    import mjx_compose  # noqa: F401  (JAX set-up before jax is imported)
    from mjx_compose.app import evaluate_job

    key, folder, runs, first_seed, chain, check, scenario = job
    result = evaluate_job.run(folder, runs, first_seed, chain, check, progress=False,
                              scenario=scenario)
    print(evaluate_job.table(result), flush=True)
    return key, result


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--learned", type=pathlib.Path, required=True,
                        help="a `mjx-compose learn` folder")
    parser.add_argument("--runs", type=int, default=300)
    parser.add_argument("--first-seed", type=int, default=5000)
    parser.add_argument("--stunt-runs", type=int, default=50, help="0: no stunt runs")
    parser.add_argument("--stunt-first-seed", type=int, default=8000)
    parser.add_argument("--mujoco-check", type=int, default=100)
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument("--out", type=pathlib.Path, default=RESULTS)
    args = parser.parse_args()
    report = json.loads((args.learned / "report.json").read_text())
    results = {"learn": {"settings": report["settings"], "wall_s": report["wall_s"],
                         "total_s": report.get("total_s", report["wall_s"]),
                         "controllers": report["controllers"]}}
    folder = args.learned / "preconditions"
    jobs = [(chain, folder, args.runs, args.first_seed, chain, args.mujoco_check,
             "push-recovery") for chain in evaluate_job.CHAINS]
    if args.stunt_runs:
        jobs += [(f"stunt:{chain}", folder, args.stunt_runs, args.stunt_first_seed, chain,
                  args.mujoco_check, "stunt") for chain in evaluate_job.CHAINS]
    context = multiprocessing.get_context("spawn")
    with context.Pool(args.processes, maxtasksperchild=1) as pool:
        results.update(pool.map(_evaluate, jobs, chunksize=1))
    envelope.write(args.out, "handover", results)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
