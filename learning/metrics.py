"""Operating threshold and the report a researcher puts in a paper.

A false positive (predicting success where the controller fails) is the costly error,
so the threshold on the decision value is chosen on held-out data to reach a target
precision, and the false-positive rate there comes with a Clopper-Pearson upper bound.
"""

from __future__ import annotations

import numpy as np
from scipy import stats


def clopper_pearson_upper(failures: int, trials: int, confidence: float = 0.95) -> float:
    """One-sided upper confidence bound on a binomial rate."""
    if trials == 0:
        return 1.0
    if failures >= trials:
        return 1.0
    return float(stats.beta.ppf(confidence, failures + 1, trials - failures))


def choose_threshold(scores: np.ndarray, y: np.ndarray, target_precision: float = 0.98,
                     min_recall: float = 0.0) -> float:
    """The smallest threshold whose held-out precision reaches the target (predict success
    when score > threshold). If that keeps fewer than `min_recall` of the successes (or no
    threshold reaches the target), the largest threshold that keeps `min_recall` of them:
    a pre-condition that almost never holds leaves its controller unused. With
    `min_recall` 0 and no threshold reaching the target: the largest score (nothing is
    predicted)."""
    order = np.argsort(-scores, kind="stable")
    s, positive = scores[order], (y[order] > 0)
    if len(s) == 0:
        return 0.0
    tp = np.cumsum(positive)
    predicted = np.arange(1, len(s) + 1)
    precision = tp / predicted
    recall = tp / max(int(positive.sum()), 1)
    # Only cut between distinct scores.
    distinct = np.r_[s[1:] < s[:-1], True]
    ok = np.flatnonzero((precision >= target_precision) & distinct)
    enough = np.flatnonzero((recall >= min_recall) & distinct)
    if len(ok) and recall[ok[-1]] >= min_recall:
        k = ok[-1]
    elif min_recall > 0 and len(enough):
        k = enough[0]
    else:
        return float(s[0])
    below = s[k + 1] if k + 1 < len(s) else s[k] - 1.0
    return float(0.5 * (s[k] + below))


def report(scores: np.ndarray, y: np.ndarray, threshold: float = 0.0) -> dict:
    predicted = scores > threshold
    positive = y > 0
    tp = int(np.sum(predicted & positive))
    fp = int(np.sum(predicted & ~positive))
    tn = int(np.sum(~predicted & ~positive))
    fn = int(np.sum(~predicted & positive))
    recall = tp / max(tp + fn, 1)
    specificity = tn / max(tn + fp, 1)
    return {
        "accuracy": (tp + tn) / max(len(y), 1),
        "balanced_accuracy": 0.5 * (recall + specificity),
        "precision": tp / max(tp + fp, 1) if tp + fp else float("nan"),
        "recall": recall,
        "false_positive_rate": fp / max(fp + tn, 1),
        "false_positive_rate_upper95": clopper_pearson_upper(fp, fp + tn),
        "threshold": float(threshold),
        "n": int(len(y)),
    }
