"""`mjx-compose demo`: the main job end to end on small defaults.

1. sample a pre-condition dataset for `balance` and for `crouch-to-stand` (planar robot);
2. train the JAX kernel SVM and scikit-learn's SVC on each and print the comparison;
3. save the JAX machines as learned pre-conditions and run push-recovery under the
   supervisor with them (the other controllers keep their manual pre-conditions);
4. save the run as a Rerun recording, and each dataset with its learned margin over the
   COM offset and velocity as another, and say how to open them.
"""

from __future__ import annotations

import pathlib
import time

DEMO_CONTROLLERS = ("balance", "crouch-to-stand")
# A large forward push (seed 2 of the large band, 302 N): the figure falls onto hands and
# knees and gets up (prone-to-kneel, kneel-to-crouch, crouch-to-stand, balance), so every
# hand-over and bid of the composition is in the recording. The summary says how often the
# learned margins answered: only where the state lies within their training data.
DEMO_PUSH_BAND, DEMO_PUSH_SEED = "large", 2


def run_demo(out="runs/demo", n: int = 1024, seed: int = 0, push_seed: int = DEMO_PUSH_SEED,
             progress: bool = True, say=print) -> dict:
    from learning import train
    from learning.precondition import load
    from mjx_compose import dataset
    from viz.dataset_view import log_dataset
    from mjx_compose.app import sample_job, scenarios
    from mjx_compose.app.viewer import rerun_command
    from mjx_compose.errors import UserError
    from mjx_compose.sampler import SamplerConfig

    # crouch-to-stand succeeds from about 94 % of its perturbed starts: 128 samples leave
    # enough failures (about 8) for a stratified train/validation/test split.
    if n < 128:
        raise UserError(f"--n must be at least 128 for a train/validation/test split of "
                        f"both classes, got {n}")
    out = pathlib.Path(out)
    start = time.perf_counter()
    summary = {"out": str(out), "datasets": {}, "comparisons": {}}
    say(f"[1/3] sampling {n} perturbed starts per controller (planar robot, seed {seed})")
    for controller in DEMO_CONTROLLERS:
        data = out / "data" / controller
        say(f"      {controller} -> {data}")
        try:
            s = sample_job.run("planar", controller, n, seed, data, SamplerConfig(),
                               progress=progress)
        except sample_job.DatasetMismatch as mismatch:  # the demo's own folder, out of date
            say(f"      replacing it: {mismatch}")
            s = sample_job.run("planar", controller, n, seed, data, SamplerConfig(),
                               overwrite=True, progress=progress)
        summary["datasets"][controller] = {k: s[k] for k in ("n", "n_success", "n_failure",
                                                             "n_diverged", "wall_s")}
        how = ("already complete: reused" if s["already_complete"]
               else f"sampled in {s['wall_s']:.1f} s")
        say(f"      {s['n_success']} successes, {s['n_failure']} failures, "
            f"{s['n_diverged']} diverged ({how})")
    say("[2/3] JAX kernel SVM vs scikit-learn SVC (rbf, same split), per controller")
    for controller in DEMO_CONTROLLERS:
        data = out / "data" / controller
        say(f"      {controller}:")
        comparison = train.compare(data, kernels=("rbf",))
        summary["comparisons"][controller] = comparison
        say(comparison_table(comparison))
        trained = train.train(data, out / "preconditions" / controller, kernel="rbf",
                              backend="jax")
        say(f"      saved the JAX pre-condition to {trained['out']}")
        view = log_dataset(*dataset.load(data), ["com_offset_x", "com_vel_x"],
                           out / f"{controller}-dataset.rrd", load(trained["out"]))
        summary.setdefault("dataset_views", []).append(str(view))
        say(f"      dataset and learned margin (COM offset vs COM velocity): "
            f"{rerun_command(view)}")
    rrd = out / "demo.rrd"
    say(f"[3/3] push-recovery with the learned pre-conditions: a {DEMO_PUSH_BAND} push "
        f"(seed {push_seed}), so the figure falls and gets up")
    result, _ = scenarios.run_scenario("planar", "push-recovery", seed=push_seed,
                                       push_band=DEMO_PUSH_BAND,
                                       preconditions=out / "preconditions", rrd=rrd,
                                       progress=progress)
    say(scenarios.describe(result))
    summary["run"] = result
    summary["wall_s"] = round(time.perf_counter() - start, 1)
    say(f"demo done in {summary['wall_s']:.0f} s; open the recording with:  "
        f"{rerun_command(rrd)}")
    return summary


def comparison_table(r: dict) -> str:
    cols = ("observations", "kernel", "backend", "train_seconds", "accuracy", "balanced_accuracy",
            "precision", "recall", "false_positive_rate", "n_support", "query_us")
    heads = ("obs", "kernel", "backend", "train s", "acc", "bal acc", "prec", "recall", "FPR",
             "SVs", "query us")
    lines = [" ".join(f"{h:>9}" for h in heads)]
    for row in r["rows"]:
        lines.append(" ".join(f"{row[c]:>9.4g}" if isinstance(row[c], float) else f"{row[c]:>9}"
                              for c in cols))
    lines.append(f"test: {r['test']} ({r['n_test']} samples); threshold for precision "
                 f">= {r['target_precision']} (keeping recall >= {r.get('min_recall', 0)}) "
                 "chosen on validation data")
    return "\n".join(lines)
