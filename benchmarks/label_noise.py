"""How often a controller's label is a coin toss: each of `--samples` start states of a
`learn` dataset is labelled twice by running the controller alone from it (the sampler's
rule, unperturbed, on MJX), once where it was and once moved `--shift` m along the floor,
a move that changes nothing but rounding. Writes benchmarks/results/label_noise.json.

    python benchmarks/label_noise.py --learned runs/planar-learned [--samples 512] [--shift 0.5]

The share of samples whose two labels differ bounds what any pre-condition can reach:
where a few percent of the starts a classifier ranks among the successes flip, no
threshold reaches 0.98 precision at a high recall. Only controllers sampled on the flat
floor are measured (among props, a move along x moves the figure against the chair or the
stairs). The start state is rebuilt from the sample's features (`features.features`:
every position but the horizontal root one, every velocity).
"""

from __future__ import annotations

import argparse
import json
import pathlib

import numpy as np

import envelope
import mjx_compose  # noqa: F401  (JAX set-up before jax is imported)
from controllers import make_controller
from mjx_compose import dataset
from mjx_compose.app.evaluate_job import label_on_mjx, labelling_config
from mjx_compose.model import load_model
from mjx_compose.sampler import SUCCESS
from mjx_compose.starts import StartSet

RESULTS = pathlib.Path(__file__).parent / "results" / "label_noise.json"


def start_states(model, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(qpos, qvel) of samples from their features, the root at the origin."""
    nq, nv = model.mj_model.nq, model.mj_model.nv
    drop = 1 if model.planar else 2  # the horizontal root position the features leave out
    qpos = np.concatenate([np.zeros((len(x), drop), np.float32), x[:, :nq - drop]], axis=1)
    return qpos, x[:, nq - drop:nq - drop + nv].copy()


def flip_rate(model, controller, folder: pathlib.Path, samples: int, shift: float) -> dict:
    data = dataset.load(folder)
    pick = np.random.default_rng(0).choice(len(data.x), min(samples, len(data.x)),
                                           replace=False)
    qpos, qvel = start_states(model, data.x[pick])
    moved = qpos.copy()
    moved[:, 0] += shift
    config = labelling_config(chunk_size=len(pick))
    _, here = label_on_mjx(model, controller, StartSet(qpos, qvel, model.name, {}), config)
    _, there = label_on_mjx(model, controller, StartSet(moved, qvel, model.name, {}), config)
    recorded = data.y[pick] > 0
    return {"dataset": str(folder), "samples": int(len(pick)),
            "success_share": round(float(np.mean(here == SUCCESS)), 4),
            "flip_share": round(float(np.mean(here != there)), 4),
            "differs_from_recorded": round(float(np.mean((here == SUCCESS) != recorded)), 4)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--learned", type=pathlib.Path, required=True, help="a learn folder")
    parser.add_argument("--round", type=int, default=2, help="whose samples")
    parser.add_argument("--samples", type=int, default=512)
    parser.add_argument("--shift", type=float, default=0.5, help="m along the floor")
    parser.add_argument("--out", type=pathlib.Path, default=RESULTS)
    args = parser.parse_args()
    settings = json.loads((args.learned / "learn.json").read_text())
    model = load_model(settings["model"])
    rows = {}
    for name in settings["controllers"]:
        controller = make_controller(model.name, name)
        folder = args.learned / f"round-{args.round}" / "data" / name
        if controller.nominal_scene() is not None or not (folder / "meta.json").exists():
            continue
        rows[name] = flip_rate(model, controller, folder, args.samples, args.shift)
        print(f"{name}: {rows[name]['flip_share']:.3f} of {rows[name]['samples']} labels flip",
              flush=True)
    envelope.write(args.out, "label_noise", {"learned": str(args.learned), "round": args.round,
                                             "shift_m": args.shift, "controllers": rows})


if __name__ == "__main__":
    main()
