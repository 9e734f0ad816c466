"""Relaxed LASSO, adaptive LASSO and stability selection (dmirl.estimators.support),
checked against least squares, scikit-learn's LARS and a synthetic true support."""

import numpy as np
import pytest
from sklearn.linear_model import LassoLars

from dmirl.estimators.support import AdaptiveLasso, RelaxedLasso, StabilitySelection

TRUE = np.array([3, 17, 50])


def _sparse_problem(r=40, k=120, seed=0, noise=0.0):
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(r, k))
    w = np.zeros(k)
    w[TRUE] = [3.0, -2.0, 1.5]
    v = M @ w + noise * rng.normal(size=r)
    return M, v, w


def test_relaxed_lasso_is_least_squares_on_the_true_support_without_noise():
    M, v, w = _sparse_problem()
    est = RelaxedLasso(alpha=0.05, feature_scale="none").fit(M, v)
    np.testing.assert_array_equal(est.support_, TRUE)  # the LASSO found the support
    ols = np.linalg.lstsq(M[:, TRUE], v, rcond=None)[0]
    np.testing.assert_allclose(est.coef_[TRUE], ols, atol=1e-10)
    np.testing.assert_allclose(est.coef_, w, atol=1e-10)
    lasso = RelaxedLasso(alpha=0.05, relax=0.0, feature_scale="none").fit(M, v).coef_
    assert np.abs(lasso - w).max() > 1e-2  # the LASSO itself is shrunk
    half = RelaxedLasso(alpha=0.05, relax=0.5, feature_scale="none").fit(M, v).coef_
    np.testing.assert_allclose(half, 0.5 * (lasso + est.coef_), atol=1e-10)


def test_relaxed_lasso_weights_are_in_original_units_with_a_scale():
    M, v, w = _sparse_problem()
    s = np.linspace(0.5, 3.0, M.shape[1])
    est = RelaxedLasso(alpha=0.05, feature_scale=s).fit(M * s, v)
    np.testing.assert_allclose((M * s) @ est.coef_, v, atol=1e-9)
    np.testing.assert_allclose(est.coef_ * s, w, atol=1e-9)


def test_relaxed_lasso_with_cv_alpha_reports_it():
    M, v, _ = _sparse_problem(noise=0.1)
    est = RelaxedLasso(alpha="cv", feature_scale="none").fit(M, v)
    assert est.alpha_ > 0 and set(TRUE) <= set(est.support_)


def test_adaptive_lasso_weights_come_from_ridge_and_solve_the_weighted_lasso():
    M, v, _ = _sparse_problem(noise=0.05)
    est = AdaptiveLasso(alpha=0.02, gamma=2.0, feature_scale="none").fit(M, v)
    a = est.penalty_weights_
    assert a.max() == pytest.approx(1.0) and np.all(a >= 0)
    # the weighted problem min ||M w - v||^2 / 2r + alpha sum |w_j| / a_j by LARS
    ref = LassoLars(alpha=0.02, fit_intercept=False, max_iter=10_000).fit(M * a, v).coef_ * a
    np.testing.assert_allclose(est.coef_, ref, atol=1e-7)
    # the features the dense start relies on are the least penalised
    assert set(np.argsort(-a)[:3]) == set(TRUE)
    sq = AdaptiveLasso(alpha=0.02, gamma=1.0, feature_scale="none").fit(M, v)
    np.testing.assert_allclose(sq.penalty_weights_ ** 2, a, rtol=1e-10)


def test_adaptive_lasso_drops_false_positives_the_lasso_keeps():
    M, v, _ = _sparse_problem(r=30, k=200, seed=4, noise=0.3)
    plain = RelaxedLasso(alpha=0.05, relax=0.0, feature_scale="none").fit(M, v)
    adaptive = AdaptiveLasso(alpha=0.05, gamma=1.0, feature_scale="none").fit(M, v)
    assert set(TRUE) <= set(adaptive.support_)
    assert adaptive.support_.size < plain.support_.size


def test_stability_selection_picks_the_true_support():
    M, v, w = _sparse_problem(r=60, k=200, seed=1, noise=0.1)
    est = StabilitySelection(alpha=0.1, n_subsamples=40, threshold=0.7, feature_scale="none",
                             rng=0).fit(M, v)
    np.testing.assert_array_equal(est.support_, TRUE)
    assert np.all(est.frequency_[TRUE] >= 0.9)
    np.testing.assert_allclose(est.coef_[TRUE], np.linalg.lstsq(M[:, TRUE], v, rcond=None)[0],
                               atol=1e-10)
    again = StabilitySelection(alpha=0.1, n_subsamples=40, threshold=0.7,
                               feature_scale="none", rng=0).fit(M, v)
    np.testing.assert_array_equal(again.frequency_, est.frequency_)  # rng makes it repeatable


def test_stability_selection_with_no_stable_feature_warns_and_gives_zero_weights():
    from dmirl import ZeroWeightsWarning

    M, v, _ = _sparse_problem()
    with pytest.warns(ZeroWeightsWarning, match="no feature reaches the selection frequency"):
        est = StabilitySelection(alpha=1e3, n_subsamples=5, feature_scale="none",
                                 rng=0).fit(M, v)
    assert not est.coef_.any()


@pytest.mark.parametrize("est, message", [
    (RelaxedLasso(relax=2.0), "relax"),
    (AdaptiveLasso(gamma=0.0), "gamma"),
    (StabilitySelection(threshold=0.0), "threshold"),
])
def test_bad_parameters_are_named(est, message):
    M, v, _ = _sparse_problem()
    with pytest.raises(ValueError, match=message):
        est.fit(M, v)


def test_stability_selection_needs_two_trajectories():
    with pytest.raises(ValueError, match="at least 2 trajectories"):
        StabilitySelection(feature_scale="none").fit(np.ones((1, 3)), np.ones(1))


def _group_kkt(M, v, w, groups, alpha):
    """Largest violation of the group LASSO's optimality conditions at ``w``."""
    r = len(v)
    g = M.T @ (v - M @ w) / r
    worst = 0.0
    for lab in np.unique(groups):
        j = groups == lab
        lam = alpha * np.sqrt(j.sum())
        nrm = np.linalg.norm(w[j])
        if nrm > 0:
            worst = max(worst, np.abs(g[j] - lam * w[j] / nrm).max())
        else:
            worst = max(worst, np.linalg.norm(g[j]) - lam)
    return worst


def test_group_lasso_selects_whole_groups_and_is_optimal():
    from dmirl.estimators.support import GroupLasso

    rng = np.random.default_rng(2)
    M = rng.normal(size=(40, 60))
    groups = np.repeat(np.arange(12), 5)
    w = np.zeros(60)
    w[10:15] = rng.normal(size=5) * 2  # group 2
    w[40:45] = rng.normal(size=5)      # group 8
    v = M @ w + 0.05 * rng.normal(size=40)
    est = GroupLasso(groups, alpha=0.05, feature_scale="none", tol=1e-10,
                     max_iter=20000).fit(M, v)
    np.testing.assert_array_equal(est.selected_groups_, [2, 8])
    np.testing.assert_array_equal(est.support_, np.r_[10:15, 40:45])
    assert _group_kkt(M, v, est.coef_, groups, 0.05) < 1e-6
    # singleton groups are the LASSO
    single = GroupLasso(np.arange(60), alpha=0.05, feature_scale="none", tol=1e-12,
                        max_iter=50000).fit(M, v)
    ref = LassoLars(alpha=0.05, fit_intercept=False, max_iter=10_000).fit(M, v).coef_
    np.testing.assert_allclose(single.coef_, ref, atol=1e-6)
    refit = GroupLasso(groups, alpha=0.05, refit=True, feature_scale="none", tol=1e-10,
                       max_iter=20000).fit(M, v)
    sel = np.r_[10:15, 40:45]
    np.testing.assert_allclose(refit.coef_[sel], np.linalg.lstsq(M[:, sel], v, rcond=None)[0],
                               atol=1e-10)
