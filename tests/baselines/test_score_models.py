"""Bradley-Terry and the ordinal (rating) model: known directions, gradients, errors."""

import numpy as np
import pytest
from scipy.optimize import approx_fprime, check_grad

import dmirl
from dmirl.baselines import BradleyTerry, OrdinalRegression, pairwise_comparisons, rating_classes
from dmirl.baselines.ordinal import _objective


def _cos(a, b):
    return float(a @ b / np.linalg.norm(a) / np.linalg.norm(b))


@pytest.fixture
def linear_scores():
    rng = np.random.default_rng(0)
    M = rng.random((40, 5)) * 10
    w = np.array([1.0, -2.0, 0.5, 3.0, -1.0])
    return M, w, M @ w


def test_pairwise_comparisons_drop_ties_and_orient_winner_first():
    M = np.arange(8.0).reshape(4, 2)
    v = np.array([1.0, 3.0, 3.0, 0.0])
    D, pairs = pairwise_comparisons(M, v)
    # 6 pairs, one tie (1, 2) dropped
    assert D.shape == (5, 2)
    assert {tuple(p) for p in pairs} == {(1, 0), (2, 0), (0, 3), (1, 3), (2, 3)}
    np.testing.assert_allclose(D, M[pairs[:, 0]] - M[pairs[:, 1]])
    assert np.all(v[pairs[:, 0]] > v[pairs[:, 1]])


def test_bradley_terry_recovers_the_direction_from_noiseless_comparisons(linear_scores):
    M, w, v = linear_scores
    est = BradleyTerry(alpha=1e-4).fit(M, v)
    assert _cos(est.coef_, w) > 0.99
    assert est.n_comparisons_ == 40 * 39 // 2
    # the scale: predicted scores span the scores' range
    p = M @ est.coef_
    np.testing.assert_allclose(p.max() - p.min(), v.max() - v.min())
    np.testing.assert_allclose(est.predict(M).mean(), v.mean())


def test_bradley_terry_is_the_maximum_likelihood_of_the_comparisons(linear_scores):
    """The fitted direction is a stationary point of the penalised BT likelihood,
    computed here directly from the comparisons (independent of scikit-learn)."""
    M, w, v = linear_scores
    v = v + np.random.default_rng(1).normal(0, 5, size=v.size)  # not separable
    C = 0.5
    est = BradleyTerry(alpha=1 / C).fit(M, v)
    D, _ = pairwise_comparisons(M, v)

    def loss(x):
        return 2 * C * np.sum(np.logaddexp(0.0, -D @ x)) + 0.5 * x @ x

    g = approx_fprime(est.direction_, loss, 1e-6)
    assert np.abs(g).max() < 1e-3 * max(1.0, np.abs(est.direction_).max())
    assert np.all(np.isfinite(est.direction_))


def test_bradley_terry_with_all_scores_tied_learns_nothing():
    M = np.random.default_rng(0).random((5, 3))
    est = BradleyTerry().fit(M, np.ones(5))
    assert est.n_comparisons_ == 0
    np.testing.assert_array_equal(est.coef_, 0.0)


def test_rating_classes_drop_empty_bins_keep_order():
    v = np.array([0.0, 0.1, 9.9, 10.0, 5.0])
    labels, J = rating_classes(v, n_classes=10)
    assert J == 3  # bins 0, 5 and 9 are used
    np.testing.assert_array_equal(labels, [0, 0, 2, 2, 1])
    labels, J = rating_classes(np.array([2.0, -1.0, 2.0]))
    np.testing.assert_array_equal(labels, [1, 0, 1])
    assert J == 2


def test_ordinal_objective_gradient_matches_finite_differences():
    rng = np.random.default_rng(2)
    Ms = rng.random((25, 3))
    labels = rng.integers(0, 4, size=25)
    x = np.concatenate([rng.normal(size=3), [-0.5, 0.1, -0.3]])
    err = check_grad(lambda x: _objective(x, Ms, labels, 4, 0.1)[0],
                     lambda x: _objective(x, Ms, labels, 4, 0.1)[1], x, epsilon=1e-7)
    assert err < 1e-5


def test_ordinal_likelihood_matches_a_direct_computation():
    from scipy.special import expit
    rng = np.random.default_rng(3)
    Ms = rng.random((10, 2))
    labels = np.array([0, 1, 2, 2, 1, 0, 2, 1, 1, 0])
    x = np.array([1.5, -0.5, -0.2, np.log(0.7), np.log(1.3)])
    w = x[:2]
    theta = np.array([-0.2, -0.2 + 0.7, -0.2 + 0.7 + 1.3])
    cut = np.concatenate([[-np.inf], theta[:2], [np.inf]])
    eta = Ms @ w
    p = expit(cut[labels + 1] - eta) - expit(cut[labels] - eta)
    f, _ = _objective(x, Ms, labels, 3, 0.0)
    np.testing.assert_allclose(f, -np.log(p).mean(), rtol=1e-12)


def test_ordinal_recovers_direction_and_ordering(linear_scores):
    M, w, v = linear_scores
    est = OrdinalRegression(n_classes=5, alpha=1e-4).fit(M, v)
    assert est.converged_
    assert _cos(est.direction_, w) > 0.99
    assert np.all(np.diff(est.thresholds_) > 0)
    # the predicted order agrees with the classes: Spearman-like check
    pred = M @ est.coef_
    assert np.corrcoef(np.argsort(np.argsort(pred)), np.argsort(np.argsort(v)))[0, 1] > 0.97


def test_ordinal_on_quantised_scores_of_a_terrain_like_problem():
    mdp = dmirl.random_mdp(30, 4, 4, gamma=0.9, deterministic=True, rng=0)
    Phi = np.asarray(mdp.features)
    w = np.array([2.0, -1.0, 0.0, -3.0])
    traj = dmirl.rollout(mdp, "random", n=60, length=20, rng=1)
    M = dmirl.discounted_feature_sums(traj, Phi, 0.9)
    v = dmirl.quantise(M @ w, 6)
    est = OrdinalRegression(alpha=1e-4).fit(M, v)
    assert est.n_classes_ <= 6
    assert _cos(est.direction_, w) > 0.95


def test_score_models_validate_inputs():
    M = np.ones((3, 2))
    with pytest.raises(ValueError, match="scores: got 2 scores for 3"):
        BradleyTerry().fit(M, [1.0, 2.0])
    with pytest.raises(ValueError, match="alpha: must be a finite number > 0"):
        BradleyTerry(alpha=0).fit(M, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="not finite"):
        OrdinalRegression().fit(M, [1.0, np.nan, 3.0])
    with pytest.raises(ValueError, match="n_classes"):
        OrdinalRegression(n_classes=1).fit(M, [1.0, 2.0, 3.0])
    est = OrdinalRegression().fit(M, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="features: has 3 columns"):
        est.reward(np.ones((4, 3)))


def test_ordinal_warm_start_reaches_the_same_optimum(linear_scores):
    M, w, v = linear_scores
    warm = OrdinalRegression(n_classes=4, alpha=1e-2, warm_start=True)
    warm.fit(M[:30], v[:30])
    warm.fit(M, v)
    cold = OrdinalRegression(n_classes=4, alpha=1e-2).fit(M, v)
    # the same optimum to L-BFGS's stopping tolerance (gradient or relative decrease)
    np.testing.assert_allclose(warm.coef_, cold.coef_, rtol=2e-3, atol=1e-4)
    np.testing.assert_allclose(warm.thresholds_, cold.thresholds_, rtol=2e-3, atol=1e-3)
    assert abs(warm.log_likelihood_ - cold.log_likelihood_) < 1e-4
