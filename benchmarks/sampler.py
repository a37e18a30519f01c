"""Sampler throughput: MJX (one host device, all host devices) against MuJoCo C.

For each model, the balance controller labels the same perturbed starts four ways:
  (a) MJX sampler on one host device,
  (b) MJX sampler sharded over all host devices,
  (b') the same with every contact pair, not only balance's `sampled_contacts` (the feet),
  (c) MuJoCo C through `mujoco.rollout` with one thread per core, closed loop: each
      control step, the same JAX controller (the very same object, jitted and vmapped)
      turns the batch's sensordata into torques, then `rollout` advances every running
      figure one step. Identical starts: the same nominal state and the same random
      perturbation (push and target offsets) per sample.
It records steps/s and labelled samples/s, the ratio MJX / MuJoCo C, label agreement,
and cold and warm (cached) start-up times in fresh processes: seconds from the process's
first line until the sampler is ready, and until its first 64 labels are back.

    python benchmarks/sampler.py [--n-planar 2048] [--n-skeleton 2048] [--skip-startup]

Writes benchmarks/results/sampler.json and prints a table.
"""

from __future__ import annotations

import time

PROCESS_START = time.perf_counter()

import argparse
import os
import pathlib
import subprocess
import sys
import tempfile

import envelope
import mjx_compose  # noqa: F401  (sets up JAX first)
import jax
import jax.numpy as jnp
import mujoco
import mujoco.rollout
import numpy as np

from controllers import make_controller
from mjx_compose import physics, sensors as sensing
from mjx_compose.rollout import initial_memory
from mjx_compose.sampler import (DIVERGED, FAILURE, RUNNING, SUCCESS, Params, Sampler,
                                 default_config, random_perturbation)

RESULTS = pathlib.Path(__file__).resolve().parent / "results" / "sampler.json"
CONFIG = default_config()  # the chunk a user's `sample` runs
SEED = 0


def mjx_run(model, ctrl, n, devices, every_contact=False):
    """Labels n samples with the MJX sampler; returns outcomes, work steps and wall time."""
    sampler = Sampler(model, ctrl, CONFIG.chunk_size, devices=devices,
                      every_contact=every_contact)
    sampler.run(np.arange(64), CONFIG, SEED + 1)  # compile / warm up: one program for any chunk
    start = time.perf_counter()
    parts = [sampler.run(np.arange(s, min(s + CONFIG.chunk_size, n)), CONFIG, SEED)
             for s in range(0, n, CONFIG.chunk_size)]
    wall = time.perf_counter() - start
    outcome = np.concatenate([p.outcome for p in parts])
    steps = np.concatenate([p.steps for p in parts]).astype(np.int64)
    perturb = int(round(CONFIG.perturb_seconds / model.dt))
    return outcome, int(np.sum(steps + perturb)), wall


class CPeer:
    """Closed-loop rollouts in MuJoCo C with the shared JAX controller computing torques."""

    def __init__(self, model, ctrl, n):
        self.model, self.ctrl, self.n = model, ctrl, n
        mj = model.mj_model
        self.spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.control_spec = (mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_QFRC_APPLIED
                             | mujoco.mjtState.mjSTATE_XFRC_APPLIED)
        qpos, qvel = ctrl.nominal_state(model)
        data = mujoco.MjData(mj)
        data.qpos[:], data.qvel[:] = qpos, qvel
        mujoco.mj_forward(mj, data)
        state = np.empty(mujoco.mj_stateSize(mj, self.spec))
        mujoco.mj_getState(mj, data, state, self.spec)
        self.initial_state = state
        self.initial_sensordata = data.sensordata.copy()
        self.threads = [mujoco.MjData(mj) for _ in range(os.cpu_count() or 1)]
        params = Params.of(CONFIG, SEED, model.dt)
        keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(params.seed), i))(
            jnp.arange(n))
        self.force, self.offset, _ = jax.vmap(
            lambda k: random_perturbation(model, params, k))(keys)
        self.params = params
        mjx_data = physics.make_data(model, qpos, qvel)
        obs = sensing.read(model, mjx_data)
        self.nominal_command, _ = ctrl.act(obs, physics.state_of(mjx_data),
                                           initial_memory(ctrl, mjx_data), 0.0)
        self.step_fn = jax.jit(jax.vmap(self._control))

    def _control(self, sensordata, prev_vel, qpos, qvel, memory, settled, step, force, offset):
        """One control step for one figure: torques + the sampler's outcome bookkeeping."""
        model, ctrl, params = self.model, self.ctrl, self.params
        com_vel = sensordata[sensing._sensor_slice(model, "com_vel")]
        pelvis_vel = sensordata[sensing._sensor_slice(model, "pelvis_vel")]
        # No MuJoCo sensor reports accelerations without the acc stage: finite differences.
        obs = sensing.from_sensordata(model, sensordata, (com_vel - prev_vel[0]) / model.dt,
                                      (pelvis_vel - prev_vel[1]) / model.dt)
        state = physics.State(qpos, qvel, jnp.zeros(()))
        perturbing = step < params.perturb_steps
        at_start = step == params.perturb_steps
        fresh = ctrl.init_memory(physics.joint_angles(model, qpos))
        memory = jax.tree.map(lambda a, b: jnp.where(at_start, a, b), fresh, memory)
        command, new_memory = ctrl.act(obs, state, memory, (step - params.perturb_steps) * model.dt)
        push = self.nominal_command._replace(target=self.nominal_command.target + offset)
        command = jax.tree.map(lambda a, b: jnp.where(perturbing, a, b), push, command)
        tau = physics.pd_torque(model, qpos, qvel, command)
        springs = physics.limit_spring_torque(model, qpos, qvel)
        qfrc = jnp.zeros(model.mj_model.nv).at[model.actuated_dofs].set(springs)
        xfrc = physics.pelvis_force(model, jnp.where(perturbing, force, 0.0)).reshape(-1)
        in_control = ~perturbing
        settled = jnp.where(in_control & ctrl.post(obs, state), settled + 1, 0)
        failed = in_control & ~ctrl.expected(obs, state, new_memory)
        control_steps = step + 1 - params.perturb_steps
        finite = jnp.all(jnp.isfinite(qpos)) & jnp.all(jnp.abs(qvel) < 1e4)
        outcome = jnp.select([~finite, settled >= params.settle_steps, failed,
                              control_steps >= params.max_steps],
                             [DIVERGED, SUCCESS, FAILURE, FAILURE], RUNNING)
        controls = jnp.concatenate([tau, qfrc, xfrc])
        return controls, jnp.stack([com_vel, pelvis_vel]), new_memory, settled, outcome

    def run(self):
        mj, n = self.model.mj_model, self.n
        nq, nv = mj.nq, mj.nv
        state = np.tile(self.initial_state, (n, 1))
        sensordata = np.tile(self.initial_sensordata, (n, 1))
        prev_vel = np.zeros((n, 2, 3), np.float32)
        angles = jnp.asarray(np.tile(self.initial_state[1:1 + nq][self.model.actuated_qpos], (n, 1)))
        memory = jax.vmap(self.ctrl.init_memory)(angles)
        settled = np.zeros(n, np.int32)
        step = np.zeros(n, np.int32)
        outcome = np.full(n, RUNNING, np.int32)
        work = 0
        start = time.perf_counter()
        while np.any(outcome == RUNNING):
            qpos, qvel = state[:, 1:1 + nq], state[:, 1 + nq:1 + nq + nv]
            controls, vel, memory, new_settled, new_outcome = jax.device_get(self.step_fn(
                sensordata.astype(np.float32), prev_vel, qpos.astype(np.float32),
                qvel.astype(np.float32), memory, settled, step, self.force, self.offset))
            running = outcome == RUNNING
            outcome = np.where(running, new_outcome, outcome)
            still = outcome == RUNNING
            idx = np.flatnonzero(still)
            if len(idx) == 0:
                break
            new_state, new_sensor = mujoco.rollout.rollout(
                mj, self.threads, state[idx], controls[idx].astype(np.float64)[:, None, :],
                control_spec=self.control_spec, nstep=1, persistent_pool=True)
            state[idx], sensordata[idx] = new_state[:, 0], new_sensor[:, 0]
            prev_vel[idx], settled[idx] = vel[idx], new_settled[idx]
            step[idx] += 1
            work += len(idx)
        wall = time.perf_counter() - start
        return outcome, work, wall


def startup_probe(model_name: str) -> str:
    """Seconds from a fresh process's first line (imports included) until its sampler is
    compiled and ready, and until its first labelled chunk of 64 samples is back."""
    model = mjx_compose.load_model(model_name)
    sampler = Sampler(model, make_controller(model_name, "balance"), 64)
    sampler.prepare()
    ready = time.perf_counter() - PROCESS_START
    sampler.run(np.arange(64), CONFIG, SEED)
    return f"{ready} {time.perf_counter() - PROCESS_START}"


def startup_times(model_name: str) -> dict:
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, MJX_COMPOSE_CACHE_DIR=cache)
        times = []
        for _ in range(2):
            out = subprocess.run([sys.executable, __file__, "--startup-probe", model_name],
                                 env=env, capture_output=True, text=True, check=True)
            times.append([float(t) for t in out.stdout.strip().splitlines()[-1].split()])
    (cold_ready, cold_chunk), (warm_ready, warm_chunk) = times
    return {"cold_start_s": round(cold_ready, 2), "warm_start_s": round(warm_ready, 2),
            "cold_first_chunk_s": round(cold_chunk, 2), "warm_first_chunk_s": round(warm_chunk, 2)}


def rate(count, wall):
    return round(count / wall, 1)


def bench_model(name: str, n: int, skip_startup: bool) -> dict:
    model = mjx_compose.load_model(name)
    ctrl = make_controller(name, "balance")
    devices = jax.devices()
    rows = {}
    for label, devs, every in (("mjx_1_device", devices[:1], False),
                               ("mjx_all_devices", devices, False),
                               ("mjx_all_devices_every_contact", devices, True)):
        outcome, work, wall = mjx_run(model, ctrl, n, devs, every)
        rows[label] = {"devices": len(devs), "wall_s": round(wall, 2),
                       "steps_per_s": rate(work, wall), "samples_per_s": rate(n, wall),
                       "outcome": outcome}
    peer = CPeer(model, ctrl, n)
    peer.run()  # compile the controller function, warm the thread pool
    outcome, work, wall = peer.run()
    rows["mujoco_c_rollout"] = {"threads": len(peer.threads), "wall_s": round(wall, 2),
                                "steps_per_s": rate(work, wall), "samples_per_s": rate(n, wall),
                                "outcome": outcome}
    ref = rows["mjx_all_devices"]["outcome"]
    result = {"model": name, "controller": "balance", "n": n}
    for label, row in rows.items():
        o = row.pop("outcome")
        row["success_fraction"] = round(float(np.mean(o == SUCCESS)), 3)
        row["diverged"] = int(np.sum(o == DIVERGED))
        row["label_agreement_with_mjx_all_devices"] = round(float(np.mean(o == ref)), 3)
    result.update(rows)
    c = rows["mujoco_c_rollout"]
    result["ratio_mjx_all_over_c_steps"] = round(rows["mjx_all_devices"]["steps_per_s"]
                                                 / c["steps_per_s"], 3)
    result["ratio_mjx_all_over_c_samples"] = round(rows["mjx_all_devices"]["samples_per_s"]
                                                   / c["samples_per_s"], 3)
    result["ratio_mjx_1_over_c_steps"] = round(rows["mjx_1_device"]["steps_per_s"]
                                               / c["steps_per_s"], 3)
    result["ratio_mjx_all_every_contact_over_c_steps"] = round(
        rows["mjx_all_devices_every_contact"]["steps_per_s"] / c["steps_per_s"], 3)
    result["sampled_contacts"] = list(ctrl.sampled_contacts or ())
    if not skip_startup:
        result.update(startup_times(name))
    return result


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--n-planar", type=int, default=2048)
    parser.add_argument("--n-skeleton", type=int, default=2048)
    parser.add_argument("--skip-startup", action="store_true")
    parser.add_argument("--startup-probe")
    args = parser.parse_args()
    if args.startup_probe:
        print(startup_probe(args.startup_probe))
        return
    results = [bench_model("planar", args.n_planar, args.skip_startup),
               bench_model("skeleton", args.n_skeleton, args.skip_startup)]
    envelope.write(RESULTS, "sampler", {"devices": [str(d) for d in jax.devices()],
                                        "sampler_config": CONFIG.to_dict(), "models": results})
    print(f"{'model':<10}{'backend':<30}{'steps/s':>10}{'samples/s':>11}{'success':>9}{'agree':>7}")
    for r in results:
        for label in ("mjx_1_device", "mjx_all_devices", "mjx_all_devices_every_contact",
                      "mujoco_c_rollout"):
            row = r[label]
            print(f"{r['model']:<10}{label:<30}{row['steps_per_s']:>10.0f}{row['samples_per_s']:>11.1f}"
                  f"{row['success_fraction']:>9.2f}{row['label_agreement_with_mjx_all_devices']:>7.2f}")
        print(f"{r['model']:<10}MJX/C steps ratio: {r['ratio_mjx_all_over_c_steps']:.3f}"
              f" (1 device {r['ratio_mjx_1_over_c_steps']:.3f})"
              + (f"; start-up cold {r['cold_start_s']} s, warm {r['warm_start_s']} s"
                 if "cold_start_s" in r else ""))
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
