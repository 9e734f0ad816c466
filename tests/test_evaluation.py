import warnings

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


def _dense_P(mdp):
    return np.stack([p.toarray() for p in mdp.P])  # (A, S, S)


def _dense_value(mdp, policy, R):
    """start . (I - gamma P_pi)^-1 R by a dense solve, for (S,) or (S, A) policies."""
    P = _dense_P(mdp)
    S = mdp.n_states
    pol = np.asarray(policy)
    if pol.ndim == 1:
        Ppi = P[pol, np.arange(S)]
    else:
        Ppi = np.einsum("sa,ast->st", pol, P)
    return float(mdp.start @ np.linalg.solve(np.eye(S) - mdp.gamma * Ppi, R))


def _brute_optimum(mdp, R):
    """max over all A^S deterministic policies of the dense value (tiny MDPs)."""
    import itertools
    return max(_dense_value(mdp, np.array(p), R)
               for p in itertools.product(range(mdp.n_actions), repeat=mdp.n_states))


@given(st.integers(0, 10_000))
def test_f_is_the_unclipped_ratio_of_dense_values(seed):
    """Every f of a batch equals value(pi_hat) / max over all policies, by brute force."""
    rng = np.random.default_rng(seed)
    mdp = random_mdp(6, 2, 2, gamma=0.8, deterministic=bool(seed % 2), rng=seed)
    R, Rhat = rng.normal(size=6), rng.normal(size=(6, 3))
    Rs = R - R.min()
    best = _brute_optimum(mdp, Rs)
    _, pols = dmirl.solve(mdp, Rhat)
    want = [_dense_value(mdp, pols[:, j], Rs) / best for j in range(3)]
    np.testing.assert_allclose(dmirl.learning_score(mdp, R, Rhat), want, rtol=1e-9)


def test_policy_score_of_a_stochastic_policy_is_the_dense_ratio():
    mdp = random_mdp(7, 2, 1, gamma=0.7, rng=3)
    rng = np.random.default_rng(2)
    R = rng.normal(size=7)
    pol = rng.dirichlet(np.ones(2), size=7)
    Rs = R - R.min()
    want = _dense_value(mdp, pol, Rs) / _brute_optimum(mdp, Rs)
    assert policy_score(mdp, pol, R) == pytest.approx(want, rel=1e-9)
    want_rand = _dense_value(mdp, random_policy(mdp), Rs) / _brute_optimum(mdp, Rs)
    assert policy_score(mdp, random_policy(mdp), R) == pytest.approx(want_rand, rel=1e-9)


def test_policy_score_takes_mdp_policy_reward_like_policy_values():
    mdp = random_mdp(6, 3, 2, gamma=0.8, rng=4)
    rng = np.random.default_rng(5)
    R = rng.normal(size=6)
    pol = rng.integers(0, 3, size=6)
    Rs = R - R.min()
    want = _dense_value(mdp, pol, Rs) / _brute_optimum(mdp, Rs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")               # the new order is not the deprecated one
        assert policy_score(mdp, pol, R) == pytest.approx(want, rel=1e-9)
        assert policy_score(mdp, policy=pol, true_reward=R) == pytest.approx(want, rel=1e-9)
    # the value in the numerator is policy_values' mean over the start distribution
    num = mdp.start @ dmirl.policy_values(mdp, pol, Rs)
    assert policy_score(mdp, pol, R) == pytest.approx(num / _brute_optimum(mdp, Rs),
                                                      rel=1e-9)


@pytest.mark.parametrize("kind", ["deterministic", "stochastic"])
def test_policy_score_old_argument_order_warns_and_gives_the_same_f(kind):
    mdp = random_mdp(6, 3, 2, gamma=0.8, rng=6)
    rng = np.random.default_rng(7)
    R = rng.normal(size=6)
    pol = rng.integers(0, 3, size=6) if kind == "deterministic" else random_policy(mdp)
    want = policy_score(mdp, pol, R)
    with pytest.warns(FutureWarning, match=r"policy_score\(mdp, policy, true_reward\)"):
        assert policy_score(mdp, R, pol) == want


def test_policy_score_rejects_a_bad_policy_in_either_position():
    mdp = random_mdp(6, 3, 2, gamma=0.8, rng=6)
    R = np.random.default_rng(7).normal(size=6)
    with pytest.raises(ValueError, match="policy"):
        policy_score(mdp, np.full(6, 3), R)          # action 3 of 3 actions
    with pytest.raises((TypeError, ValueError), match="policy"):
        policy_score(mdp, R, R)                      # no policy anywhere


def test_f_outside_the_unit_interval_warns_and_is_not_clipped(monkeypatch):
    """A wrong optimum (here: half the true one) shows up as f > 1, with a named warning."""
    import dmirl.evaluation as ev
    mdp = random_mdp(6, 2, 1, gamma=0.8, rng=1)
    R = np.random.default_rng(0).normal(size=6)
    Rs = R - R.min()
    true_best = _brute_optimum(mdp, Rs)
    real = ev._optimal_value
    monkeypatch.setattr(ev, "_optimal_value", lambda m, r: 0.5 * real(m, r))
    with pytest.warns(dmirl.ScoreRangeWarning, match="outside"):
        f = dmirl.learning_score(mdp, R, R)
    assert f == pytest.approx(2.0 * _dense_value(mdp, dmirl.solve(mdp, R)[1], Rs)
                              / true_best, rel=1e-9)
    with pytest.warns(dmirl.ScoreRangeWarning):
        g = policy_score(mdp, random_policy(mdp), R)
    assert g == pytest.approx(2.0 * _dense_value(mdp, random_policy(mdp), Rs) / true_best,
                              rel=1e-9)


def test_rounding_above_one_is_clipped_silently(monkeypatch):
    import warnings

    import dmirl.evaluation as ev
    mdp = random_mdp(6, 2, 1, gamma=0.8, rng=1)
    R = np.random.default_rng(0).normal(size=6)
    real = ev._optimal_value
    monkeypatch.setattr(ev, "_optimal_value", lambda m, r: real(m, r) * (1 - 1e-12))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert dmirl.learning_score(mdp, R, R) == 1.0


def test_linear_ceiling_accepts_a_sparse_apply_matrix_with_a_dense_fit_matrix():
    import scipy.sparse as sp
    rng = np.random.default_rng(5)
    Phi_fit = rng.random((20, 4))
    Phi_apply = sp.random(9, 4, density=0.5, random_state=1, format="csr")
    R = rng.normal(size=20)
    w = np.linalg.lstsq(Phi_fit, R, rcond=None)[0]
    np.testing.assert_allclose(linear_ceiling_reward(R, Phi_fit, Phi_apply),
                               Phi_apply.toarray() @ w, atol=1e-12)
    # and in the dual (more features than states)
    wide = rng.random((6, 15))
    wide_apply = sp.random(5, 15, density=0.4, random_state=2, format="csr")
    r6 = rng.normal(size=6)
    np.testing.assert_allclose(linear_ceiling_reward(r6, wide, wide_apply),
                               wide_apply.toarray() @ (np.linalg.pinv(wide) @ r6), atol=1e-9)
    np.testing.assert_allclose(linear_ceiling_reward(r6, sp.csr_matrix(wide), wide_apply),
                               wide_apply.toarray() @ (np.linalg.pinv(wide) @ r6), atol=1e-9)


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
    assert policy_score(mdp, random_policy(mdp), R) < dmirl.learning_score(mdp, R, R)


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
