"""Bayesian DM-IRL: the dual form against dense primal algebra, evidence against a grid."""

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.model_selection import GridSearchCV

import dmirl
from dmirl.estimators import BayesianDMIRL, multiplicative_noise_var, posterior_learning_scores


def _data(r=12, k=7, noise=0.3, seed=0):
    rng = np.random.default_rng(seed)
    M = rng.random((r, k)) * 5
    w = rng.normal(size=k)
    v = M @ w + rng.normal(scale=noise, size=r)
    return M, v, w


def _primal(M, v, tau2, noise_diag):
    """Dense k x k posterior: Sigma = (M^T N^-1 M + I / tau2)^-1, mean = Sigma M^T N^-1 v."""
    Ni = np.diag(1.0 / noise_diag)
    S = np.linalg.inv(M.T @ Ni @ M + np.eye(M.shape[1]) / tau2)
    return S @ M.T @ Ni @ v, S


def _dense_log_evidence(M, v, tau2, noise_diag):
    K = tau2 * M @ M.T + np.diag(noise_diag)
    sign, logdet = np.linalg.slogdet(K)
    return -0.5 * (v @ np.linalg.solve(K, v) + logdet + len(v) * np.log(2 * np.pi))


@pytest.mark.parametrize("r,k", [(12, 7), (5, 9)])  # over- and under-determined
def test_posterior_mean_and_covariance_match_the_dense_primal_form(r, k):
    M, v, _ = _data(r, k)
    est = BayesianDMIRL(prior_var=2.0, noise_var=0.09).fit(M, v)
    mean, S = _primal(M, v, 2.0, np.full(r, 0.09))
    np.testing.assert_allclose(est.coef_, mean, rtol=1e-8, atol=1e-10)
    A = np.random.default_rng(3).normal(size=(6, k))
    np.testing.assert_allclose(est.posterior_cov(A), A @ S @ A.T, rtol=1e-7, atol=1e-9)
    m, sd = est.predict(A, return_std=True)
    np.testing.assert_allclose(m, A @ mean, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(sd, np.sqrt(np.diag(A @ S @ A.T)), rtol=1e-7)
    _, sdn = est.predict(A, return_std=True, include_noise=True)
    np.testing.assert_allclose(sdn ** 2, np.diag(A @ S @ A.T) + 0.09, rtol=1e-7)
    Phi = np.random.default_rng(4).random((20, k))
    np.testing.assert_allclose(est.reward(Phi), Phi @ mean, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(est.reward_std(Phi), np.sqrt(np.diag(Phi @ S @ Phi.T)),
                               rtol=1e-7)
    np.testing.assert_allclose(est.log_evidence_, _dense_log_evidence(M, v, 2.0,
                                                                      np.full(r, 0.09)),
                               rtol=1e-9)


def test_reward_std_accepts_sparse_and_float32_features():
    import scipy.sparse as sp
    M, v, _ = _data()
    est = BayesianDMIRL(prior_var=1.0, noise_var=0.1).fit(M, v)
    Phi = np.random.default_rng(1).random((15, 7))
    Phi[Phi < 0.5] = 0
    ref = est.reward_std(Phi)
    np.testing.assert_allclose(est.reward_std(sp.csr_matrix(Phi)), ref, rtol=1e-10)
    np.testing.assert_allclose(est.reward_std(Phi.astype(np.float32)), ref, rtol=1e-5)


def test_multiplicative_noise_uses_score_proportional_variances():
    M, v, _ = _data(r=10, k=4)
    est = BayesianDMIRL(prior_var=3.0, noise_var=0.2, noise="multiplicative",
                        n_reweight=4).fit(M, v)
    h = est.noise_weights_
    mean, S = _primal(M, v, 3.0, 0.2 * h)
    np.testing.assert_allclose(est.coef_, mean, rtol=1e-8)
    # the weights are the posterior's E[v_true^2] of the previous iterate: a fixed point
    prev = BayesianDMIRL(prior_var=3.0, noise_var=0.2, noise="multiplicative",
                         n_reweight=3).fit(M, v)
    m, sd = prev.predict(M, return_std=True)
    np.testing.assert_allclose(h, m ** 2 + sd ** 2, rtol=1e-8)
    A = np.random.default_rng(5).normal(size=(3, 4))
    mu, sdn = est.predict(A, return_std=True, include_noise=True)
    var = np.diag(A @ S @ A.T)
    np.testing.assert_allclose(sdn ** 2, var + 0.2 * (mu ** 2 + var), rtol=1e-7)


def test_evidence_maximum_matches_a_brute_force_grid():
    M, v, _ = _data(r=15, k=5, noise=0.5, seed=2)
    est = BayesianDMIRL().fit(M, v)
    lt = np.linspace(np.log(est.prior_var_) - 3, np.log(est.prior_var_) + 3, 121)
    ls = np.linspace(np.log(est.noise_var_) - 3, np.log(est.noise_var_) + 3, 121)
    best = max((_dense_log_evidence(M, v, np.exp(a), np.full(15, np.exp(b))), a, b)
               for a in lt for b in ls)
    assert est.log_evidence_ >= best[0] - 1e-6
    assert abs(np.log(est.prior_var_) - best[1]) < 0.06
    assert abs(np.log(est.noise_var_) - best[2]) < 0.06


def test_evidence_over_one_hyperparameter_matches_a_grid():
    M, v, _ = _data(r=15, k=5, noise=0.5, seed=4)
    est = BayesianDMIRL(noise_var=0.25).fit(M, v)
    grid = np.exp(np.linspace(-8, 8, 4001))
    ll = [_dense_log_evidence(M, v, t, np.full(15, 0.25)) for t in grid]
    assert est.noise_var_ == 0.25
    assert abs(np.log(est.prior_var_) - np.log(grid[int(np.argmax(ll))])) < 0.02
    est2 = BayesianDMIRL(prior_var=1.5).fit(M, v)
    ll2 = [_dense_log_evidence(M, v, 1.5, np.full(15, s)) for s in grid]
    assert abs(np.log(est2.noise_var_) - np.log(grid[int(np.argmax(ll2))])) < 0.02


def test_evidence_recovers_the_noise_level_of_simulated_data():
    rng = np.random.default_rng(0)
    M = rng.random((200, 6)) * 4
    v = M @ rng.normal(size=6) + rng.normal(scale=0.7, size=200)
    est = BayesianDMIRL().fit(M, v)
    assert abs(np.sqrt(est.noise_var_) - 0.7) < 0.1


def test_samples_have_the_posterior_mean_and_covariance():
    M, v, _ = _data(r=6, k=4, seed=1)
    est = BayesianDMIRL(prior_var=1.0, noise_var=0.5).fit(M, v)
    mean, S = _primal(M, v, 1.0, np.full(6, 0.5))
    W = est.sample_coef(40_000, rng=0)
    assert W.shape == (40_000, 4)
    se = np.sqrt(np.diag(S) / 40_000)
    assert np.all(np.abs(W.mean(0) - mean) < 5 * se)
    np.testing.assert_allclose(np.cov(W.T), S, atol=0.03 * np.abs(S).max())
    np.testing.assert_array_equal(est.sample_coef(3, rng=7), est.sample_coef(3, rng=7))


def test_wide_pool_dual_form_never_needs_a_k_by_k_matrix():
    rng = np.random.default_rng(0)
    M = rng.random((30, 63_000)).astype(np.float64)
    v = rng.normal(size=30)
    est = BayesianDMIRL(prior_var=1e-4, noise_var=0.1).fit(M, v)
    # the posterior variance of a training row, by Woodbury on the 30 x 30 system
    G = M @ M.T
    K = 1e-4 * G + 0.1 * np.eye(30)
    ref = 1e-4 * G[0, 0] - 1e-8 * G[0] @ np.linalg.solve(K, G[0])
    assert est.predict(M[:1], return_std=True)[1][0] ** 2 == pytest.approx(ref, rel=1e-8)
    assert est.sample_coef(2, rng=0).shape == (2, 63_000)


def test_sklearn_contract_clone_and_grid_search():
    M, v, _ = _data(r=30, k=5)
    est = BayesianDMIRL(noise_var=0.09)
    assert clone(est).get_params() == est.get_params()
    gs = GridSearchCV(est, {"prior_var": [1e-4, 1.0, 100.0]}, cv=3).fit(M, v)
    assert gs.best_params_["prior_var"] in (1.0, 100.0)
    assert gs.best_estimator_.coef_.shape == (5,)
    assert est.fit(M, v).score(M, v) > 0.95


@pytest.mark.parametrize("kwargs,match", [
    (dict(prior_var=-1.0), "prior_var"), (dict(prior_var="big"), "prior_var"),
    (dict(noise_var=np.nan), "noise_var"), (dict(noise="gauss"), "noise"),
    (dict(n_reweight=0), "n_reweight"),
])
def test_bad_parameters_are_named(kwargs, match):
    M, v, _ = _data()
    with pytest.raises(ValueError, match=match):
        BayesianDMIRL(**kwargs).fit(M, v)


def test_bad_data_is_named():
    M, v, _ = _data()
    with pytest.raises(ValueError, match="scores: got 11 scores for 12"):
        BayesianDMIRL().fit(M, v[:-1])
    bad = v.copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match="scores: 1 value is not finite"):
        BayesianDMIRL().fit(M, bad)
    est = BayesianDMIRL().fit(M, v)
    with pytest.raises(ValueError, match="features: has 3 columns"):
        est.reward_std(np.ones((4, 3)))
    with pytest.raises(ValueError, match="n: must be a positive integer"):
        est.sample_coef(0)


def test_multiplicative_noise_var_is_the_uniform_judges_variance():
    rng = np.random.default_rng(0)
    v = dmirl.multiplicative_noise(np.full(200_000, 3.0), 2.0, rng)
    assert np.var(v / 3.0) == pytest.approx(multiplicative_noise_var(2.0), rel=0.02)


def test_posterior_of_f_concentrates_with_many_exact_scores():
    rng = np.random.default_rng(0)
    Phi = rng.random((48, 3))
    w = np.array([5.0, -2.0, 1.0])
    mdp = dmirl.grid_mdp(6, 8, Phi, gamma=0.9)
    trajs = dmirl.rollout(mdp, "random", 60, 20, rng=1)
    M = dmirl.discounted_feature_sums(trajs, Phi, 0.9)
    est = BayesianDMIRL(noise_var=1e-6, prior_var=10.0).fit(M, M @ w)
    f = posterior_learning_scores(est, mdp, Phi @ w, n_samples=20, rng=0)
    assert f.shape == (20,) and np.all(f > 0.999)
    vague = BayesianDMIRL(noise_var=1e6, prior_var=10.0).fit(M[:2], M[:2] @ w)
    f2 = posterior_learning_scores(vague, mdp, Phi @ w, n_samples=50, rng=0)
    assert f2.std() > 0.01  # the prior's spread shows in f


@pytest.mark.parametrize("X, y, exc, words", [
    (np.arange(5.0), np.arange(5.0), ValueError, "M: expected a 2-D array"),
    (np.ones((3, 2)) * 1j, np.ones(3), ValueError, "M: Complex data not supported"),
    (np.array([["1", "2"], ["3", "4"]]), np.ones(2), TypeError, "M: expected numeric values"),
    (np.ones((3, 2)), np.array(["1", "2", "3"]), TypeError, "scores: expected numeric"),
])
def test_bad_input_gets_the_same_short_message_as_dmirl(X, y, exc, words):
    with pytest.raises(exc) as info:
        BayesianDMIRL().fit(X, y)
    assert str(info.value).startswith(words)
    assert "\n" not in str(info.value) and "[" not in str(info.value)


def test_sparse_M_fits_like_dense_and_dmirl_refuses_it_in_one_line():
    import scipy.sparse as sp

    from dmirl import DMIRL

    M = np.random.default_rng(0).random((8, 3))
    v = M @ np.array([1.0, 2.0, 3.0])
    dense = BayesianDMIRL().fit(M, v).coef_
    np.testing.assert_allclose(BayesianDMIRL().fit(sp.csr_matrix(M), v).coef_, dense,
                               rtol=1e-12)
    with pytest.raises(TypeError, match=r"^M: .*dense data is required"):
        DMIRL().fit(sp.csr_matrix(M), v)
