"""Tune sit-to-crouch's lean and lift poses, timings and gains through the supervisor, the
way its defaults were found.

A candidate runs the whole planar repertoire (manual pre-conditions) in the nominal chair
scene: stand-to-sit asked for at 0.3 s, sit-to-crouch at each of `COMMAND_TIMES` (so from
a figure still settling onto the seat as well as from one at rest), and scores by how many
runs end balanced `AFTER` s later. A local random search from the defaults (or `--config`)
with Gaussian steps; each candidate recompiles only sit-to-crouch's tick.

    python tools/tune_sit.py score                     # the defaults
    python tools/tune_sit.py search --iterations 20 --seed 1 --out sit.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np

import mjx_compose  # noqa: F401  (JAX set-up before jax is imported)
from controllers import make_controller, poses
from controllers.registry import controller_names
from controllers.sit_to_crouch import POSE_JOINTS, SitToCrouch, default_config
from controllers.stand_to_sit import chair_scene
from mjx_compose.app.scenarios import ended_balanced
from mjx_compose.model import load_model, with_scene
from mjx_compose.supervisor import Supervisor, UserCommand

COMMAND_TIMES = (3.2, 3.6, 4.5, 6.0)  # s; stand-to-sit is asked for at 0.3 s
AFTER = 4.0
# field: Gaussian step
STEPS = {**{f"{phase}_{j}": 6.0 for phase in ("lean", "lift") for j in POSE_JOINTS},
         "lean_seconds": 0.1, "lift_seconds": 0.1, "gain_scale": 0.08, "over_feet": 0.02}


def score(config) -> list[bool]:
    base = load_model("planar")
    trial = SitToCrouch(base, config)
    supervisor = Supervisor(with_scene("planar", chair_scene()),
                            [trial if n == trial.name else make_controller(base, n)
                             for n in controller_names("planar")])
    outcomes = []
    for at in COMMAND_TIMES:
        supervisor.reset(*poses.standing_state(base),
                         [UserCommand(0.3, "stand-to-sit"), UserCommand(at, trial.name)])
        outcomes.append(ended_balanced(supervisor.run(at + AFTER)))
    return outcomes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("mode", choices=("score", "search"))
    parser.add_argument("--config", help="a JSON file of SitToCrouchConfig fields to start from")
    parser.add_argument("--iterations", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", help="write the best config's fields here")
    args = parser.parse_args()
    start = default_config()
    if args.config:
        start = dataclasses.replace(start, **json.load(open(args.config)))
    best, best_score = start, sum(score(start))
    print(f"start: {best_score}/{len(COMMAND_TIMES)} ended balanced", flush=True)
    if args.mode == "search":
        rng = np.random.default_rng(args.seed)
        for k in range(args.iterations):
            step = {f: getattr(best, f) + rng.normal(0.0, s) for f, s in STEPS.items()}
            candidate = dataclasses.replace(best, **step)
            result = sum(score(candidate))
            print(f"{k}: {result}/{len(COMMAND_TIMES)}", flush=True)
            if result > best_score:
                best, best_score = candidate, result
    print(json.dumps({f: round(getattr(best, f), 3) for f in STEPS}))
    if args.out:
        with open(args.out, "w") as f:
            json.dump({f: round(getattr(best, f), 3) for f in STEPS}, f, indent=1)


if __name__ == "__main__":
    main()
