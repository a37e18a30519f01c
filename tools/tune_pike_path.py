"""Tune prone-to-kneel's pike path (its second way up, for a figure lying face down with the
arms along the body), the way its poses were found.

The starts are where limp falls leave the planar robot (`scenarios.fallen_state`, seeds of
`--seeds`). A candidate's four poses (pike, gather, hands under, push onto the knees; then
`poses.kneel_pose`) are played in MuJoCo C with the controller's PD servos and the joint
limit springs until the figure is `kneeling` (exactly the test kneel-to-crouch bids on) or
`--seconds` pass; from that state the supervisor (every automatic planar controller, manual
pre-conditions) runs 9 s, and the start counts when it goes kneel-to-crouch ->
crouch-to-stand -> balance and ends balanced. The score is the count, then a shaping term
(how near the kneel came, and how close the kneel handed over was to `poses.kneel_pose`).
Playing the poses outside JAX lets one compiled supervisor per worker serve every
candidate.

    python tools/tune_pike_path.py search --seeds 100:120 --iterations 300 --out pike.json
    python tools/tune_pike_path.py score --seeds 120:160 --config pike.json
"""

from __future__ import annotations

import argparse
import json
import multiprocessing

import numpy as np
from pose_player import play_phases
from random_search import one_plus_one

RANGE_DEG = {"hip": (-165, 45), "knee": (0, 165), "ankle": (-45, 50),
             "shoulder": (-80, 160), "elbow": (0, 120), "waist": (-45, 90)}
CHAIN = ["kneel-to-crouch", "crouch-to-stand", "balance"]
_WORKER: dict = {}


def current_config() -> dict:
    """The controller's pike path (`ProneToKneelConfig`) as a search config."""
    from controllers.prone_to_kneel import PIKE_POSES, default_config

    c = default_config()
    out = {}
    for name, seconds, blend in zip(PIKE_POSES, c.pike_durations, c.pike_blends):
        out.update({name: list(getattr(c, name)), name + "_s": seconds, name + "_blend": blend})
    return out


def _init(seconds: float) -> None:
    import jax
    import jax.numpy as jnp
    import mujoco

    import mjx_compose  # noqa: F401  (JAX set-up)
    from controllers import make_controller, poses
    from controllers.prone_to_kneel import (KNEEL_MIN_COM_HEIGHT, PIKE_POSES, POSE_JOINTS,
                                            kneeling)
    from controllers.registry import automatic_names
    from mjx_compose import sensors as sensing
    from mjx_compose.model import load_model
    from mjx_compose.supervisor import Supervisor

    model = load_model("planar")
    zero = jnp.zeros(3, jnp.float32)
    _WORKER.update(
        model=model, mujoco=mujoco, poses=poses, seconds=seconds,
        com_height=KNEEL_MIN_COM_HEIGHT, pose_names=PIKE_POSES, joints=POSE_JOINTS,
        supervisor=Supervisor(model, [make_controller(model, n)
                                      for n in automatic_names("planar")]),
        kneeling=jax.jit(lambda sd: kneeling(sensing.heading_frame(
            model, sensing.from_sensordata(model, sd, zero, zero)))),
        geoms={name: mujoco.mj_name2id(model.mj_model, mujoco.mjtObj.mjOBJ_GEOM, name)
               for name in ("knee_l_c", "knee_r_c", "hand_l_c", "hand_r_c", "head_c",
                            "torso_c")})


def _near_kneel(data) -> float:
    """How near the kneel the figure is, -1 to 1 (a mean of clipped terms: a gradient)."""
    model, g = _WORKER["model"], _WORKER["geoms"]
    touching = {data.contact[i].geom1 for i in range(data.ncon)} | \
               {data.contact[i].geom2 for i in range(data.ncon)}
    up = data.xmat[model.pelvis_body].reshape(3, 3)[:, 2]
    pitch, h = np.rad2deg(np.arctan2(up[0], up[2])), data.xpos[model.pelvis_body][2]
    sign = lambda ok: 1.0 if ok else -1.0  # noqa: E731
    com_up = (data.subtree_com[1][2] - _WORKER["com_height"]) / 0.05
    terms = [(h - 0.4) / 0.1, (0.7 - h) / 0.1, com_up,
             (pitch - 45) / 20, (85 - pitch) / 20,
             sign({g["knee_l_c"], g["knee_r_c"]} & touching),
             sign({g["hand_l_c"], g["hand_r_c"]} & touching),
             sign(not {g["head_c"], g["torso_c"]} & touching)]
    return float(np.mean(np.clip(terms, -1, 1)))


def play(config: dict, start) -> tuple[bool, float]:
    """(the chain got up, the shaped value) for one start."""
    from mjx_compose.app.scenarios import run_until_balanced

    model, mujoco, poses = _WORKER["model"], _WORKER["mujoco"], _WORKER["poses"]
    mj = model.mj_model
    phases = [(model.pose(dict(zip(_WORKER["joints"], config[n]))), config[n + "_s"],
               config[n + "_blend"]) for n in _WORKER["pose_names"]]
    phases.append((poses.kneel_pose(model), np.inf, 0.4))
    kp = model.per_joint(dict(poses.GROUND_KP, knee=250))
    kd = model.per_joint(dict(poses.GROUND_KD, knee=20))
    data = mujoco.MjData(mj)
    data.qpos[:], data.qvel[:] = start
    mujoco.mj_forward(mj, data)
    nearest = [-1.0]

    def on_step(step, data) -> bool:
        mujoco.mj_forward(mj, data)
        if step % 10 == 0:
            nearest[0] = max(nearest[0], _near_kneel(data))
        return step > 10 and bool(_WORKER["kneeling"](data.sensordata.astype(np.float32)))

    if not play_phases(model, data, phases, kp, kd, _WORKER["seconds"], on_step):
        return False, (nearest[0] + 1) / 2
    kneel = data.qpos[model.actuated_qpos].copy()
    supervisor = _WORKER["supervisor"]
    supervisor.reset(data.qpos.copy(), data.qvel.copy())
    balanced, _ = run_until_balanced(supervisor, 9.0, 0.5)
    chain = [link["controller"] for link in supervisor.record.chain()]
    if balanced and chain[:3] == CHAIN:
        return True, 3.0
    error = np.mean(np.abs(np.rad2deg(kneel - poses.kneel_pose(model))))
    return False, 2.0 + float(np.exp(-error / 30.0))


def _play(args):
    return play(*args)


def fallen_starts(seeds: range) -> list:
    import mjx_compose  # noqa: F401
    from mjx_compose.app.scenarios import fallen_state
    from mjx_compose.model import load_model

    model = load_model("planar")
    return [fallen_state(model, s) for s in seeds]


def perturb(config: dict, rng, scale: float) -> dict:
    from controllers.prone_to_kneel import PIKE_POSES, POSE_JOINTS

    c = json.loads(json.dumps(config))
    for name in PIKE_POSES:
        c[name] = [float(np.clip(v + rng.normal(0, 12 * scale), *RANGE_DEG[j]))
                   if rng.random() < 0.5 else v for v, j in zip(c[name], POSE_JOINTS)]
        c[name + "_s"] = float(np.clip(c[name + "_s"] + rng.normal(0, 0.1 * scale), 0.2, 1.5))
        c[name + "_blend"] = float(np.clip(c[name + "_blend"] + rng.normal(0, 0.08 * scale),
                                           0.1, min(c[name + "_s"], 1.0)))
    return c


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("mode", choices=("search", "score"))
    parser.add_argument("--seeds", default="100:120", help="fallen_state seeds, A:B")
    parser.add_argument("--config", help="a search's JSON (default: the controller's path)")
    parser.add_argument("--iterations", type=int, default=300)
    parser.add_argument("--seconds", type=float, default=5.0, help="to reach the kneel")
    parser.add_argument("--seed", type=int, default=4)
    parser.add_argument("--out", default="pike.json")
    args = parser.parse_args()
    a, b = map(int, args.seeds.split(":"))
    starts = fallen_starts(range(a, b))
    config = current_config()
    if args.config:
        loaded = json.load(open(args.config))
        config = loaded.get("config", loaded)
    pool = multiprocessing.get_context("spawn").Pool(2, _init, (args.seconds,))

    def evaluate(c):
        results = pool.map(_play, [(c, s) for s in starts])
        return sum(ok for ok, _ in results), -float(np.mean([v for _, v in results]))

    if args.mode == "score":
        print(f"seeds {args.seeds}: {evaluate(config)[0]} of {len(starts)} got up")
        return
    one_plus_one(evaluate, perturb, config, args.iterations, np.random.default_rng(args.seed),
                 args.out, {"seeds": args.seeds})


if __name__ == "__main__":
    main()
