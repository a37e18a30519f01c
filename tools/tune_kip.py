"""Tune the kip (the skeleton kicking up from its back onto its feet): its poses, timings,
gains and the two feedback thresholds, the way they were found.

The starts lie face up at rest (`tune_supine_rise.lying_starts`: the supine pose, flat
and tilted a few degrees, lie-flat's star, a relaxed pose; and the kip scenario's own
lying poses for tuning seeds, `--scenario-seeds`). A candidate's poses (sagittal, both
sides alike: tuck, kick, fold), then the held squat, are played in MuJoCo C with the
controller's PD servos, its per-phase gains, its two feedback tests (the kick once the
pelvis has rolled back past `kick_up_z`, the fold once off the ground with the pelvis
above `fold_height`) and the joint-limit springs (`pose_player.play_phases`). A start
counts when, after a flight (no part touching for `min_flight` s), only the feet and
hands touch down and crouch-to-stand's pre-conditions (exactly the test it bids on) then
hold for `HOLD` s; with `--chain`, only when the supervisor (the automatic repertoire,
manual pre-conditions) then takes it through crouch-to-stand to balance within 6 s.
The score is the count, then a shaping term (how long it flew, how it touched down).

    python tools/tune_kip.py search --iterations 250 --scenario-seeds 300:312 --out kip.json
    python tools/tune_kip.py score --config kip.json --chain   # other starts
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from pose_player import play_phases
from random_search import one_plus_one
from tune_supine_rise import lying_starts

RANGE_DEG = {"hip": (-160, 40), "knee": (0, 160), "ankle": (-45, 45),
             "shoulder": (-80, 160), "elbow": (0, 120), "waist": (-40, 85),
             "neck": (-45, 60)}
HOLD = 0.3  # s: crouch-to-stand's pre-conditions hold this long, the squat held
FEET_AND_HANDS = {"foot_l", "foot_r", "hand_l", "hand_r"}
_WORKER: dict = {}


def current_config() -> dict:
    from controllers.kip import POSE_JOINTS, POSES, default_config

    c = default_config()
    out = {"poses": list(POSES), "joints": list(POSE_JOINTS),
           "kick_up_z": c.kick_up_z, "fold_height": c.fold_height,
           "squat_blend": c.blends[len(POSES)]}
    for i, name in enumerate(POSES):
        out.update({name: list(getattr(c, name)), name + "_s": c.durations[i],
                    name + "_blend": c.blends[i], name + "_gain": c.gains[i]})
    return out


def _setup(chain: bool) -> None:
    import jax
    import jax.numpy as jnp
    import mujoco

    import mjx_compose  # noqa: F401  (JAX set-up)
    from controllers import make_controller, poses
    from controllers.kip import KD, KP, default_config
    from controllers.registry import automatic_names
    from mjx_compose import sensors as sensing
    from mjx_compose.model import PART_GEOMS, load_model

    model = load_model("skeleton")
    crouch = make_controller(model, "crouch-to-stand")
    zero = jnp.zeros(3, jnp.float32)
    supervisor = None
    if chain:
        from mjx_compose.supervisor import Supervisor
        supervisor = Supervisor(model, [make_controller(model, n)
                                        for n in automatic_names("skeleton")])
    geom = lambda g: mujoco.mj_name2id(model.mj_model, mujoco.mjtObj.mjOBJ_GEOM, g)  # noqa: E731
    _WORKER.update(
        model=model, mujoco=mujoco, poses=poses, supervisor=supervisor,
        min_flight=default_config().min_flight, kp=model.per_joint(KP), kd=model.per_joint(KD),
        part_of={geom(g): p for p, gs in PART_GEOMS.items() for g in gs},
        margins=jax.jit(lambda sd: crouch.pre(sensing.from_sensordata(model, sd, zero, zero),
                                              None)))


def _touching(data) -> set:
    part_of = _WORKER["part_of"]
    n = data.ncon
    return {part_of[g] for g in (*data.contact.geom1[:n], *data.contact.geom2[:n])
            if g in part_of}


def play(config: dict, start, seconds: float = 3.0) -> tuple[bool, float, object]:
    """(it counts, the shaped value, the final MjData) for one start."""
    model, mujoco, poses = _WORKER["model"], _WORKER["mujoco"], _WORKER["poses"]
    mj, dt = model.mj_model, model.dt
    joints = config["joints"]
    phases = [(model.pose(dict(zip(joints, config[n]))), config[n + "_s"],
               config[n + "_blend"], config[n + "_gain"]) for n in config["poses"]]
    phases.append((poses.held_squat_pose(model), np.inf, config["squat_blend"], 1.0))
    data = mujoco.MjData(mj)
    data.qpos[:], data.qvel[:] = start
    mujoco.mj_forward(mj, data)
    run = {"phase": 0, "air": 0.0, "longest": 0.0, "flew": False, "bad": False,
           "landing": -1.0, "held": 0}

    names = [*config["poses"], "squat"]

    def advance_when(phase, data) -> bool:
        run["phase"] = phase
        if names[phase] == "tuck":
            return data.xmat[model.pelvis_body][8] < config["kick_up_z"]
        return (names[phase] == "kick" and not _touching(data)
                and data.xipos[model.pelvis_body][2] > config["fold_height"])

    def on_step(step, data) -> bool:
        if run["phase"] < names.index("kick"):
            return False
        parts = _touching(data)
        if not parts:
            run["air"] += dt
            run["longest"] = max(run["longest"], run["air"])
            run["flew"] |= run["air"] >= _WORKER["min_flight"]
            return False
        run["air"] = 0.0
        if not run["flew"]:
            return False
        if run["landing"] < 0:  # the first touch-down after the flight
            axes = data.xmat[model.pelvis_body].reshape(3, 3)
            pitch = np.degrees(np.arctan2(axes[0, 2], axes[2, 2]))
            run["landing"] = float(parts <= FEET_AND_HANDS) + max(0.0, 1 - abs(pitch - 20) / 120)
        run["bad"] |= not parts <= FEET_AND_HANDS
        if step % 5:
            return False
        mujoco.mj_forward(mj, data)
        pre = float(_WORKER["margins"](data.sensordata.astype(np.float32)))
        run["held"] = run["held"] + 5 if pre > 0 else 0
        return run["held"] * dt >= HOLD

    if play_phases(model, data, phases, _WORKER["kp"], _WORKER["kd"], seconds, on_step,
                   advance_when) and not run["bad"]:
        return True, 4.0 + run["landing"], data
    shaped = min(run["longest"], 0.1) / 0.1 + max(run["landing"], 0.0) - run["bad"]
    return False, shaped, data


def chained(data) -> bool:
    """Whether the supervisor then takes the crouch through crouch-to-stand to balance."""
    from mjx_compose.app.scenarios import run_until_balanced

    supervisor = _WORKER["supervisor"]
    supervisor.reset(data.qpos.copy(), data.qvel.copy())
    balanced, _ = run_until_balanced(supervisor, 6.0, 0.5)
    chain = [link["controller"] for link in supervisor.record.chain()]
    return balanced and chain[:2] == ["crouch-to-stand", "balance"]


def perturb(config: dict, rng, scale: float) -> dict:
    c = json.loads(json.dumps(config))
    jitter = lambda v, lo, hi: float(np.clip(v * np.exp(rng.normal(0, 0.3 * scale)), lo, hi))  # noqa: E731
    for name in c["poses"]:
        c[name] = [float(np.clip(v + rng.normal(0, 20 * scale), *RANGE_DEG[j]))
                   if rng.random() < 0.4 else v for v, j in zip(c[name], c["joints"])]
        for key, lo, hi in ((name + "_s", 0.05, 1.5), (name + "_blend", 0.03, 0.6),
                            (name + "_gain", 0.5, 5.0)):
            if rng.random() < 0.5:
                c[key] = jitter(c[key], lo, hi)
    for key, sd, lo, hi in (("kick_up_z", 0.05, -0.99, -0.3), ("fold_height", 0.08, 0.3, 1.2)):
        if rng.random() < 0.5:
            c[key] = float(np.clip(c[key] + rng.normal(0, sd * scale), lo, hi))
    return c


def scenario_starts(seeds) -> list:
    from mjx_compose.app.scenarios import supine_rise_state

    return [supine_rise_state(_WORKER["model"], s) for s in seeds]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("mode", choices=("search", "score"))
    parser.add_argument("--config", help="a search's JSON (default: the controller's)")
    parser.add_argument("--iterations", type=int, default=250)
    parser.add_argument("--scenario-seeds",
                        help="A:B: the kip scenario's lying starts of seeds A..B-1 as well "
                        "(default: 300:312 to search, 312:336 to score)")
    parser.add_argument("--chain", action="store_true",
                        help="count a start only when the supervisor then ends balanced")
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--out", default="kip.json")
    args = parser.parse_args()
    _setup(args.chain)
    config = current_config()
    if args.config:
        loaded = json.load(open(args.config))
        config = {**config, **loaded.get("config", loaded)}
    seeds = args.scenario_seeds or ("312:336" if args.mode == "score" else "300:312")
    lo, hi = map(int, seeds.split(":"))
    if args.mode == "score":  # other starts: tilted -8 to 8 degrees, the pose drawn in turn
        rng = np.random.default_rng(78)
        rig = lying_starts(rng.uniform(-8.0, 8.0, 24), [k % 3 for k in range(24)])
        for label, starts in (("rig starts", rig),
                              (f"kip-scenario starts (seeds {lo}-{hi - 1})",
                               scenario_starts(range(lo, hi)))):
            results = [play(config, s) for s in starts]
            ok = sum(good and (not args.chain or chained(data)) for good, _, data in results)
            print(f"{ok} of {len(starts)} {label} landed on their feet in the squat"
                  + (" and ended balanced" if args.chain else ""))
        return
    starts = (lying_starts((0.0, 3.0, -5.0, 0.0, 4.0, -2.0, 6.0, -7.0, 1.5, -3.5, 7.5, -1.0),
                           (0, 0, 0, 1, 2, 2, 0, 1, 2, 0, 1, 2))
              + scenario_starts(range(lo, hi)))

    def evaluate(c):
        results = [play(c, s)[:2] for s in starts]
        return sum(ok for ok, _ in results), -float(np.mean([v for _, v in results]))

    one_plus_one(evaluate, perturb, config, args.iterations, np.random.default_rng(args.seed),
                 args.out, {"starts": f"face up: 12 rig starts and kip-scenario seeds "
                            f"{lo}-{hi - 1}"})


if __name__ == "__main__":
    main()
