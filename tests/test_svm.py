"""The JAX kernel SVM: scikit-learn's estimator contract and SVC's answers."""

import jax
import numpy as np
import pytest
from sklearn.base import clone
from sklearn.datasets import load_breast_cancer, make_moons
from sklearn.model_selection import cross_val_score, train_test_split
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC
from sklearn.utils.estimator_checks import check_estimator

from learning import KernelSVM, metrics


def moons(n=600, seed=0):
    x, y = make_moons(n, noise=0.25, random_state=seed)
    return train_test_split(x, y, test_size=0.3, random_state=seed)


def cancer():
    x, y = load_breast_cancer(return_X_y=True)
    x = StandardScaler().fit_transform(x)
    return train_test_split(x, y, test_size=0.3, random_state=0, stratify=y)


@pytest.mark.parametrize("kernel", ["linear", "poly", "rbf"])
@pytest.mark.parametrize("data", [moons, cancer])
def test_exact_solver_agrees_with_svc(kernel, data):
    x_train, x_test, y_train, y_test = data()
    ours = KernelSVM(kernel=kernel, C=1.0).fit(x_train, y_train)
    ref = SVC(kernel=kernel, C=1.0).fit(x_train, y_train)
    agreement = np.mean(ours.predict(x_test) == ref.predict(x_test))
    assert agreement >= 0.99
    assert abs(ours.score(x_test, y_test) - ref.score(x_test, y_test)) <= 0.005 + 1e-9
    assert abs(len(ours.support_) - len(ref.support_)) <= max(3, 0.03 * len(ref.support_))
    np.testing.assert_allclose(ours.intercept_, ref.intercept_, atol=0.05)


@pytest.mark.parametrize("block", [4, 64])
def test_blocked_smo_reaches_the_pairwise_solution(block):
    """Blocked working sets change the path, not the optimum: same dual objective,
    same support set up to a few borderline points, same bias."""
    import jax.numpy as jnp

    from learning import smo
    from learning.kernels import KernelParams, kernel_matrix

    x_train, _, y_train, _ = moons()
    x = jnp.asarray(x_train, jnp.float32)
    y = jnp.asarray(np.where(y_train == 1, 1.0, -1.0), jnp.float32)
    c = jnp.full(len(x), 1.0, jnp.float32)
    params = KernelParams("rbf", 0.5)
    pair = smo.solve_pairwise_jit(params, x, y, c, jnp.float32(1e-3), max_iter=100000)
    blocked = smo.solve_jit(params, x, y, c, jnp.float32(1e-3), max_iter=100000, block=block)
    q = np.asarray(kernel_matrix(params, x, x)) * np.outer(y, y)

    def dual(alpha):
        alpha = np.asarray(alpha, np.float64)
        return 0.5 * alpha @ q @ alpha - alpha.sum()

    assert float(blocked.gap) < 1e-3 and float(pair.gap) < 1e-3
    assert dual(blocked.alpha) == pytest.approx(dual(pair.alpha), rel=1e-3)
    support = lambda r: set(np.flatnonzero(np.asarray(r.alpha) > 0))  # noqa: E731
    assert len(support(blocked) ^ support(pair)) <= 3
    assert float(blocked.rho) == pytest.approx(float(pair.rho), abs=0.02)


def test_the_linear_kernel_starts_smo_at_svcs_optimum():
    """The interior point method on the linear dual lands where SVC's SMO ends: a dual
    objective no worse than SVC's, its support set up to a few borderline points, and
    SMO, started there, has little or nothing left to do."""
    from learning.linear_dual import interior_point, snap

    x_train, _, y_train, _ = cancer()
    y = np.where(y_train == 1, 1.0, -1.0)
    c = np.where(y > 0, 1.0, 2.0)  # per-sample bounds, as class weights give
    alpha = snap(interior_point(x_train, y, c), y, c)
    ref = SVC(kernel="linear", C=1.0, class_weight={0: 2.0, 1: 1.0}).fit(x_train, y_train)
    ref_alpha = np.zeros(len(y))
    ref_alpha[ref.support_] = np.abs(ref.dual_coef_[0])

    def dual(a):
        w = (a * y) @ x_train
        return 0.5 * w @ w - a.sum()

    assert np.all((alpha >= 0) & (alpha <= c)) and abs(alpha @ y) < 1e-9
    assert dual(alpha) <= dual(ref_alpha) + 1e-6 * abs(dual(ref_alpha))
    assert len(set(np.flatnonzero(alpha > 0)) ^ set(ref.support_)) <= 3
    ours = KernelSVM(kernel="linear", C=1.0, class_weight={0: 2.0, 1: 1.0}).fit(x_train, y_train)
    assert ours.n_iter_ < 0.01 * len(y)
    np.testing.assert_allclose(ours.intercept_, ref.intercept_, atol=0.05)


def test_class_weights_shift_the_boundary_like_svc():
    x_train, x_test, y_train, _ = moons()
    weights = {0: 1.0, 1: 5.0}
    ours = KernelSVM(class_weight=weights).fit(x_train, y_train)
    ref = SVC(class_weight=weights).fit(x_train, y_train)
    assert np.mean(ours.predict(x_test) == ref.predict(x_test)) >= 0.99
    assert np.mean(ours.predict(x_test) == 1) > np.mean(KernelSVM().fit(x_train, y_train).predict(x_test) == 1)


@pytest.mark.parametrize("kernel", ["linear", "poly", "rbf"])
def test_single_state_decision_equals_the_batch_decision(kernel):
    x_train, x_test, y_train, _ = moons()
    clf = KernelSVM(kernel=kernel).fit(x_train, y_train)
    f = jax.jit(clf.decision_fn())
    single = np.array([float(f(x)) for x in x_test[:20]])
    np.testing.assert_allclose(single, clf.decision_function(x_test[:20]), rtol=1e-4, atol=1e-4)


# float32 kernels: refitting with repeated points matches removed-weight fits to ~1e-5,
# not the check's rtol of 1e-7.
EXPECTED_FAILURES = {"check_sample_weight_equivalence_on_dense_data"}


@pytest.mark.slow
def test_sklearn_estimator_checks():
    results = check_estimator(KernelSVM(), on_fail=None)
    status = {r["check_name"]: r["status"] for r in results}
    failed = {name for name, s in status.items() if s == "failed"}
    assert failed <= EXPECTED_FAILURES, sorted(failed - EXPECTED_FAILURES)
    assert sum(s == "passed" for s in status.values()) >= 55


def test_clone_and_cross_val_score():
    x_train, _, y_train, _ = moons(300)
    clf = KernelSVM(C=2.0, gamma=0.5)
    copy = clone(clf)
    assert copy.get_params() == clf.get_params() and copy is not clf
    scores = cross_val_score(clf, x_train, y_train, cv=3)
    assert scores.mean() > 0.85


def test_decision_function_is_differentiable_in_the_input():
    x_train, x_test, y_train, _ = moons(300)
    clf = KernelSVM(gamma=1.0).fit(x_train, y_train)
    f = clf.decision_fn()
    point = np.asarray(x_test[0], np.float32)
    np.testing.assert_allclose(float(f(point)), clf.decision_function(x_test[:1])[0], rtol=1e-4,
                               atol=1e-4)
    grad = np.asarray(jax.grad(f)(point))
    eps = 1e-2
    numeric = [(float(f(point + eps * e)) - float(f(point - eps * e))) / (2 * eps)
               for e in np.eye(2, dtype=np.float32)]
    np.testing.assert_allclose(grad, numeric, rtol=2e-2, atol=2e-3)


def test_threshold_reaches_its_precision_on_held_out_data():
    x, y = make_moons(3000, noise=0.2, random_state=1)
    x_fit, x_rest, y_fit, y_rest = train_test_split(x, y, test_size=0.6, random_state=1)
    x_val, x_test, y_val, y_test = train_test_split(x_rest, y_rest, test_size=0.5, random_state=1)
    clf = KernelSVM().fit(x_fit, y_fit)
    sign = lambda v: np.where(v == 1, 1, -1)  # noqa: E731
    threshold = metrics.choose_threshold(clf.decision_function(x_val), sign(y_val), 0.98)
    val = metrics.report(clf.decision_function(x_val), sign(y_val), threshold)
    test = metrics.report(clf.decision_function(x_test), sign(y_test), threshold)
    assert val["precision"] >= 0.98
    assert test["precision"] >= 0.95 and test["recall"] > 0.3
    assert threshold > 0  # stricter than the plain SVM boundary
    assert test["false_positive_rate_upper95"] >= test["false_positive_rate"]


def test_clopper_pearson_upper_bound():
    assert metrics.clopper_pearson_upper(0, 100) == pytest.approx(0.0295, abs=1e-3)
    assert metrics.clopper_pearson_upper(5, 100) == pytest.approx(0.1023, abs=2e-3)


def test_nystrom_solver_is_close_to_svc_on_larger_data():
    x, y = make_moons(6000, noise=0.3, random_state=2)
    x_train, x_test, y_train, y_test = train_test_split(x, y, test_size=0.3, random_state=2)
    ours = KernelSVM(solver="nystrom", n_components=300, random_state=0).fit(x_train, y_train)
    ref = SVC().fit(x_train, y_train)
    assert abs(ours.score(x_test, y_test) - ref.score(x_test, y_test)) <= 0.01
    assert ours.solver_ == "nystrom"


@pytest.mark.parametrize("bad", [dict(kernel="sigmoid"), dict(C=-1.0), dict(solver="nosuch")])
def test_bad_parameters_raise_clear_errors(bad):
    x_train, _, y_train, _ = moons(100)
    with pytest.raises(ValueError):
        KernelSVM(**bad).fit(x_train, y_train)


def test_single_class_and_wrong_dimension_are_refused():
    x_train, x_test, y_train, _ = moons(100)
    with pytest.raises(ValueError, match="binary"):
        KernelSVM().fit(x_train, np.zeros(len(x_train)))
    clf = KernelSVM().fit(x_train, y_train)
    with pytest.raises(ValueError, match="features"):
        clf.predict(np.c_[x_test, x_test])
    with pytest.raises(ValueError):
        clf.predict(np.full_like(x_test, np.nan))


def test_gradient_tuning_matches_grid_search_accuracy():
    from sklearn.model_selection import GridSearchCV

    from learning import tune

    x, y = make_moons(1200, noise=0.3, random_state=4)
    x = x * np.array([5.0, 0.2])  # badly scaled, so the default gamma is poor
    x_fit, x_rest, y_fit, y_rest = train_test_split(x, y, test_size=0.5, random_state=4)
    x_val, x_test, y_val, y_test = train_test_split(x_rest, y_rest, test_size=0.5, random_state=4)
    result = tune.tune(x_fit, y_fit, x_val, y_val)
    assert result.losses[-1] < result.losses[0]
    tuned = KernelSVM(C=result.C, gamma=result.gamma).fit(x_fit, y_fit).score(x_test, y_test)
    grid = GridSearchCV(SVC(), {"C": [0.1, 1, 10, 100], "gamma": [0.01, 0.1, 1, 10]}, cv=3)
    best = grid.fit(x_fit, y_fit).score(x_test, y_test)
    assert tuned >= best - 0.03


def test_threshold_keeps_the_minimum_recall_when_the_precision_target_is_out_of_reach():
    scores = np.array([3.0, 2.0, 1.0, 0.0, -1.0, -2.0])
    labels = np.array([1, -1, 1, 1, -1, 1])  # precision never reaches 0.99 below the top
    strict = metrics.choose_threshold(scores, labels, 0.99)
    assert strict == pytest.approx(2.5)  # only the top score: recall 1/4
    kept = metrics.choose_threshold(scores, labels, 0.99, min_recall=0.5)
    assert np.mean(scores[labels > 0] > kept) >= 0.5 > np.mean(scores[labels > 0] > strict)
    assert kept == pytest.approx(0.5)  # the largest threshold keeping half the successes
