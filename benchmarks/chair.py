"""Sitting on a chair and rising from it over many random chairs: standing with its back
to a chair, the figure is asked to sit (stand-to-sit) and later to rise (sit-to-crouch,
then crouch-to-stand and balance take over). Writes benchmarks/results/chair_<model>.json.

    python benchmarks/chair.py [--model skeleton] [--runs 100] [--first-seed 9000]
        [--preconditions DIR [--learned-only]]

A run is one `mjx-compose run --scenario chair --seed S`: the seed draws the seat's
height and the gap between the ankles and the seat's front edge from the stunt's ranges
(`scenarios.random_chair`, `STUNT_RANGES`: what the chair controllers are sampled on); of
the tuning only balance's mend looked at seeds 9000 and up (docs/tuning.md). A run counts
when it sat (stand-to-sit handed over to sit-to-crouch, which starts only on command and
seated) and ended upright and balanced. With `--preconditions`, the same seeds run again with learned
pre-conditions alone (`run ... --learned-only`); this script's `--learned-only` runs only
that series and keeps the manual one already written.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time

import numpy as np

import envelope
import mjx_compose  # noqa: F401  (JAX set-up before jax is imported)
from mjx_compose.app.scenarios import STUNT_RANGES, random_chair, run_scenario

RESULTS = pathlib.Path(__file__).parent / "results"
SITTING_CHAIN = ["balance", "stand-to-sit", "sit-to-crouch", "crouch-to-stand", "balance"]


def sit_and_rise(model: str, seed: int, preconditions) -> dict:
    seat, gap = random_chair(seed)
    result, _ = run_scenario(model, "chair", seed, preconditions=preconditions,
                             learned_only=preconditions is not None)
    chain = [link["controller"] for link in result["chain"]]
    # sit-to-crouch is voluntary and starts only seated: in the chain, the figure sat.
    return {"seed": seed, "seat_height_m": seat, "chair_gap_m": gap,
            "sat": "sit-to-crouch" in chain,
            "ended_balanced": result["ended_balanced"], "chain": " > ".join(chain),
            "as_planned": chain == SITTING_CHAIN,
            "refused": [e["text"] for e in result["events"] if e["kind"] == "refused"],
            "real_time_factor": result["real_time_factor"]}


def series(model: str, seeds: list[int], preconditions, label: str) -> dict:
    runs = []
    for seed in seeds:
        runs.append(sit_and_rise(model, seed, preconditions))
        if len(runs) % 10 == 0:
            ok = sum(r["sat"] and r["ended_balanced"] for r in runs)
            print(f"{label}: {ok}/{len(runs)} sat, rose and ended balanced", flush=True)
    ok = [r for r in runs if r["sat"] and r["ended_balanced"]]
    return {"runs": len(runs), "sat_and_balanced": len(ok),
            "sat_and_balanced_share": round(len(ok) / len(runs), 4),
            "as_planned": sum(r["as_planned"] for r in runs),
            "real_time_factor_median": float(np.median([r["real_time_factor"] for r in runs])),
            "failures": [r for r in runs if not (r["sat"] and r["ended_balanced"])]}


def kept_manual(path: pathlib.Path, wanted: dict) -> dict:
    """The manual series already in `path`, run on the same model, seeds and ranges."""
    if not path.exists():
        raise SystemExit(f"--learned-only: no manual series in {path} to keep")
    kept = envelope.read(path)["results"]
    as_written = json.loads(json.dumps(wanted))  # tuples read back as lists
    if any(kept.get(k) != as_written[k] for k in ("model", "seeds", "ranges")):
        raise SystemExit(f"--learned-only: {path} holds another model's, seeds' or ranges' runs")
    return kept["manual"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", choices=("planar", "skeleton"), default="skeleton")
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--first-seed", type=int, default=9000)
    parser.add_argument("--preconditions", help="also run learned-only with these")
    parser.add_argument("--out", type=pathlib.Path, default=None,
                        help="default: benchmarks/results/chair_<model>.json")
    parser.add_argument("--learned-only", action="store_true",
                        help="run only the learned-only series, keeping the manual one "
                        "already in --out (which must be of the same seeds)")
    args = parser.parse_args()
    if args.learned_only and not args.preconditions:
        parser.error("--learned-only needs --preconditions")
    path = args.out or RESULTS / f"chair_{args.model}.json"
    seeds = list(range(args.first_seed, args.first_seed + args.runs))
    start = time.perf_counter()
    out = {"model": args.model, "seeds": [seeds[0], seeds[-1]],
           "ranges": {k: STUNT_RANGES[k] for k in ("seat_height", "chair_gap")}}
    out["manual"] = (kept_manual(path, out) if args.learned_only
                     else series(args.model, seeds, None, "manual"))
    if args.preconditions:
        out["learned_only"] = series(args.model, seeds, args.preconditions, "learned-only")
        if args.learned_only:
            out["learned_only"]["run"] = envelope.provenance()
    out.update(preconditions=args.preconditions,
               learn=envelope.learn_summary(args.preconditions),
               wall_s=round(time.perf_counter() - start, 1))
    path = envelope.write(path, "chair", out)
    for name in ("manual", "learned_only"):
        if name in out:
            s = out[name]
            print(f"{name}: {s['sat_and_balanced']}/{s['runs']} sat, rose and ended balanced")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
