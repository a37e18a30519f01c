"""The `train` and `compare` jobs: fit pre-condition classifiers on a dataset.

Split (stratified, fixed seed): 60% train, 20% validation (the operating threshold is
chosen there), 20% test (the reported numbers). `--test DIR` scores on another dataset
instead, and then the whole first dataset minus validation is used for training.
Features are standardized with the training split's mean and standard deviation.

`train(C=None)` chooses C and gamma per dataset (`select_hyperparameters`): the pair whose
cross-validated recall, at the threshold that reaches the target precision, is highest.
"""

from __future__ import annotations

import time

import numpy as np
from sklearn.model_selection import train_test_split
from sklearn.svm import SVC

from learning import metrics
from learning.kernels import KERNELS, KernelParams
from learning.precondition import LearnedPrecondition
from learning.svm import KernelSVM
from mjx_compose import dataset
from mjx_compose.errors import UserError

BACKENDS = ("jax", "sklearn")
# Thresholds keep at least this share of the held-out successes (see metrics.choose_threshold).
MIN_RECALL = 0.5
# Fewer samples of a class than this cannot be split into training and held-out parts.
MIN_CLASS = 5


def _check_classes(y) -> None:
    if len(np.unique(y)) < 2:
        raise UserError("the dataset holds a single class; a classifier needs successes and "
                        "failures (widen the sampler's bounds)")
    counts = np.bincount((y > 0).astype(int), minlength=2)
    if counts.min() < MIN_CLASS:
        raise UserError(f"too few samples of one class ({counts.min()}) to split for training")


def _split(x, y, seed: int, with_test: bool):
    _check_classes(y)
    if not with_test:
        x_fit, x_val, y_fit, y_val = train_test_split(x, y, test_size=0.25, random_state=seed,
                                                      stratify=y)
        return (x_fit, y_fit), (x_val, y_val), None
    x_rest, x_test, y_rest, y_test = train_test_split(x, y, test_size=0.2, random_state=seed,
                                                      stratify=y)
    x_fit, x_val, y_fit, y_val = train_test_split(x_rest, y_rest, test_size=0.25,
                                                  random_state=seed, stratify=y_rest)
    return (x_fit, y_fit), (x_val, y_val), (x_test, y_test)


def _scaling(x):
    mean = x.mean(axis=0)
    scale = x.std(axis=0)
    return mean.astype(np.float32), np.where(scale > 1e-8, scale, 1.0).astype(np.float32)


def make_classifier(backend: str, kernel: str, C: float, gamma, class_weight, solver="auto"):
    if kernel not in KERNELS:
        raise UserError(f"unknown kernel {kernel!r}; known: {', '.join(KERNELS)}")
    if backend == "jax":
        return KernelSVM(kernel=kernel, C=C, gamma=gamma, class_weight=class_weight,
                         solver=solver)
    if backend == "sklearn":
        return SVC(kernel=kernel, C=C, gamma=gamma, class_weight=class_weight)
    raise UserError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")


def _load(path):
    """One dataset, or several of one model and controller (a list of paths) joined."""
    if isinstance(path, (list, tuple)):
        parts = [_load(p) for p in path]
        meta = parts[0][2]
        for p, (_, _, other) in zip(path, parts):
            if (other["model_sha256"], other["controller"], other["feature_names"]) != \
                    (meta["model_sha256"], meta["controller"], meta["feature_names"]):
                raise UserError(f"{p}: another model, controller or feature set than {path[0]}")
        return (np.concatenate([x for x, _, _ in parts]),
                np.concatenate([y for _, y, _ in parts]), meta)
    x, y, meta = dataset.load(path)
    if not np.all(np.isfinite(x)):
        raise UserError(f"{path}: features contain NaN or infinite values")
    return x, y, meta


# A threshold chosen on a subset of the held-out samples needs this many of each class.
MIN_THRESHOLD_CLASS = 5
# The candidates `select_hyperparameters` cross-validates: C, and gamma as a multiple of
# "scale" (1 / (d var X)); the recall at a precision of 0.98 moves by 0.3 across them.
SEARCH_C = (0.3, 1.0, 3.0, 10.0)
SEARCH_GAMMA_SCALE = (0.5, 1.0, 2.0)
SEARCH_FOLDS = 3


def _threshold_rows(y, marked) -> np.ndarray:
    """Where to choose a threshold: the marked samples where they hold
    `MIN_THRESHOLD_CLASS` of each class, else every sample."""
    if marked is None or min(np.sum(y[marked] > 0), np.sum(y[marked] < 0)) < MIN_THRESHOLD_CLASS:
        return np.ones(len(y), bool)
    return marked


def select_hyperparameters(x, y, marked=None, kernel="rbf", backend="jax",
                           target_precision=0.98, seed=0, class_weight=None):
    """(C, gamma, table): the candidate (`SEARCH_C` x `SEARCH_GAMMA_SCALE`; C alone for the
    linear kernel) with the best mean recall over `SEARCH_FOLDS` stratified folds of
    standardized `x`, each fold's threshold the lowest reaching `target_precision` on its
    `marked` samples (as `train` chooses it). `table`: every candidate's mean recall."""
    from sklearn.model_selection import StratifiedKFold

    from learning.kernels import resolve_gamma

    scale = resolve_gamma("scale", x)
    gammas = (1.0,) if kernel == "linear" else SEARCH_GAMMA_SCALE
    folds = list(StratifiedKFold(SEARCH_FOLDS, shuffle=True, random_state=seed).split(x, y))
    table = []
    for C in SEARCH_C:
        for factor in gammas:
            recalls = []
            for fit, held in folds:
                clf = make_classifier(backend, kernel, C, factor * scale, class_weight)
                scores = clf.fit(x[fit], y[fit]).decision_function(x[held])
                rows = _threshold_rows(y[held], None if marked is None else marked[held])
                threshold = metrics.choose_threshold(scores[rows], y[held][rows],
                                                     target_precision, 0.0)
                recalls.append(metrics.report(scores[rows], y[held][rows], threshold)["recall"])
            table.append({"C": C, "gamma": factor * scale, "gamma_scale": factor,
                          "recall": round(float(np.mean(recalls)), 4)})
    best = max(table, key=lambda row: row["recall"])  # ties: the first, the smaller C
    return best["C"], best["gamma"], table


def train(data, out, kernel="rbf", backend="jax", C=1.0, gamma="scale", class_weight=None,
          target_precision=0.98, seed=0, solver="auto", min_recall=MIN_RECALL,
          threshold_on=None) -> dict:
    """Fits and saves a learned pre-condition. `threshold_on`: a boolean per sample of
    `data` (in load order); the threshold is then chosen on the held-out samples it marks
    (those the pre-condition will be asked about), where they hold at least
    `MIN_THRESHOLD_CLASS` of each class, else on every held-out sample. `C` None: C and
    gamma are chosen on the training split (`select_hyperparameters`, folds marked alike)."""
    x, y, meta = _load(data)
    _check_classes(y)
    fit_rows, val_rows = train_test_split(np.arange(len(y)), test_size=0.25,
                                          random_state=seed, stratify=y)
    x_fit, y_fit, x_val, y_val = x[fit_rows], y[fit_rows], x[val_rows], y[val_rows]
    mean, scale = _scaling(x_fit)
    search = None
    if C is None:
        marked_fit = None if threshold_on is None else np.asarray(threshold_on, bool)[fit_rows]
        start = time.perf_counter()
        C, gamma, table = select_hyperparameters((x_fit - mean) / scale, y_fit, marked_fit,
                                                 kernel, backend, target_precision, seed,
                                                 class_weight)
        search = {"candidates": table, "seconds": round(time.perf_counter() - start, 1)}
    clf = make_classifier(backend, kernel, C, gamma, class_weight, solver)
    start = time.perf_counter()
    clf.fit((x_fit - mean) / scale, y_fit)
    seconds = time.perf_counter() - start
    val_scores = clf.decision_function((x_val - mean) / scale)
    marked = None if threshold_on is None else np.asarray(threshold_on, bool)[val_rows]
    chosen = _threshold_rows(y_val, marked)
    on = "every held-out sample" if chosen is not marked \
        else f"{int(marked.sum())} marked held-out samples"
    threshold = metrics.choose_threshold(val_scores[chosen], y_val[chosen], target_precision,
                                         min_recall)
    at_threshold = metrics.report(val_scores, y_val, threshold)
    info = {"backend": backend, "train_seconds": round(seconds, 3), "n_train": int(len(x_fit)),
            "n_validation": int(len(x_val)), "target_precision": target_precision,
            "min_recall": min_recall, "validation": at_threshold, "threshold_on": on,
            "validation_marked": metrics.report(val_scores[chosen], y_val[chosen], threshold),
            "dataset": [str(d) for d in data] if isinstance(data, (list, tuple)) else str(data),
            "n_samples": int(len(y)), "base_rate": round(float(np.mean(y > 0)), 4),
            "C": C, "gamma": str(gamma), **({"search": search} if search else {})}
    pre = as_precondition(clf, meta, mean, scale, threshold, info)
    pre.save(out)
    return {"out": str(out), "kernel": kernel, "backend": backend, **info,
            "n_support": int(len(pre.support_vectors))}


def train_constant(data, out, seed=0) -> dict:
    """Saves the pre-condition of a dataset whose samples all ended alike (but for fewer
    than `MIN_CLASS`): its margin is +1 where they succeeded (-1 where they failed)
    wherever it is asked, so inside the region the data cover (the supervisor's domain) it
    says what the data said. Reported on the same held-out split as `train`."""
    x, y, meta = _load(data)
    successes = int(np.sum(y > 0))
    success = successes > len(y) - successes
    exceptions = len(y) - successes if success else successes
    if exceptions >= MIN_CLASS:
        raise UserError("the dataset holds both classes; train a classifier on it")
    fit_rows, val_rows = train_test_split(np.arange(len(y)), test_size=0.25, random_state=seed)
    mean, scale = _scaling(x[fit_rows])
    sign = 1.0 if success else -1.0
    at_threshold = metrics.report(np.full(len(val_rows), sign), y[val_rows], 0.0)
    said = "every sample " + ("succeeded" if success else "failed")
    if exceptions:
        said = f"{said} but {exceptions} of {len(y)}"
    info = {"backend": "constant", "constant": said, "train_seconds": 0.0,
            "n_train": int(len(fit_rows)), "n_validation": int(len(val_rows)),
            "validation": at_threshold,
            "threshold_on": "every held-out sample", "validation_marked": at_threshold,
            "dataset": [str(d) for d in data] if isinstance(data, (list, tuple)) else str(data),
            "n_samples": int(len(y)), "base_rate": successes / len(y), "C": None, "gamma": "1"}
    n_features = len(meta["feature_names"])
    # One support vector with a zero weight: the margin is the intercept everywhere.
    pre = LearnedPrecondition(
        model=meta["model"], model_sha256=meta["model_sha256"], controller=meta["controller"],
        feature_names=meta["feature_names"], kernel=KernelParams("rbf", 1.0, 3, 0.0),
        support_vectors=np.zeros((1, n_features), np.float32),
        dual_coef=np.zeros(1, np.float32), intercept=sign, threshold=0.0,
        feature_mean=mean, feature_scale=scale, info=info)
    pre.save(out)
    return {"out": str(out), "kernel": "constant", **info, "n_support": 0}


def as_precondition(clf, meta, mean, scale, threshold, info) -> LearnedPrecondition:
    if isinstance(clf, KernelSVM):
        kernel = clf.kernel_params_
    else:
        kernel = KernelParams(clf.kernel, float(clf._gamma), int(clf.degree), float(clf.coef0))
    # Both backends: decision = sum_i dual_coef_i K(sv_i, x) + intercept, positive for classes_[1] (+1).
    return LearnedPrecondition(
        model=meta["model"], model_sha256=meta["model_sha256"], controller=meta["controller"],
        feature_names=meta["feature_names"], kernel=kernel,
        support_vectors=np.asarray(clf.support_vectors_, np.float32),
        dual_coef=np.asarray(clf.dual_coef_[0], np.float32), intercept=float(clf.intercept_[0]),
        threshold=float(threshold), feature_mean=mean, feature_scale=scale, info=info)


def query_latency_us(pre: LearnedPrecondition, x: np.ndarray, repeats: int = 200) -> float:
    fn = pre.margin_fn
    one = np.asarray(x[0], np.float32)
    fn(one).block_until_ready()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn(one).block_until_ready()
        times.append(time.perf_counter() - start)
    return float(np.median(times) * 1e6)


def sklearn_latency_us(clf, x: np.ndarray, repeats: int = 200) -> float:
    one = x[:1]
    clf.decision_function(one)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        clf.decision_function(one)
        times.append(time.perf_counter() - start)
    return float(np.median(times) * 1e6)


def compare(data, kernels=("linear", "poly", "rbf"), backends=BACKENDS, test=None, C=1.0,
            gamma="scale", class_weight=None, target_precision=0.98, seed=0,
            min_recall=MIN_RECALL) -> dict:
    for kernel in kernels:
        make_classifier(backends[0], kernel, C, gamma, class_weight)  # bad names: fail first
    x, y, meta = _load(data)
    if test is not None:
        x_test, y_test, test_meta = _load(test)
        if test_meta["feature_names"] != meta["feature_names"]:
            raise UserError(f"{test}: features differ from {data}'s")
        if test_meta["model_sha256"] != meta["model_sha256"] or test_meta["controller"] != meta["controller"]:
            raise UserError(f"{test}: another model or controller than {data}")
        (x_fit, y_fit), (x_val, y_val), _ = _split(x, y, seed, with_test=False)
    else:
        (x_fit, y_fit), (x_val, y_val), (x_test, y_test) = _split(x, y, seed, with_test=True)
    mean, scale = _scaling(x_fit)
    scaled = lambda a: (a - mean) / scale  # noqa: E731
    rows = []
    for kernel in kernels:
        preds = {}
        for backend in backends:
            clf = make_classifier(backend, kernel, C, gamma, class_weight)
            start = time.perf_counter()
            clf.fit(scaled(x_fit), y_fit)
            seconds = time.perf_counter() - start
            threshold = metrics.choose_threshold(clf.decision_function(scaled(x_val)), y_val,
                                                 target_precision, min_recall)
            scores = clf.decision_function(scaled(x_test))
            pre = as_precondition(clf, meta, mean, scale, threshold, {})
            row = {"kernel": kernel, "backend": backend, "observations": int(len(x_fit)),
                   "train_seconds": round(seconds, 4),
                   "n_support": int(len(clf.support_vectors_)),
                   "query_us": round(query_latency_us(pre, x_test), 1),
                   **{k: (round(v, 4) if isinstance(v, float) else v)
                      for k, v in metrics.report(scores, y_test, threshold).items()},
                   "accuracy_at_zero": round(metrics.report(scores, y_test, 0.0)["accuracy"], 4)}
            if backend == "sklearn":
                row["sklearn_query_us"] = round(sklearn_latency_us(clf, scaled(x_test)), 1)
            preds[backend] = scores > 0
            rows.append(row)
        if len(preds) == 2:
            rows[-1]["agreement_with_jax"] = round(float(np.mean(preds["jax"] == preds["sklearn"])), 4)
    return {"data": str(data), "test": str(test) if test else "held-out 20%",
            "n_test": int(len(y_test)), "target_precision": target_precision,
            "min_recall": min_recall, "rows": rows}
