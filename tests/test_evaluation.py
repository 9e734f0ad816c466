import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import dmirl
from dmirl.evaluation import linear_ceiling_reward, policy_score, random_policy
from dmirl.mdp import random_mdp


def test_true_reward_scores_one():
    mdp = random_mdp(30, 3, 4, rng=0)
    R = np.random.default_rng(0).normal(size=30)
    assert dmirl.learning_score(mdp, R, R) == pytest.approx(1.0, abs=1e-12)
    # f is invariant to positive affine maps of the learned reward
    assert dmirl.learning_score(mdp, R, 3 * R + 7) == pytest.approx(1.0, abs=1e-12)


@given(st.integers(0, 10_000))
def test_f_lies_in_unit_interval(seed):
    rng = np.random.default_rng(seed)
    mdp = random_mdp(15, 3, 2, deterministic=bool(seed % 2), rng=seed)
    f = dmirl.learning_score(mdp, rng.normal(size=15), rng.normal(size=(15, 4)))
    assert f.shape == (4,) and np.all((f >= 0) & (f <= 1))


def test_f_equals_ratio_of_shifted_true_values_by_dense_reference():
    mdp = random_mdp(12, 2, 1, gamma=0.8, rng=4)
    rng = np.random.default_rng(1)
    R, Rhat = rng.normal(size=12), rng.normal(size=12)
    P = np.stack([p.toarray() for p in mdp.P])
    Rs = R - R.min()

    def value(pol):
        Ppi = P[pol, np.arange(12)]
        return mdp.start @ np.linalg.solve(np.eye(12) - 0.8 * Ppi, Rs)

    import itertools
    best = max(value(np.array(p)) for p in itertools.product(range(2), repeat=12))
    _, pol_hat = dmirl.solve(mdp, Rhat)
    assert dmirl.learning_score(mdp, R, Rhat) == pytest.approx(value(pol_hat) / best)


def test_negated_reward_scores_poorly_on_a_grid():
    H, W = 6, 6
    R = np.zeros(36)
    R[35] = 10
    mdp = dmirl.grid_mdp(H, W, np.eye(36), 0.9)
    assert dmirl.learning_score(mdp, R, -R) < 0.2
    assert policy_score(mdp, R, random_policy(mdp)) < dmirl.learning_score(mdp, R, R)


def test_constant_true_reward_gives_one():
    mdp = random_mdp(5, 2, 1, rng=0)
    assert dmirl.learning_score(mdp, np.full(5, 2.0), np.arange(5.0)) == 1.0


def test_linear_ceiling_is_exact_for_linear_rewards():
    Phi = np.random.default_rng(0).random((40, 3))
    R = Phi @ np.array([1.0, -2.0, 0.5])
    np.testing.assert_allclose(linear_ceiling_reward(R, Phi), R, atol=1e-12)


def test_learning_score_rejects_bad_shapes():
    mdp = random_mdp(5, 2, 1, rng=0)
    with pytest.raises(ValueError, match="true_reward"):
        dmirl.learning_score(mdp, np.ones(4), np.ones(5))
    with pytest.raises(ValueError, match="learned_reward: has 6 rows"):
        dmirl.learning_score(mdp, np.ones(5), np.ones(6))


def test_linear_ceiling_reward_in_the_dual_equals_the_minimum_norm_fit():
    rng = np.random.default_rng(1)
    Phi = rng.random((12, 40)).astype(np.float32)
    Phi_other = rng.random((9, 40)).astype(np.float32)
    R = rng.normal(size=12)
    w = np.linalg.pinv(Phi.astype(np.float64)) @ R
    np.testing.assert_allclose(linear_ceiling_reward(R, Phi), Phi.astype(float) @ w, atol=1e-8)
    np.testing.assert_allclose(linear_ceiling_reward(R, Phi, Phi_other),
                               Phi_other.astype(float) @ w, atol=1e-8)
    # rank-deficient rows: the pseudo-inverse branch
    Phi_low = np.vstack([Phi[:6], Phi[:6]])
    w_low = np.linalg.pinv(Phi_low.astype(np.float64)) @ R
    np.testing.assert_allclose(linear_ceiling_reward(R, Phi_low), Phi_low.astype(float) @ w_low,
                               atol=1e-7)
    Phi_tall = rng.random((30, 4))
    np.testing.assert_allclose(linear_ceiling_reward(R[:4].repeat(8)[:30], Phi_tall),
                               Phi_tall @ np.linalg.lstsq(Phi_tall, R[:4].repeat(8)[:30],
                                                          rcond=None)[0])
