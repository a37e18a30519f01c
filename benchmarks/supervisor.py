"""Push-recovery under the supervisor: how often the planar robot ends upright and balanced,
by push band, with manual (and, if given, learned) pre-conditions; the real-time factor and
the cost of one bid, and the same run's physics alone in MuJoCo C (`mujoco.rollout`) as
the peer. Writes benchmarks/results/supervisor.json.

    python benchmarks/supervisor.py [--runs 100] [--preconditions runs/demo/preconditions]

A run stops early once balance has held the figure with its pre-conditions true for 0.5 s
after the push; otherwise it lasts 10 s. The real-time factor counts stepping only (the
one compile per supervisor is excluded and reported separately).
"""

from __future__ import annotations

import argparse
import collections
import json
import pathlib
import time

import numpy as np

import mjx_compose  # noqa: F401
from controllers import make_controller, poses
from controllers.registry import controller_names
from mjx_compose.model import load_model
from mjx_compose.scenarios import (PUSH_BANDS, PUSH_DURATION, PUSH_START, pelvis_push,
                                   load_preconditions, random_push, run_until_balanced)
from mjx_compose.supervisor import Supervisor

RESULTS = pathlib.Path(__file__).parent / "results" / "supervisor.json"
SECONDS, HOLD = 10.0, 0.5


def recover(supervisor: Supervisor, model, force: float, direction: float) -> tuple[bool, float]:
    supervisor.reset(*poses.standing_state(model))
    return run_until_balanced(supervisor, SECONDS, HOLD, pelvis_push(model, force, direction),
                              after=PUSH_START + PUSH_DURATION)


def bench_bands(supervisor: Supervisor, model, runs: int) -> dict:
    out = {}
    for band in PUSH_BANDS:
        successes, chains, sim, wall = 0, collections.Counter(), 0.0, 0.0
        for seed in range(runs):
            force, direction = random_push(model, seed, band)
            start = time.perf_counter()
            ok, seconds = recover(supervisor, model, force, direction)
            wall += time.perf_counter() - start
            sim += seconds
            successes += ok
            chain = " > ".join(link["controller"] for link in supervisor.record.chain())
            chains[("ok: " if ok else "FAILED: ") + chain] += 1
        out[band] = {"force_range_n": PUSH_BANDS[band], "runs": runs,
                     "recovered_fraction": round(successes / runs, 3),
                     "real_time_factor": round(sim / wall, 2),
                     "top_chains": dict(chains.most_common(5))}
        print(f"{band:>7}: {successes}/{runs} recovered, real-time factor {sim / wall:.1f}")
    return out


def bid_cost_us(supervisor: Supervisor, repeats: int = 20000) -> dict:
    margins = np.linspace(-1, 1, len(supervisor.names))
    start = time.perf_counter()
    for _ in range(repeats):
        supervisor.choose(supervisor.eligibility(margins, 1.0, None))
    bid = (time.perf_counter() - start) / repeats * 1e6
    start = time.perf_counter()
    for _ in range(2000):
        supervisor._call(supervisor.active, False)
    tick = (time.perf_counter() - start) / 2000 * 1e6
    return {"bid_us": round(bid, 2), "tick_us": round(tick, 1)}


def physics_peer(supervisor: Supervisor, model, seconds: float = 5.0) -> dict:
    """MuJoCo C alone on the same work: one large-band push-recovery run's applied controls
    (PD torques, joint-limit springs, the push) replayed open loop through
    `mujoco.rollout` (one thread), against the supervisor stepping that run."""
    import mujoco
    import mujoco.rollout

    force, direction = random_push(model, 0, "large")
    push = pelvis_push(model, force, direction)
    supervisor.reset(*poses.standing_state(model))
    mj, data = model.mj_model, supervisor.data
    spec = (mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_QFRC_APPLIED
            | mujoco.mjtState.mjSTATE_XFRC_APPLIED)
    start_state = np.empty(mujoco.mj_stateSize(mj, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(mj, data, start_state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    steps = int(round(seconds / model.dt))
    controls = np.empty((steps, mujoco.mj_stateSize(mj, spec)))
    start = time.perf_counter()
    for i in range(steps):
        supervisor.force = push(data.time)
        supervisor.step()
        mujoco.mj_getState(mj, data, controls[i], spec)  # what that step applied
    supervised = time.perf_counter() - start
    rollout_data = mujoco.MjData(mj)
    start = time.perf_counter()
    mujoco.rollout.rollout(mj, rollout_data, start_state[None], controls[None],
                           control_spec=spec, nstep=steps)
    physics = time.perf_counter() - start
    return {"mujoco_c_real_time_factor": round(seconds / physics, 1),
            "supervisor_real_time_factor": round(seconds / supervised, 2),
            "supervisor_over_mujoco_c": round(physics / supervised, 3)}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--preconditions", help="folder of learned pre-conditions")
    args = parser.parse_args()
    model = load_model("planar")
    names = controller_names("planar")
    results = {"model": "planar", "seconds": SECONDS, "push_seconds": PUSH_DURATION}
    variants = {"manual": {}}
    if args.preconditions:
        variants["learned"] = load_preconditions(model, args.preconditions, names)
    for label, learned in variants.items():
        start = time.perf_counter()
        supervisor = Supervisor(model, [make_controller(model, n) for n in names], learned)
        supervisor.reset(*poses.standing_state(model))
        supervisor.warm_up()
        compile_s = time.perf_counter() - start
        print(f"{label} pre-conditions ({', '.join(sorted(learned)) or 'all manual'}):")
        results[label] = {"learned": sorted(learned), "compile_s": round(compile_s, 2),
                          "bands": bench_bands(supervisor, model, args.runs),
                          **bid_cost_us(supervisor), **physics_peer(supervisor, model)}
        r = results[label]
        print(f"   one bid {r['bid_us']} us, one tick {r['tick_us']} us; MuJoCo C alone on the "
              f"same run: real-time factor {r['mujoco_c_real_time_factor']} (supervisor / C: "
              f"{r['supervisor_over_mujoco_c']})")
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
