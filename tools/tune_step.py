"""Tune the protective step's and double-stance-to-crouch's timings and gains through the
supervisor, the way their defaults were found.

A candidate runs the whole planar repertoire (manual pre-conditions) on a grid of pushes
from about the most balance alone holds upward (forward and backward, 0.2 s at 0.5 s, as
in the benchmark) and scores by how many end held by balance for `HOLD` s within
`SECONDS` s without the fall controller ever taking over: recovered on its feet. Ties go
to the faster mean recovery (a failure counts `SECONDS`). The defaults were searched
while a step could start for any capture point within reach; its start region was
narrowed afterwards on held-out pushes (see the README), so with today's defaults most
of the grid goes straight to the fall controller.

    python tools/tune_step.py score                       # the defaults
    python tools/tune_step.py search --iterations 60 --out step.json
    python tools/tune_step.py score --config step.json

Only fields that no pre-condition reads are tuned, so a candidate recompiles just the
two tuned controllers' ticks per worker. Two worker processes (one per core).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing

import numpy as np
from random_search import one_plus_one

SECONDS, HOLD = 8.0, 0.5
FORWARD_N = tuple(range(140, 361, 20))
BACKWARD_N = tuple(range(260, 461, 40))
# field: (low, high); perturbed in proportion to the range
RANGES = {"swing_time": (0.18, 0.5), "clearance": (0.03, 0.16), "overshoot": (-0.05, 0.3),
          "max_forward": (0.45, 0.9), "max_backward": (0.3, 0.7),
          "stance_ankle_kp": (0.0, 600.0), "stance_hip_kp": (200.0, 1500.0),
          "trunk_pitch_deg": (-5.0, 20.0), "righting": (0.0, 1.5),
          "ankle_com_gain": (0.0, 3.0), "ankle_velocity_gain": (0.0, 0.8),
          "reach_share": (0.5, 1.0), "settle_time": (0.05, 0.5),
          "max_outside": (0.0, 0.15), "settled_speed": (0.05, 0.3),
          # double-stance-to-crouch's
          "dsc.catch_time": (0.6, 2.0), "dsc.gather_time": (0.3, 0.8),
          "dsc.crouch_time": (0.4, 1.2), "dsc.hip_height": (0.65, 0.9),
          "dsc.trunk_pitch_deg": (-5.0, 15.0), "dsc.com_gain": (0.5, 3.0),
          "dsc.com_damping": (0.1, 1.0), "dsc.clearance": (0.04, 0.12),
          "dsc.ankle_com_gain": (0.5, 3.0)}


def pushes() -> list[tuple[float, float]]:
    return [(f, 0.0) for f in FORWARD_N] + [(f, 180.0) for f in BACKWARD_N]


def _split(overrides: dict) -> tuple[dict, dict]:
    step = {k: v for k, v in overrides.items() if not k.startswith("dsc.")}
    return step, {k[4:]: v for k, v in overrides.items() if k.startswith("dsc.")}


def _supervisor(overrides: dict):
    from controllers import double_stance_to_crouch as dsc, make_controller
    from controllers import protective_step as ps
    from controllers.registry import controller_names
    from mjx_compose.model import load_model
    from mjx_compose.supervisor import Supervisor

    model = load_model("planar")
    step_fields, dsc_fields = _split(overrides)
    tuned = [ps.ProtectiveStep(model, dataclasses.replace(ps.default_config(), **step_fields)),
             dsc.DoubleStanceToCrouch(model, dataclasses.replace(dsc.default_config(),
                                                                 **dsc_fields))]
    by_name = {c.name: c for c in tuned}
    controllers = [by_name.get(n) or make_controller(model, n) for n in controller_names("planar")]
    return model, Supervisor(model, controllers)


def recovered_on_feet(supervisor, model, force: float, direction: float) -> tuple[bool, float]:
    from controllers import poses
    from mjx_compose.app.scenarios import PUSH_DURATION, PUSH_START, pelvis_push

    supervisor.reset(*poses.standing_state(model))
    push = pelvis_push(model, force, direction)
    balance, fall = supervisor.names.index("balance"), supervisor.names.index("fall")
    held_since = None
    while supervisor.data.time < SECONDS:
        t = supervisor.data.time
        supervisor.force = push(t)
        supervisor.step()
        if supervisor.active == fall or supervisor.diverged:
            return False, SECONDS
        holding = supervisor.active == balance and supervisor.manual_margins[balance] > 0
        held_since = (held_since if held_since is not None else t) if holding else None
        if held_since is not None and t > PUSH_START + PUSH_DURATION and t - held_since >= HOLD:
            return True, t
    return False, SECONDS


def _runs(args) -> list[tuple[bool, float, str]]:
    overrides, chunk = args
    model, supervisor = _supervisor(overrides)
    out = []
    for force, direction in chunk:
        ok, t = recovered_on_feet(supervisor, model, force, direction)
        chain = " > ".join(link["controller"] for link in supervisor.record.chain())
        out.append((ok, t, chain))
    return out


def evaluate(pool, overrides: dict, verbose: bool = False) -> tuple[int, float]:
    grid = pushes()
    halves = pool.map(_runs, [(overrides, grid[0::2]), (overrides, grid[1::2])])
    runs = [None] * len(grid)
    runs[0::2], runs[1::2] = halves
    if verbose:
        for (force, direction), (ok, t, chain) in zip(grid, runs):
            print(f"{force:5.0f} N {direction:5.0f} deg: {'ok' if ok else 'FAILED':6} "
                  f"{t:5.2f} s  {chain}")
    return sum(ok for ok, _, _ in runs), round(sum(t for _, t, _ in runs) / len(grid), 3)


def _perturb(config: dict, rng, scale: float) -> dict:
    out = dict(config)
    for name in rng.choice(sorted(RANGES), size=3, replace=False):
        lo, hi = RANGES[name]
        out[name] = float(np.clip(out[name] + rng.normal(0, 0.12 * scale) * (hi - lo), lo, hi))
    return out


def _defaults() -> dict:
    from controllers import double_stance_to_crouch as dsc, protective_step as ps

    step, gather = ps.default_config(), dsc.default_config()
    return {k: getattr(gather, k[4:]) if k.startswith("dsc.") else getattr(step, k)
            for k in RANGES}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("job", choices=("score", "search"))
    parser.add_argument("--config", help="JSON from a search (its 'config')")
    parser.add_argument("--iterations", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="step.json")
    args = parser.parse_args()
    start = _defaults()
    if args.config:
        with open(args.config) as f:
            start.update(json.load(f)["config"])
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        if args.job == "score":
            print(json.dumps({"score": evaluate(pool, start, verbose=True),
                              "pushes": len(pushes()),
                              "config": start}))
            return
        one_plus_one(lambda c: evaluate(pool, c), _perturb, start, args.iterations,
                     np.random.default_rng(args.seed), args.out,
                     {"pushes": pushes(), "seconds": SECONDS})


if __name__ == "__main__":
    main()
