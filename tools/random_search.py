"""The (1+1) random search the tuning tools run: perturb the best candidate so far, keep
the perturbation when it scores higher, and save the best as JSON after each improvement.

A score is (successes, mean seconds): more successes win, then less time. Every third
step perturbs at half scale.
"""

from __future__ import annotations

import json
import time
from typing import Callable


def one_plus_one(evaluate: Callable[[dict], tuple], perturb: Callable, start: dict,
                 iterations: int, rng, out: str, info: dict) -> tuple[dict, tuple]:
    """`evaluate(config) -> (successes, seconds)`, `perturb(config, rng, scale) -> config`;
    `info` goes into the saved JSON beside the score and the config."""
    best, best_score = start, evaluate(start)
    print(f"defaults: {best_score}", flush=True)
    for it in range(iterations):
        began = time.perf_counter()
        candidate = perturb(best, rng, 1.0 if it % 3 else 0.5)
        result = evaluate(candidate)
        better = (result[0], -result[1]) > (best_score[0], -best_score[1])
        print(f"{it}: {result} {candidate} {'better' if better else ''} "
              f"({time.perf_counter() - began:.0f} s)", flush=True)
        if better:
            best, best_score = candidate, result
            with open(out, "w") as f:
                json.dump({"score": best_score, **info, "config": best}, f)
    print(f"best {best_score}: {json.dumps(best)}")
    return best, best_score
