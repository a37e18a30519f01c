"""Learning pre-conditions: a JAX kernel SVM beside scikit-learn's SVC."""

from learning.svm import KernelSVM

__all__ = ["KernelSVM"]
