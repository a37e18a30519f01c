"""Push-recovery under the supervisor: how often a figure ends upright and balanced, by push
band (the planar robot pushed forward or backward, the skeleton in any horizontal
direction), with manual pre-conditions (and, given learned ones, with them where their
data reaches, and with them alone: `learned-only`); the real-time factor, the cost of one
tick and of the bid inside it, and the same run's physics alone in MuJoCo C
(`mujoco.rollout`) as the peer. Writes benchmarks/results/supervisor.json
(supervisor_skeleton.json for the skeleton).

    python benchmarks/supervisor.py [--runs 100] [--preconditions runs/planar-learned/preconditions]
        [--variants manual,learned,learned-only]
    # pushes the controllers were never tuned on (the default seeds 0-99 were looked at):
    python benchmarks/supervisor.py --first-seed 2000 --out benchmarks/results/supervisor_2000.json
    # the skeleton (supervisor_skeleton.json), on pushes no tuning looked at:
    python benchmarks/supervisor.py --model skeleton --first-seed 9000 \
        --variants manual,learned-only --preconditions runs/skeleton-learned/preconditions

A run stops early once balance has held the figure with its manual pre-conditions true
for 0.5 s after the push has ended; otherwise it lasts 10 s (the skeleton: 20 s, for a
push its step does not catch fells it, and it must be got up from). Each band counts how
its runs ended: balance alone held, a protective step caught it, it fell and got up, or
it failed. The manual ones
(upright, both feet down, COM inside the support, slow) are the physical test in both
kinds of run, so a learned balance pre-condition does not grade its own runs. The
real-time factor counts stepping only (the one compile per supervisor is excluded and
reported separately, and 2 s of standing after it run untimed: the first steps after a
compile run slower).
"""

from __future__ import annotations

import argparse
import collections
import pathlib
import time

import numpy as np

import envelope
import mjx_compose  # noqa: F401  (JAX set-up before jax is imported)
import jax
from controllers import make_controller, poses
from controllers.registry import controller_names
from mjx_compose.model import load_model
from mjx_compose.app.scenarios import (PUSH_BANDS, PUSH_DURATION, PUSH_RECOVERY_SECONDS,
                                       PUSH_START, load_preconditions, pelvis_push,
                                       random_push, run_until_balanced)
from mjx_compose.supervisor import Supervisor, SupervisorConfig

RESULTS = pathlib.Path(__file__).parent / "results" / "supervisor.json"
SECONDS, HOLD = PUSH_RECOVERY_SECONDS, 0.5
WARM_SECONDS = 2.0


def recover(supervisor: Supervisor, model, force: float, direction: float) -> tuple[bool, float]:
    supervisor.reset(*poses.standing_state(model))
    return run_until_balanced(supervisor, SECONDS[model.name], HOLD,
                              pelvis_push(model, force, direction),
                              after=PUSH_START + PUSH_DURATION)


WAYS = ("balance held", "stepped", "fell and got up", "failed")


def recovery_way(ok: bool, chain: list[str]) -> str:
    """How a push run ended: balance alone held it, a protective step caught it without a
    fall, it fell and got up, or it did not end balanced."""
    if not ok:
        return "failed"
    if "fall" in chain:
        return "fell and got up"
    return "stepped" if "protective-step" in chain else "balance held"


def bench_bands(supervisor: Supervisor, model, runs: int, first_seed: int = 0) -> dict:
    out = {}
    for band in PUSH_BANDS:
        successes, chains, sim, wall = 0, collections.Counter(), 0.0, 0.0
        ways, failures = collections.Counter(), {}
        for seed in range(first_seed, first_seed + runs):
            force, direction = random_push(model, seed, band)
            start = time.perf_counter()
            ok, seconds = recover(supervisor, model, force, direction)
            wall += time.perf_counter() - start
            sim += seconds
            successes += ok
            names = [link["controller"] for link in supervisor.record.chain()]
            chains[("ok: " if ok else "FAILED: ") + " > ".join(names)] += 1
            ways[recovery_way(ok, names)] += 1
            if not ok:
                failures[seed] = " > ".join(names)
        out[band] = {"force_range_n": PUSH_BANDS[band], "runs": runs,
                     "seeds": [first_seed, first_seed + runs - 1],
                     "recovered_fraction": round(successes / runs, 3),
                     "real_time_factor": round(sim / wall, 2),
                     "ways": {way: ways[way] for way in WAYS},
                     "top_chains": dict(chains.most_common(5)), "failures": failures}
        print(f"{band:>7}: {successes}/{runs} recovered, real-time factor {sim / wall:.1f}")
    return out


def tick_and_bid_us(supervisor: Supervisor, repeats: int = 2000, rounds: int = 7) -> dict:
    """One tick of the active controller (sensors, every manual margin, the controller),
    and one bid, in us (median over rounds). With manual pre-conditions the bid is part of
    the tick: its cost is the tick compiled with `decide` minus without, timed in
    alternating rounds. With learned ones the host bids, asking the SVMs that can still
    win at the current state (timed alone), and `margins_us` is every SVM's margin and the
    bid on them, as a recording reads them."""
    programs = supervisor.tick_programs()
    tick, tick_args = programs["tick"]

    def per_call(fn, *args) -> float:
        start = time.perf_counter()
        for _ in range(repeats):
            jax.block_until_ready(fn(*args))
        return (time.perf_counter() - start) / repeats * 1e6

    ticks, bids, margins = [], [], []
    if "learned_bid" in programs:
        learned_bid, bid_args = programs["learned_bid"]
        every_margin, margin_args = programs["learned_margins"]
        for _ in range(rounds):
            ticks.append(per_call(tick, *tick_args))
            bids.append(per_call(learned_bid, *bid_args))
            margins.append(per_call(every_margin, *margin_args))
    else:
        without_bid, without_args = programs["tick_without_bid"]
        for _ in range(rounds):
            ticks.append(per_call(tick, *tick_args))
            bids.append(ticks[-1] - per_call(without_bid, *without_args))
    out = {"bid_us": round(float(np.median(bids)), 2),
           "tick_us": round(float(np.median(ticks)), 1)}
    if margins:
        out["margins_us"] = round(float(np.median(margins)), 1)
    return out


def physics_peer(supervisor: Supervisor, model, seconds: float = 5.0, start=None) -> dict:
    """MuJoCo C alone on the same work: one run's applied controls (PD torques, joint-limit
    springs, the push) replayed open loop through `mujoco.rollout` (one thread), against
    the supervisor stepping that run: from `start` (qpos, qvel) unpushed, else standing
    with a large-band push."""
    import mujoco
    import mujoco.rollout

    if start is None:
        force, direction = random_push(model, 0, "large")
        push = pelvis_push(model, force, direction)
        start = poses.standing_state(model)
    else:
        push = lambda time: np.zeros(3)  # noqa: E731
    supervisor.reset(*start)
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


VARIANTS = ("manual", "learned", "learned-only")


def kept_variants(out: pathlib.Path, model: str) -> dict:
    """The results already in `out` (for `--add`), or none; refuses another model's. Each
    variant keeps the command, commit and date that ran it."""
    if not out.exists():
        return {}
    env = envelope.read(out)
    kept = env["results"]
    if kept.get("model") != model:
        raise SystemExit(f"{out} holds the {kept.get('model')} robot's results, not {model}'s")
    for label in VARIANTS:
        if label in kept:
            kept[label].setdefault("run", {k: env.get(k) for k in ("command", "commit", "date")})
    return kept


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--preconditions", help="folder of learned pre-conditions")
    parser.add_argument("--first-seed", type=int, default=0,
                        help="pushes from seeds FIRST.. (e.g. 2000: pushes no tuning saw)")
    parser.add_argument("--model", choices=("planar", "skeleton"), default="planar")
    parser.add_argument("--out", type=pathlib.Path, default=None,
                        help="default: benchmarks/results/supervisor.json "
                             "(supervisor_skeleton.json for the skeleton)")
    parser.add_argument("--variants", default="manual,learned,learned-only",
                        help="which of manual, learned (manual answers outside the learned "
                        "data), learned-only to run")
    parser.add_argument("--add", action="store_true",
                        help="keep the variants already in --out that this run does not "
                        "rerun; each new one records its own command")
    args = parser.parse_args()
    wanted = args.variants.split(",")
    unknown = set(wanted) - set(VARIANTS)
    if unknown:
        parser.error(f"unknown variants: {', '.join(sorted(unknown))}")
    model = load_model(args.model)
    names = controller_names(args.model)
    out = args.out or RESULTS.with_name("supervisor.json" if args.model == "planar"
                                        else f"supervisor_{args.model}.json")
    results = {"model": args.model, "seconds": SECONDS[args.model], "push_seconds": PUSH_DURATION,
               "learn": envelope.learn_summary(args.preconditions)}
    kept = kept_variants(out, args.model) if args.add else {}
    variants = {"manual": ({}, "manual")}
    if args.preconditions:
        learned = load_preconditions(model, args.preconditions, names)
        variants["learned"] = (learned, "manual")
        variants["learned-only"] = (learned, "no")
    variants = {k: v for k, v in variants.items() if k in wanted}
    for label, (learned, outside) in variants.items():
        start = time.perf_counter()
        supervisor = Supervisor(model, [make_controller(model, n) for n in names], learned,
                                SupervisorConfig(outside_data=outside))
        supervisor.reset(*poses.standing_state(model))
        supervisor.warm_up()
        compile_s = time.perf_counter() - start
        supervisor.run(WARM_SECONDS)  # first steps after a compile run slower; not timed
        print(f"{label} pre-conditions ({', '.join(sorted(learned)) or 'all manual'}):")
        results[label] = {"learned": sorted(learned), "compile_s": round(compile_s, 2),
                          "bands": bench_bands(supervisor, model, args.runs, args.first_seed),
                          **tick_and_bid_us(supervisor), **physics_peer(supervisor, model)}
        if args.add:
            results[label]["run"] = envelope.provenance()
        r = results[label]
        print(f"   one bid {r['bid_us']} us, one tick {r['tick_us']} us; MuJoCo C alone on the "
              f"same run: real-time factor {r['mujoco_c_real_time_factor']} (supervisor / C: "
              f"{r['supervisor_over_mujoco_c']})")
    if args.add and not args.preconditions:
        results["learn"] = kept.get("learn")
    results.update({k: v for k, v in kept.items() if k in VARIANTS and k not in variants})
    envelope.write(out, "supervisor", results)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
