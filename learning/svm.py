"""`KernelSVM`: a JAX kernel SVM with scikit-learn's estimator API and SVC's parameters.

    from learning import KernelSVM
    clf = KernelSVM(kernel="rbf", C=1.0, gamma="scale").fit(x, y)
    clf.predict(x_test); clf.decision_function(x_test)
    f = clf.decision_fn()          # pure JAX: f(state_features) -> margin, jax.grad-able

Solvers: "exact" is SMO on the C-SVC dual (the problem libsvm solves, same stopping
rule and bias; on the linear kernel it starts from an interior point solution,
`learning.linear_dual`); "nystrom" maps the data through `n_components` Nystrom features of
the kernel and fits a linear SVM on them (squared hinge, L-BFGS via optax) for large
data sets; "auto" picks exact up to `exact_max_samples` samples.
"""

from __future__ import annotations

import functools
import numbers

import jax
import jax.numpy as jnp
import numpy as np
import optax
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data

from learning.kernels import (KERNELS, KernelParams, kernel_matrix, kernel_row, resolve_gamma,
                              tiled_kernel_apply)
from learning.linear_dual import interior_point, snap
from learning.smo import solve_jit

SOLVERS = ("auto", "exact", "nystrom")


class KernelSVM(ClassifierMixin, BaseEstimator):
    """Binary C-support-vector classifier in JAX (SVC's parameter names and meanings).

    Parameters: `C`, `kernel` ("linear", "poly", "rbf"), `degree`, `gamma` ("scale",
    "auto" or a float), `coef0`, `tol`, `class_weight` (None, "balanced" or a dict),
    `max_iter` (-1: no limit), plus `solver`, `n_components` and `exact_max_samples`
    for the approximate solver and `random_state` for its landmark choice.
    """

    def __init__(self, C=1.0, kernel="rbf", degree=3, gamma="scale", coef0=0.0, tol=1e-3,
                 class_weight=None, max_iter=-1, solver="auto", n_components=700,
                 exact_max_samples=30000, random_state=None):
        self.C = C
        self.kernel = kernel
        self.degree = degree
        self.gamma = gamma
        self.coef0 = coef0
        self.tol = tol
        self.class_weight = class_weight
        self.max_iter = max_iter
        self.solver = solver
        self.n_components = n_components
        self.exact_max_samples = exact_max_samples
        self.random_state = random_state

    # -- fitting ------------------------------------------------------------------
    def _check_params(self):
        if self.kernel not in KERNELS:
            raise ValueError(f"unknown kernel {self.kernel!r}; known: {', '.join(KERNELS)}")
        if self.solver not in SOLVERS:
            raise ValueError(f"unknown solver {self.solver!r}; known: {', '.join(SOLVERS)}")
        if not isinstance(self.C, numbers.Real) or not self.C > 0:
            raise ValueError(f"C must be positive, got {self.C!r}")
        if not isinstance(self.degree, numbers.Integral) or self.degree < 0:
            raise ValueError(f"degree must be a non-negative integer, got {self.degree!r}")

    def _sample_bounds(self, y_signed: np.ndarray) -> np.ndarray:
        weights = np.ones(len(y_signed))
        if self.class_weight == "balanced":
            for sign in (-1, 1):
                count = np.sum(y_signed == sign)
                weights[y_signed == sign] = len(y_signed) / (2.0 * count)
        elif isinstance(self.class_weight, dict):
            for label, w in self.class_weight.items():
                matches = np.flatnonzero(self.classes_ == label)
                if len(matches) == 0:
                    raise ValueError(f"class_weight names unknown class {label!r}")
                weights[y_signed == (1 if matches[0] == 1 else -1)] = w
        elif self.class_weight is not None:
            raise ValueError("class_weight must be None, 'balanced' or a dict")
        return self.C * weights

    def fit(self, X, y, sample_weight=None):
        self._check_params()
        X, y = validate_data(self, X, y, dtype=np.float64, ensure_min_samples=2)
        check_classification_targets(y)
        self.classes_ = np.unique(y)
        if len(self.classes_) != 2:
            raise ValueError(f"Only binary classification is supported: KernelSVM needs "
                             f"exactly 2 classes in y, got {len(self.classes_)}")
        y_signed = np.where(y == self.classes_[1], 1.0, -1.0)
        bounds = self._sample_bounds(y_signed)
        if sample_weight is not None:
            sample_weight = np.asarray(sample_weight, np.float64)
            if sample_weight.shape != (len(X),):
                raise ValueError(f"sample_weight has shape {sample_weight.shape}, expected ({len(X)},)")
            if np.sum(sample_weight) <= 0 or np.any(sample_weight < 0):
                raise ValueError("sample_weight must be non-negative and not all zero")
            bounds = bounds * sample_weight
        self._gamma = resolve_gamma(self.gamma, X)
        self.kernel_params_ = KernelParams(self.kernel, float(self._gamma), int(self.degree),
                                           float(self.coef0))
        solver = self.solver
        if solver == "auto":
            solver = "exact" if len(X) <= self.exact_max_samples else "nystrom"
        self.solver_ = solver
        x32 = jnp.asarray(X, jnp.float32)
        if solver == "exact":
            self._fit_exact(x32, y_signed, bounds)
        else:
            self._fit_nystrom(x32, y_signed, bounds)
        return self

    def _fit_exact(self, x, y_signed, bounds):
        max_iter = int(self.max_iter) if self.max_iter and self.max_iter > 0 else 100 * len(x) + 10000
        start = None
        if self.kernel == "linear":  # SMO finishes from the interior point's answer
            start = jnp.asarray(snap(interior_point(np.asarray(x, np.float64), y_signed, bounds),
                                     y_signed, bounds), jnp.float32)
        result = solve_jit(self.kernel_params_, x, jnp.asarray(y_signed, jnp.float32),
                           jnp.asarray(bounds, jnp.float32), jnp.float32(self.tol),
                           max_iter=max_iter, alpha0=start)
        alpha = np.asarray(result.alpha)
        support = np.flatnonzero(alpha > 0)
        self.support_ = support
        self.support_vectors_ = np.asarray(x)[support]
        self.dual_coef_ = (alpha[support] * y_signed[support])[None, :].astype(np.float32)
        self.intercept_ = np.array([-float(result.rho)], np.float32)
        self.n_support_ = np.array([np.sum(y_signed[support] < 0), np.sum(y_signed[support] > 0)])
        self.n_iter_ = int(result.iterations)
        self.fit_status_ = int(result.iterations >= max_iter)
        self.nystrom_ = None

    def _fit_nystrom(self, x, y_signed, bounds):
        rng = np.random.default_rng(self.random_state)
        m = min(int(self.n_components), len(x))
        landmarks = x[np.sort(rng.choice(len(x), m, replace=False))]
        k_mm = kernel_matrix(self.kernel_params_, landmarks, landmarks)
        vals, vecs = jnp.linalg.eigh(k_mm)
        keep = vals > 1e-6 * jnp.max(vals)
        inv_sqrt = jnp.where(keep, 1.0 / jnp.sqrt(jnp.maximum(vals, 1e-12)), 0.0)
        projection = (vecs * inv_sqrt[None, :]).astype(jnp.float32)
        phi = _nystrom_features(self.kernel_params_, x, landmarks, projection)
        w, b = _linear_svm(phi, jnp.asarray(y_signed, jnp.float32),
                           jnp.asarray(bounds, jnp.float32))
        self.nystrom_ = (np.asarray(landmarks), np.asarray(projection))
        self.coef_nystrom_ = np.asarray(w)
        self.intercept_ = np.array([float(b)], np.float32)
        self.support_vectors_ = np.asarray(landmarks)
        self.dual_coef_ = (np.asarray(projection) @ np.asarray(w))[None, :].astype(np.float32)
        self.support_ = np.arange(0)
        self.n_support_ = np.array([0, 0])
        self.n_iter_ = 0
        self.fit_status_ = 0

    # -- prediction ---------------------------------------------------------------
    def decision_fn(self):
        """The trained decision function as a pure JAX function of one feature vector
        (or a batch): positive for `classes_[1]`. Differentiable in its input."""
        check_is_fitted(self)
        params = self.kernel_params_
        points = jnp.asarray(self.support_vectors_, jnp.float32)
        coef = jnp.asarray(self.dual_coef_[0], jnp.float32)
        bias = jnp.asarray(self.intercept_[0], jnp.float32)

        def f(x):
            x = jnp.asarray(x, jnp.float32)
            if x.ndim == 1:
                return kernel_row(params, points, x) @ coef + bias
            return kernel_matrix(params, x, points) @ coef + bias

        return f

    def decision_function(self, X):
        check_is_fitted(self)
        X = validate_data(self, X, dtype=np.float64, reset=False)
        out = _decision_batch(self.kernel_params_, jnp.asarray(X, jnp.float32),
                              jnp.asarray(self.support_vectors_, jnp.float32),
                              jnp.asarray(self.dual_coef_[0], jnp.float32))
        return np.asarray(out, np.float64) + float(self.intercept_[0])

    def predict(self, X):
        check_is_fitted(self)
        return self.classes_[(self.decision_function(X) > 0).astype(int)]

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.classifier_tags.multi_class = False
        tags.input_tags.allow_nan = False
        return tags


def _decision_batch(params, x, points, coef):
    if len(points) == 0:
        return jnp.zeros(x.shape[0], jnp.float32)
    return _tiled_jit(params, x, points, coef)


_tiled_jit = jax.jit(tiled_kernel_apply, static_argnums=(0,), static_argnames=("tile",))


@functools.partial(jax.jit, static_argnums=0)
def _nystrom_features(params, x, landmarks, projection):
    return kernel_matrix(params, x, landmarks) @ projection


def _linear_svm(phi, y, bounds, max_steps: int = 300, rtol: float = 1e-3):
    """min 1/2 |w|^2 + sum_i C_i max(0, 1 - y_i (w.phi_i + b))^2 with L-BFGS (optax),
    until the gradient norm falls below `rtol` times its starting value."""
    return _linear_svm_jit(phi, y, bounds, max_steps, jnp.float32(rtol))


def _squared_hinge_loss(params, phi, y, bounds):
    w, b = params
    margin = 1.0 - y * (phi @ w + b)
    return 0.5 * jnp.dot(w, w) + jnp.sum(bounds * jnp.maximum(margin, 0.0) ** 2)


def _linear_svm_impl(phi, y, bounds, max_steps, rtol):
    opt = optax.lbfgs()
    params = (jnp.zeros(phi.shape[1], jnp.float32), jnp.zeros((), jnp.float32))
    value_and_grad = optax.value_and_grad_from_state(_squared_hinge_loss)
    start_norm = optax.tree.norm(jax.grad(_squared_hinge_loss)(params, phi, y, bounds))

    def step(carry):
        params, state, it, _ = carry
        value, grad = value_and_grad(params, phi, y, bounds, state=state)
        updates, state = opt.update(grad, state, params, value=value, grad=grad,
                                    value_fn=_squared_hinge_loss, phi=phi, y=y, bounds=bounds)
        return optax.apply_updates(params, updates), state, it + 1, optax.tree.norm(grad)

    def running(carry):
        _, _, it, grad_norm = carry
        return (it < max_steps) & (grad_norm > rtol * start_norm)

    carry = (params, opt.init(params), jnp.int32(0), start_norm)
    params, _, _, _ = jax.lax.while_loop(running, step, carry)
    return params


_linear_svm_jit = jax.jit(_linear_svm_impl, static_argnums=(3,))
