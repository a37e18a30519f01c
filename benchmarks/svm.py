"""Training time, accuracy and query latency: the JAX KernelSVM against scikit-learn's SVC.

On a pre-condition dataset, for training sizes of 2,000, 8,013 and 11,020 observations
(the paper's) and 50,000 when the dataset holds enough, and for each kernel, both
backends train on the same standardized samples and are scored on the same held-out
test set (the last 20% of a stratified shuffle). JAX times are reported cold (first
fit in the process, compile included) and warm (a second fit of the same shape); the
ratio uses warm time. Above 30,000 samples the JAX solver is "auto" = Nystrom.

    python benchmarks/svm.py --data data/planar-balance-50k [--sizes 2000,8013,11020,50000]

Writes benchmarks/results/svm.json and prints a table.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time

import envelope
import mjx_compose  # noqa: F401  (JAX set-up)
import numpy as np
from sklearn.model_selection import train_test_split
from sklearn.svm import SVC

from learning import KernelSVM
from learning.train import as_precondition, query_latency_us, sklearn_latency_us
from mjx_compose import dataset

RESULTS = pathlib.Path(__file__).resolve().parent / "results" / "svm.json"


def timed_fit(clf, x, y):
    start = time.perf_counter()
    clf.fit(x, y)
    return time.perf_counter() - start


def run(data: str, sizes, kernels, max_svc_seconds: float) -> dict:
    x, y, meta = dataset.load(data)
    x_pool, x_test, y_pool, y_test = train_test_split(x, y, test_size=0.2, random_state=0,
                                                      stratify=y)
    mean, scale = x_pool.mean(0), np.where(x_pool.std(0) > 1e-8, x_pool.std(0), 1.0)
    x_pool, x_test = (x_pool - mean) / scale, (x_test - mean) / scale
    rows = []
    for size in sizes:
        if size > len(x_pool):
            print(f"skip {size}: the dataset holds {len(x_pool)} training samples")
            continue
        xs, ys = x_pool[:size], y_pool[:size]
        for kernel in kernels:
            row = {"n": size, "kernel": kernel}
            ours = KernelSVM(kernel=kernel)
            row["jax_cold_s"] = round(timed_fit(ours, xs, ys), 3)
            row["jax_s"] = round(timed_fit(KernelSVM(kernel=kernel), xs, ys), 3)
            row["jax_solver"] = ours.solver_
            row["jax_accuracy"] = round(ours.score(x_test, y_test), 4)
            row["jax_n_support"] = int(len(ours.support_vectors_))
            pre = as_precondition(ours, meta, mean.astype(np.float32),
                                   scale.astype(np.float32), 0.0, {})
            row["jax_query_us"] = round(query_latency_us(pre, x_test), 1)
            if size <= 30000 or kernel == "rbf":
                ref = SVC(kernel=kernel, max_iter=-1)
                seconds = timed_fit(ref, xs, ys)
                row.update(svc_s=round(seconds, 3), svc_accuracy=round(ref.score(x_test, y_test), 4),
                           svc_n_support=int(len(ref.support_)),
                           svc_query_us=round(sklearn_latency_us(ref, x_test), 1),
                           agreement=round(float(np.mean(ours.predict(x_test) == ref.predict(x_test))), 4),
                           ratio_jax_over_svc=round(row["jax_s"] / seconds, 3),
                           accuracy_difference=round(row["jax_accuracy"] - ref.score(x_test, y_test), 4))
            rows.append(row)
            print(json.dumps(row))
            if row.get("svc_s", 0) > max_svc_seconds:
                print(f"SVC took {row['svc_s']} s for {kernel} at {size}; skipping larger sizes "
                      f"for it")
    return {"data": data, "n_test": int(len(y_test)), "rows": rows,
            "tuning": tuning(x_pool[:2500], y_pool[:2500], x_test, y_test)}


def tuning(x, y, x_test, y_test) -> dict:
    """learning.tune (gradient, LS-SVM surrogate) against GridSearchCV(SVC), rbf."""
    from sklearn.model_selection import GridSearchCV

    from learning import tune

    x_fit, x_val, y_fit, y_val = train_test_split(x, y, test_size=0.2, random_state=0, stratify=y)
    result = tune.tune(x_fit, y_fit, x_val, y_val)
    tuned = KernelSVM(C=result.C, gamma=result.gamma).fit(x_fit, y_fit)
    start = time.perf_counter()
    grid = GridSearchCV(SVC(), {"C": [0.1, 1, 10, 100], "gamma": [0.003, 0.01, 0.03, 0.1, 0.3]},
                        cv=3).fit(x_fit, y_fit)
    grid_s = time.perf_counter() - start
    row = {"n_fit": int(len(x_fit)), "tune_s": round(result.seconds, 2), "tuned_C": result.C,
           "tuned_gamma": result.gamma, "tuned_accuracy": round(tuned.score(x_test, y_test), 4),
           "grid_s": round(grid_s, 2), "grid_best": grid.best_params_,
           "grid_accuracy": round(grid.score(x_test, y_test), 4)}
    print(json.dumps(row))
    return row


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--data", required=True)
    parser.add_argument("--sizes", default="2000,8013,11020,50000")
    parser.add_argument("--kernels", default="linear,poly,rbf")
    parser.add_argument("--max-svc-seconds", type=float, default=600.0)
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    result = run(args.data, sizes, args.kernels.split(","), args.max_svc_seconds)
    envelope.write(RESULTS, "svm", result)
    print(f"{'n':>7} {'kernel':>7} {'jax s':>8} {'svc s':>8} {'ratio':>6} {'acc jax':>8} "
          f"{'acc svc':>8} {'agree':>6} {'q jax us':>9}")
    for r in result["rows"]:
        print(f"{r['n']:>7} {r['kernel']:>7} {r['jax_s']:>8.2f} {r.get('svc_s', float('nan')):>8.2f} "
              f"{r.get('ratio_jax_over_svc', float('nan')):>6.2f} {r['jax_accuracy']:>8.4f} "
              f"{r.get('svc_accuracy', float('nan')):>8.4f} {r.get('agreement', float('nan')):>6.3f} "
              f"{r['jax_query_us']:>9.1f}")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
