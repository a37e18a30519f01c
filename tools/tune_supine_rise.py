"""Tune supine-to-crouch (the skeleton rising from its back without rolling over): its
poses and timings, the way they were found.

The starts lie face up at rest (the supine pose, flat and tilted a few degrees; lie-flat's
star; a relaxed pose). A candidate's poses (sagittal, both sides alike), then the held
squat, are played in MuJoCo C with the controller's PD servos and the joint-limit springs
(`pose_player.play_phases`) until crouch-to-stand's pre-conditions (exactly the test it
bids on) have held for `HOLD` s, or `--seconds` pass (the controller's roll feedback is not
played: the poses alone). With `--chain`, from that state the supervisor (the
skeleton's automatic repertoire, manual pre-conditions) runs 6 s and the start counts only
when crouch-to-stand then balance take it and it ends balanced. The score is the count,
then a shaping term (how near the crouch came: COM over the feet, pelvis up and
upright, the pre-conditions' margin, how long they held).

    python tools/tune_supine_rise.py search --iterations 300 --out rise.json
    python tools/tune_supine_rise.py score --config rise.json --chain   # other starts
"""

from __future__ import annotations

import argparse
import json
import multiprocessing

import numpy as np
from pose_player import play_phases
from random_search import one_plus_one

RANGE_DEG = {"hip": (-160, 40), "knee": (0, 160), "ankle": (-45, 45),
             "shoulder": (-80, 160), "elbow": (0, 120), "waist": (-40, 85),
             "neck": (-45, 60)}
HOLD = 0.3  # s: crouch-to-stand's pre-conditions hold this long, the squat held
_WORKER: dict = {}


def current_config() -> dict:
    from controllers.supine_to_crouch import POSE_JOINTS, POSES, default_config

    c = default_config()
    out = {"poses": list(POSES), "joints": list(POSE_JOINTS)}
    for i, name in enumerate(POSES):
        out.update({name: list(getattr(c, name)), name + "_s": c.durations[i],
                    name + "_blend": c.blends[i]})
    out["squat_blend"] = c.blends[len(POSES)]
    return out


def lying_starts(rolls_deg, kinds) -> list:
    """Face up at rest, tilted by each roll (degrees), in the pose kind of each (0 supine,
    1 lie-flat's star, 2 relaxed)."""
    import mjx_compose  # noqa: F401
    from controllers import poses
    from controllers.lie_flat import default_config, star_pose
    from mjx_compose.model import load_model

    model = load_model("skeleton")
    relaxed = model.pose({"hip": -20, "knee": 30, "elbow": 30, "waist": 10})
    kind_poses = [poses.supine_pose(model), star_pose(model, default_config()), relaxed]
    out = []
    for roll, kind in zip(rolls_deg, kinds):
        angles = kind_poses[kind]
        qpos = poses.placed_qpos(model, angles, -np.pi / 2, roll=np.deg2rad(roll))
        out.append(poses.settled_state(model, qpos, angles))
    return out


def _init(seconds: float, chain: bool) -> None:
    import jax
    import jax.numpy as jnp
    import mujoco

    import mjx_compose  # noqa: F401  (JAX set-up)
    from controllers import make_controller, poses
    from controllers.registry import automatic_names
    from mjx_compose import sensors as sensing
    from mjx_compose.model import load_model

    model = load_model("skeleton")
    crouch = make_controller(model, "crouch-to-stand")
    zero = jnp.zeros(3, jnp.float32)

    def margins(sd):
        return crouch.pre(sensing.from_sensordata(model, sd, zero, zero), None)

    supervisor = None
    if chain:
        from mjx_compose.supervisor import Supervisor
        supervisor = Supervisor(model, [make_controller(model, n)
                                        for n in automatic_names("skeleton")])
    from controllers.supine_to_crouch import KD, KP
    _WORKER.update(model=model, mujoco=mujoco, poses=poses, seconds=seconds,
                   margins=jax.jit(margins), supervisor=supervisor,
                   kp=model.per_joint(KP), kd=model.per_joint(KD))


def play(config: dict, start) -> tuple[bool, float]:
    """(it counts, the shaped value) for one start."""
    from mjx_compose.app.scenarios import run_until_balanced

    model, mujoco, poses = _WORKER["model"], _WORKER["mujoco"], _WORKER["poses"]
    mj = model.mj_model
    joints = config["joints"]
    phases = [(model.pose(dict(zip(joints, config[n]))), config[n + "_s"], config[n + "_blend"])
              for n in config["poses"]]
    phases.append((poses.held_squat_pose(model), np.inf, config["squat_blend"]))
    data = mujoco.MjData(mj)
    data.qpos[:], data.qvel[:] = start
    mujoco.mj_forward(mj, data)
    nearest, held = [-3.0], [0]

    def on_step(step, data) -> bool:
        if step % 5:
            return False
        mujoco.mj_forward(mj, data)
        pre = float(_WORKER["margins"](data.sensordata.astype(np.float32)))
        feet = data.geom_xpos[model.support_geoms, :2].mean(axis=0)
        behind = np.linalg.norm(data.subtree_com[model.pelvis_body, :2] - feet)
        upright = data.xmat[model.pelvis_body].reshape(3, 3)[2, 2]
        height = data.xpos[model.pelvis_body, 2]
        held[0] = held[0] + 5 if pre > 0 else 0
        steady = held[0] * model.dt / HOLD
        shaped = float(np.sum(np.clip([1 - behind / 0.2, (height - 0.12) / 0.2, upright, pre],
                                      -1, 1))) + min(steady, 1.0)
        nearest[0] = max(nearest[0], shaped)
        return step > 50 and steady >= 1.0

    if not play_phases(model, data, phases, _WORKER["kp"], _WORKER["kd"], _WORKER["seconds"],
                       on_step):
        return False, nearest[0]
    supervisor = _WORKER["supervisor"]
    if supervisor is None:
        return True, 5.0
    supervisor.reset(data.qpos.copy(), data.qvel.copy())
    balanced, _ = run_until_balanced(supervisor, 6.0, 0.5)
    chain = [link["controller"] for link in supervisor.record.chain()]
    return balanced and chain[:2] == ["crouch-to-stand", "balance"], 5.0 + balanced


def _play(args):
    return play(*args)


def perturb(config: dict, rng, scale: float) -> dict:
    c = json.loads(json.dumps(config))
    for name in c["poses"]:
        c[name] = [float(np.clip(v + rng.normal(0, 15 * scale), *RANGE_DEG[j]))
                   if rng.random() < 0.4 else v for v, j in zip(c[name], c["joints"])]
        c[name + "_s"] = float(np.clip(c[name + "_s"] * np.exp(rng.normal(0, 0.25 * scale)),
                                       0.1, 1.5))
        c[name + "_blend"] = float(np.clip(c[name + "_blend"] * np.exp(rng.normal(0, 0.25 * scale)),
                                           0.05, 1.0))
    c["squat_blend"] = float(np.clip(c["squat_blend"] * np.exp(rng.normal(0, 0.25 * scale)),
                                     0.05, 1.0))
    return c


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("mode", choices=("search", "score"))
    parser.add_argument("--config", help="a search's JSON (default: the controller's)")
    parser.add_argument("--iterations", type=int, default=300)
    parser.add_argument("--seconds", type=float, default=4.0, help="to reach the crouch")
    parser.add_argument("--chain", action="store_true",
                        help="count a start only when the supervisor then ends balanced")
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument("--out", default="rise.json")
    args = parser.parse_args()
    config = current_config()
    if args.config:
        loaded = json.load(open(args.config))
        config = {**config, **loaded.get("config", loaded)}
    if args.mode == "score":  # other starts: tilted -8 to 8 degrees, the pose drawn in turn
        rng = np.random.default_rng(78)
        starts = lying_starts(rng.uniform(-8.0, 8.0, 24), [k % 3 for k in range(24)])
    else:
        starts = lying_starts((0.0, 3.0, -5.0, 0.0, 4.0, -2.0), (0, 0, 0, 1, 2, 2))
    pool = multiprocessing.get_context("spawn").Pool(2, _init, (args.seconds, args.chain))

    def evaluate(c):
        results = pool.map(_play, [(c, s) for s in starts])
        return sum(ok for ok, _ in results), -float(np.mean([v for _, v in results]))

    if args.mode == "score":
        print(f"{evaluate(config)[0]} of {len(starts)} reached the crouch"
              + (" and ended balanced" if args.chain else ""))
        return
    one_plus_one(evaluate, perturb, config, args.iterations, np.random.default_rng(args.seed),
                 args.out, {"starts": "face up: supine 0, 3, -5 deg; star 0; relaxed 4, -2",
                            "chain": args.chain})


if __name__ == "__main__":
    main()
