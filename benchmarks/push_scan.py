"""Which pushes the balance controller recovers from: 0.2 s pelvis pushes of +-60..250 N,
forward/backward (and sideways on the skeleton), 4 s each, from the nominal stance.

    python benchmarks/push_scan.py

Writes benchmarks/results/push_scan.json and prints the recovered force range per axis.
"""

from __future__ import annotations

import pathlib

import envelope
import mjx_compose  # noqa: F401  (JAX set-up)
import jax
import jax.numpy as jnp
import numpy as np

from controllers import make_controller
from mjx_compose.rollout import Push, simulate

RESULTS = pathlib.Path(__file__).resolve().parent / "results" / "push_scan.json"
FORCES = np.array([-250, -200, -150, -100, -60, 60, 100, 150, 200, 250], np.float32)
STEPS = 2000  # 4 s


def scan(name: str, axis: int) -> dict:
    model = mjx_compose.load_model(name)
    ctrl = make_controller(name, "balance")
    qpos, qvel = ctrl.nominal_state(model)

    def one(force):
        push = Push(jnp.zeros(3).at[axis].set(force), jnp.float32(0.2), jnp.float32(0.4))
        trace = simulate(model, ctrl, qpos, qvel, STEPS, push)
        return trace.post[-1] & (trace.up[-1, 2] > 0.95)

    settled = np.asarray(jax.jit(jax.vmap(one))(jnp.asarray(FORCES)))
    return {"model": name, "axis": "xy"[axis], "forces_n": FORCES.tolist(),
            "settled": settled.tolist(),
            "max_positive_n": float(max([f for f, s in zip(FORCES, settled) if s and f > 0], default=0)),
            "max_negative_n": float(min([f for f, s in zip(FORCES, settled) if s and f < 0], default=0))}


def main() -> None:
    rows = [scan("planar", 0), scan("skeleton", 0), scan("skeleton", 1)]
    envelope.write(RESULTS, "push_scan", {"push_seconds": 0.2, "rows": rows})
    for r in rows:
        print(f"{r['model']:<9} axis {r['axis']}: recovers {r['max_negative_n']:.0f} N to "
              f"+{r['max_positive_n']:.0f} N (0.2 s pushes)")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
