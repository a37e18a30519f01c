"""Boundary-focused sampling against uniform perturbation on the same labelled budget: the
learning curve (held-out accuracy on uniform samples, and accuracy, recall and AUC on the
states the supervisor hands over in) of one controller. Writes
benchmarks/results/boundary.json.

    mjx-compose learn --model planar --out runs/planar-learned
    python benchmarks/boundary.py --starts runs/planar-learned/round-1/starts --controller fall

Both schemes start from the same start set (harvested hand-over states and the nominal
state, as `learn` builds it) with `learn`'s perturbation; the held-out uniform samples and
the hand-over states (push-recovery seeds 5000 on) are used by neither.
"""

from __future__ import annotations

import argparse
import pathlib
import time

import numpy as np

import envelope
import mjx_compose  # noqa: F401  (JAX set-up before jax is imported)
from controllers import make_controller
from mjx_compose.app import boundary, evaluate_job, learn_job
from mjx_compose.app.harvest import EVALUATION_OFFSETS, harvest
from mjx_compose.model import load_model
from mjx_compose.sampler import DIVERGED, SUCCESS
from mjx_compose.starts import load as load_starts

RESULTS = pathlib.Path(__file__).parent / "results" / "boundary.json"
TEST_OFFSET = 1 << 27  # held-out uniform samples' indices start here


def scores(decision, x, y) -> dict:
    d = decision(x)
    positive = y > 0
    predicted = d > 0
    return {"accuracy": round(float(np.mean(predicted == positive)), 4),
            "recall": round(float(np.sum(predicted & positive) / max(positive.sum(), 1)), 4),
            "auc": None if positive.all() or not positive.any()
            else round(float(evaluate_job.auc(d, positive)), 4)}


def on_chain(model, controller, runs: int, first_seed: int):
    found = harvest(model.name, range(first_seed, first_seed + runs), offsets=EVALUATION_OFFSETS)
    starts = found.starts[controller.name]
    x, outcome = evaluate_job.label_on_mjx(model, controller, starts,
                                           evaluate_job.labelling_config())
    kept = outcome != DIVERGED
    return x[kept], np.where(outcome[kept] == SUCCESS, 1, -1)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--controller", default="balance")
    parser.add_argument("--starts", type=pathlib.Path, required=True,
                        help="a folder of harvested start sets (`learn`'s round-1/starts)")
    parser.add_argument("--budgets", default="256,512,1024,2048")
    parser.add_argument("--test", type=int, default=2048, help="held-out uniform samples")
    parser.add_argument("--eval-runs", type=int, default=100)
    parser.add_argument("--eval-first-seed", type=int, default=5000)
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--out", type=pathlib.Path, default=RESULTS)
    args = parser.parse_args()
    model = load_model("planar")
    controller = make_controller("planar", args.controller)
    budgets = sorted(int(b) for b in args.budgets.split(","))
    harvested = {path.stem: load_starts(path, model) for path in sorted(args.starts.glob("*.npz"))}
    starts = learn_job._start_set(model, controller, harvested, 0)
    config = learn_job.default_sampler_config()
    test = boundary.label(model, controller, TEST_OFFSET + np.arange(args.test), config,
                          args.seed, starts)
    chain_x, chain_y = on_chain(model, controller, args.eval_runs, args.eval_first_seed)
    start = time.perf_counter()
    uniform = boundary.uniform(model, controller, budgets[-1], config, args.seed, starts)
    uniform_s = time.perf_counter() - start
    start = time.perf_counter()
    focused, _ = boundary.boundary_focused(model, controller, budgets[-1], config, args.seed,
                                           starts)
    focused_s = time.perf_counter() - start
    curve = []
    for budget in budgets:
        row = {"labelled": budget}
        for name, data in (("uniform", uniform), ("boundary", focused)):
            x, y = data.x[:budget], data.y[:budget]
            decision = boundary.fit(x, y)
            row[name] = {"held_out": scores(decision, test.x, test.y),
                         "on_chain": scores(decision, chain_x, chain_y),
                         "base_rate": round(float(np.mean(y > 0)), 4)}
        curve.append(row)
        print(f"{budget:>5} labelled: held-out accuracy uniform "
              f"{row['uniform']['held_out']['accuracy']:.3f} boundary "
              f"{row['boundary']['held_out']['accuracy']:.3f}; on-chain recall uniform "
              f"{row['uniform']['on_chain']['recall']:.3f} boundary "
              f"{row['boundary']['on_chain']['recall']:.3f}")
    results = {"controller": args.controller, "starts": str(args.starts), "seed": args.seed,
               "test_samples": int(len(test.y)), "test_base_rate": round(float(np.mean(test.y > 0)), 4),
               "on_chain_states": int(len(chain_y)),
               "on_chain_base_rate": round(float(np.mean(chain_y > 0)), 4),
               "eval_seeds": [args.eval_first_seed, args.eval_first_seed + args.eval_runs - 1],
               "screened": focused.screened, "uniform_s": round(uniform_s, 1),
               "boundary_s": round(focused_s, 1), "curve": curve}
    envelope.write(args.out, "boundary", results)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
