"""The kip over many lying starts: the skeleton lies face up at rest in a pose the seed
draws (as `supine-rise`), the user asks for the kip as the run starts; it kicks itself into
the air and lands on its feet in the squat, crouch-to-stand and balance take it from
there; where the kip fails, the automatic repertoire (roll-over, prone-to-kneel, ...) gets
it up. Writes benchmarks/results/kip_skeleton.json.

    python benchmarks/kip.py [--runs 100] [--first-seed 9000]
        [--preconditions DIR [--learned-only]] [--picture-only]

A run is one `mjx-compose run --model skeleton --scenario kip --seed S` (20 s). Two rates:
how often the kip itself landed on its feet (it handed the figure straight to
crouch-to-stand), and how often the run ended upright and balanced. The kip was tuned on
other lying starts and compared and mended on the scenario's seeds 300-359
(docs/tuning.md); seeds 9000 and up are no tuning's. With `--preconditions`, the same seeds run again on learned
pre-conditions alone (`run ... --learned-only`); `--learned-only` runs only that series
and keeps the manual one already written. Writes docs/kip.png, one kip as a filmstrip.
"""

from __future__ import annotations

import argparse
import pathlib
import time

import numpy as np

import envelope
import mjx_compose  # noqa: F401  (JAX set-up before jax is imported)
from chair import kept_manual
from mjx_compose.app.scenarios import SUPINE_RISE_RANGES, run_scenario

RESULTS = pathlib.Path(__file__).parent / "results"
PICTURE = pathlib.Path(__file__).resolve().parents[1] / "docs" / "kip.png"
FRAMES_S = (0.0, 0.4, 0.7, 0.9, 1.05, 1.2, 1.35, 1.5, 1.65, 1.8, 2.1, 2.6)  # s, then standing


def draw(seed: int, path: pathlib.Path) -> None:
    """The kip of `seed` as a filmstrip (`viz.strobe`): the poses at `FRAMES_S` and the
    first moment balance holds it, seen side on."""
    from mjx_compose.app.scenarios import lying_heading
    from mjx_compose.model import load_model
    from viz.strobe import draw_strobe, filmstrip

    result, record = run_scenario("skeleton", "kip", seed, seconds=6.0, keep_record=True)
    arrays, model = record.arrays(), load_model("skeleton")
    steps = [int(round(t / model.dt)) for t in FRAMES_S]
    balance = next((link["start"] for link in result["chain"]
                    if link["controller"] == "balance"), None)
    steps += [int(round(balance / model.dt))] if balance is not None else []
    poses = [(arrays["qpos"][i], record.names[int(arrays["active"][i])]) for i in steps]
    draw_strobe(model, filmstrip(model, poses, 1.1, -lying_heading(seed)), path, title=(
        f"mjx-compose run --model skeleton --scenario kip --seed {seed}: "
        + ("the kip landed on its feet" if result["kip_landed"] else "the kip did NOT land")
        + f"; poses at {', '.join(f'{t:g}' for t in FRAMES_S)} s and as balance takes over"))


def kip(seed: int, preconditions) -> dict:
    result, _ = run_scenario("skeleton", "kip", seed, preconditions=preconditions,
                             learned_only=preconditions is not None)
    chain = result["chain"]
    balance = next((link["start"] for link in chain if link["controller"] == "balance"), None)
    return {"seed": seed, "kip_landed": result["kip_landed"],
            "ended_balanced": result["ended_balanced"],
            "balance_from_s": balance,
            "chain": " > ".join(link["controller"] for link in chain),
            "refused": [e["text"] for e in result["events"] if e["kind"] == "refused"],
            "real_time_factor": result["real_time_factor"]}


def series(seeds: list[int], preconditions, label: str) -> dict:
    runs = []
    for seed in seeds:
        runs.append(kip(seed, preconditions))
        if len(runs) % 10 == 0:
            print(f"{label}: {sum(r['kip_landed'] for r in runs)}/{len(runs)} kips landed, "
                  f"{sum(r['ended_balanced'] for r in runs)} ended balanced", flush=True)
    landed = [r["balance_from_s"] for r in runs if r["kip_landed"] and r["ended_balanced"]
              and r["balance_from_s"] is not None]
    return {"runs": len(runs),
            "kip_landed": sum(r["kip_landed"] for r in runs),
            "kip_landed_share": round(float(np.mean([r["kip_landed"] for r in runs])), 4),
            "ended_balanced": sum(r["ended_balanced"] for r in runs),
            "ended_balanced_share": round(float(np.mean([r["ended_balanced"] for r in runs])), 4),
            "balance_from_s_median": round(float(np.median(landed)), 2) if landed else None,
            "real_time_factor_median": float(np.median([r["real_time_factor"] for r in runs])),
            "misses": [r for r in runs if not (r["kip_landed"] and r["ended_balanced"])]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--first-seed", type=int, default=9000)
    parser.add_argument("--preconditions", help="also run learned-only with these")
    parser.add_argument("--out", type=pathlib.Path, default=RESULTS / "kip_skeleton.json")
    parser.add_argument("--picture-seed", type=int, default=1,
                        help="the seed docs/kip.png shows (the README's)")
    parser.add_argument("--learned-only", action="store_true",
                        help="run only the learned-only series, keeping the manual one "
                        "already in --out (which must be of the same seeds)")
    parser.add_argument("--picture-only", action="store_true",
                        help="only draw docs/kip.png")
    args = parser.parse_args()
    if args.picture_only:
        return draw(args.picture_seed, PICTURE)
    if args.learned_only and not args.preconditions:
        parser.error("--learned-only needs --preconditions")
    if args.runs < 1 or args.first_seed < 1:
        parser.error("--runs and --first-seed must be positive")
    seeds = list(range(args.first_seed, args.first_seed + args.runs))
    start = time.perf_counter()
    out = {"model": "skeleton", "seeds": [seeds[0], seeds[-1]], "ranges": SUPINE_RISE_RANGES}
    out["manual"] = (kept_manual(args.out, out) if args.learned_only
                     else series(seeds, None, "manual"))
    if args.preconditions:
        out["learned_only"] = series(seeds, args.preconditions, "learned-only")
        if args.learned_only:
            out["learned_only"]["run"] = envelope.provenance()
    out.update(preconditions=args.preconditions,
               learn=envelope.learn_summary(args.preconditions),
               wall_s=round(time.perf_counter() - start, 1))
    path = envelope.write(args.out, "kip", out)
    if not args.learned_only:
        draw(args.picture_seed, PICTURE)
    for name in ("manual", "learned_only"):
        if name in out:
            s = out[name]
            print(f"{name}: the kip landed on its feet in {s['kip_landed']}/{s['runs']}, "
                  f"ended balanced in {s['ended_balanced']}/{s['runs']}")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
