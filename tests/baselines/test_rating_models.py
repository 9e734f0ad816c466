"""Rating-based RL, the soft-sort ranking loss and the GP reward: worked cases,
finite differences and independent implementations (scipy, scikit-learn)."""

import numpy as np
import pytest
from scipy.optimize import check_grad
from scipy.stats import rankdata
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel

import dmirl
from dmirl.baselines import (
    GPReward,
    RankingLoss,
    RatingRL,
    class_boundaries,
    rank_intervals,
    ranking_loss,
    rating_classes,
    rating_rl_loss,
    soft_rank,
)


def _cos(a, b):
    return float(a @ b / np.linalg.norm(a) / np.linalg.norm(b))


@pytest.fixture
def rated():
    rng = np.random.default_rng(0)
    M = rng.random((60, 4)) * 5
    w = np.array([1.0, -2.0, 0.5, 1.5])
    v = dmirl.quantise(M @ w, 5)
    return M, w, v


# -- Rating-based RL ------------------------------------------------------------------


def test_rating_rl_loss_worked_case():
    """Three items, returns 0, .5, 1 after normalisation, classes (0, 1, 1): B = (0, 1/3, 1)."""
    M = np.array([[0.0], [0.5], [1.0]])
    labels = np.array([0, 1, 1])
    B = class_boundaries(labels, 2)
    np.testing.assert_allclose(B, [0.0, 1 / 3, 1.0])
    loss, _ = rating_rl_loss(np.array([2.0]), M, labels, B, 1.0)  # scale does not matter
    e = np.exp
    by_hand = -(np.log(1 / (1 + e(-1 / 3)))
                + np.log(e(1 / 12) / (e(1 / 12) + e(-1 / 12)))
                + np.log(1 / (1 + e(-2 / 3)))) / 3
    np.testing.assert_allclose(loss, by_hand, rtol=1e-12)


def test_rating_rl_gradient_matches_finite_differences(rated):
    M, _, v = rated
    labels, J = rating_classes(v)
    B = class_boundaries(labels, J)
    x = np.random.default_rng(1).normal(size=4)
    err = check_grad(lambda w: rating_rl_loss(w, M, labels, B, 20.0)[0],
                     lambda w: rating_rl_loss(w, M, labels, B, 20.0)[1], x)
    assert err < 1e-5 * max(1.0, np.abs(rating_rl_loss(x, M, labels, B, 20.0)[1]).max())


def test_rating_rl_loss_is_invariant_to_scale_and_recovers_the_direction(rated):
    M, w, v = rated
    labels, J = rating_classes(v)
    B = class_boundaries(labels, J)
    x = np.random.default_rng(2).normal(size=4)
    np.testing.assert_allclose(rating_rl_loss(3.0 * x, M, labels, B, 20.0)[0],
                               rating_rl_loss(x, M, labels, B, 20.0)[0])
    est = RatingRL().fit(M, v)
    assert est.n_classes_ == J
    assert _cos(est.coef_, w) > 0.95
    assert est.loss_ < rating_rl_loss(x, M, labels, B, 20.0)[0]
    p = M @ est.coef_
    np.testing.assert_allclose(p.max() - p.min(), v.max() - v.min())


# -- the soft-sort ranking loss --------------------------------------------------------


def test_soft_rank_tends_to_the_rank():
    z = np.random.default_rng(3).normal(size=9)
    np.testing.assert_allclose(soft_rank(z, 1e-4), rankdata(z), atol=1e-6)
    # and is exact by hand for two items: 1/2 + sigma(0) + sigma(+-d / T)
    s = soft_rank(np.array([0.0, 1.0]), 1.0)
    np.testing.assert_allclose(s, [1.0 + 1 / (1 + np.e), 1.0 + 1 / (1 + np.exp(-1))])


def test_rank_intervals_worked_case():
    lo, hi = rank_intervals(np.array([0, 2, 1, 1, 0]), 3)
    np.testing.assert_array_equal(lo, [1, 5, 3, 3, 1])
    np.testing.assert_array_equal(hi, [2, 5, 4, 4, 2])


def test_ranking_loss_gradient_matches_finite_differences(rated):
    M, _, v = rated
    labels, J = rating_classes(v)
    lo, hi = rank_intervals(labels, J)
    x = np.random.default_rng(4).normal(size=4)
    g = ranking_loss(x, M, lo, hi, 0.3)[1]
    err = check_grad(lambda w: ranking_loss(w, M, lo, hi, 0.3)[0],
                     lambda w: ranking_loss(w, M, lo, hi, 0.3)[1], x)
    assert err < 1e-4 * max(1e-3, np.abs(g).max())


def test_ranking_loss_vanishes_at_the_true_direction_and_fits_it(rated):
    M, w, v = rated
    labels, J = rating_classes(v)
    lo, hi = rank_intervals(labels, J)
    assert ranking_loss(w, M, lo, hi, 1e-3)[0] < 1e-6
    assert ranking_loss(-w, M, lo, hi, 1e-3)[0] > 0.01
    est = RankingLoss().fit(M, v)
    assert _cos(est.coef_, w) > 0.95
    np.testing.assert_allclose(est.predict(M).mean(), v.mean())


# -- the GP reward ---------------------------------------------------------------------


def test_gp_with_one_state_trajectories_is_sklearn_gp_regression():
    """A return query of a one-state trajectory observes R(s): plain GP regression."""
    rng = np.random.default_rng(5)
    Phi = rng.random((30, 2))
    R = np.sin(3 * Phi[:, 0]) + Phi[:, 1]
    states = rng.choice(30, 12, replace=False)
    v = R[states] + rng.normal(0, 0.1, 12)
    est = GPReward(Phi, gamma=0.9, length_scale=0.4, prior_var=1.5, noise_var=0.01)
    est.fit(states[:, None], v)
    ref = GaussianProcessRegressor(ConstantKernel(1.5, "fixed") * RBF(0.4, "fixed"),
                                   alpha=0.01, optimizer=None).fit(Phi[states], v)
    mean, std = ref.predict(Phi, return_std=True)
    np.testing.assert_allclose(est.reward(Phi), mean, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(est.reward_std(Phi), std, rtol=1e-6, atol=1e-8)


def test_gp_with_the_linear_kernel_is_bayesian_dmirl():
    rng = np.random.default_rng(6)
    Phi = rng.random((25, 4))
    traj = rng.integers(0, 25, size=(15, 5))
    v = dmirl.true_scores(traj, Phi @ rng.normal(size=4), 0.8) + rng.normal(0, 0.1, 15)
    est = GPReward(Phi, gamma=0.8, kernel="linear", prior_var=2.0, noise_var=0.01).fit(traj, v)
    M = dmirl.discounted_feature_sums(traj, Phi, 0.8)
    bayes = dmirl.BayesianDMIRL(prior_var=2.0, noise_var=0.01).fit(M, v)
    np.testing.assert_allclose(est.reward(Phi), bayes.reward(Phi), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(est.reward_std(Phi), bayes.reward_std(Phi), rtol=1e-5,
                               atol=1e-8)
    np.testing.assert_allclose(est.predict(traj), bayes.predict(M), rtol=1e-6, atol=1e-8)
    # and the evidence is BayesianDMIRL's when both are fitted by empirical Bayes
    a = GPReward(Phi, gamma=0.8, kernel="linear").fit(traj, v)
    b = dmirl.BayesianDMIRL().fit(M, v)
    np.testing.assert_allclose(a.log_evidence_, b.log_evidence_, rtol=1e-8)


def test_gp_bad_input_is_named():
    Phi = np.random.default_rng(7).random((10, 2))
    with pytest.raises(ValueError, match="features: GPReward needs"):
        GPReward().fit(np.zeros((2, 3), int), [1.0, 2.0])
    with pytest.raises(ValueError, match="scores: got 3 scores for 2 trajectories"):
        GPReward(Phi).fit(np.zeros((2, 3), int), [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="scores: 1 value is not finite"):
        GPReward(Phi).fit(np.zeros((2, 3), int), [1.0, np.nan])
    with pytest.raises(ValueError, match="length_scale"):
        GPReward(Phi, length_scale=-1.0).fit(np.zeros((2, 3), int), [1.0, 2.0])


@pytest.mark.parametrize("cls", [RatingRL, RankingLoss])
def test_an_unfinished_optimisation_warns_with_the_estimators_name(cls, rated):
    from dmirl.baselines.ordinal import OrdinalConvergenceWarning

    M, _, v = rated
    with pytest.warns(OrdinalConvergenceWarning, match=f"{cls.__name__}: L-BFGS stopped"):
        est = cls(max_iter=1).fit(M, v)
    assert not est.converged_ and est.n_iter_ == 1
    # one rating class: nothing to order, a zero direction without optimising
    flat = cls().fit(M, np.full(len(v), 3.0))
    assert flat.converged_ and not np.any(flat.coef_) and not hasattr(flat, "n_iter_")
