"""Values, occupancies and feature expectations of fixed policies, against dense solves."""

import mdptoolbox.mdp as mdptoolbox
import numpy as np
import pytest
import scipy.sparse as sp

import dmirl
from dmirl.mdp import discounted_occupancy, random_mdp

from .helpers import dense_P, slippery_grid


def test_policy_values_agrees_with_pymdptoolbox_and_dense_solve():
    mdp = random_mdp(50, 3, 2, gamma=0.8, rng=3)
    R = np.random.default_rng(0).normal(size=50)
    pol = np.random.default_rng(1).integers(0, 3, size=50)
    ev = mdptoolbox.PolicyIteration(list(mdp.P), R, 0.8, policy0=pol, eval_type=0)
    Vtb = np.array(ev._evalPolicyMatrix() or ev.V)
    P = dense_P(mdp)[pol, np.arange(50)]
    Vd = np.linalg.solve(np.eye(50) - 0.8 * P, R)
    np.testing.assert_allclose(dmirl.policy_values(mdp, pol, R), Vd, atol=1e-10)
    np.testing.assert_allclose(Vtb, Vd, atol=1e-10)


def test_policy_values_stochastic_policy_is_mixture_of_dynamics():
    mdp = random_mdp(30, 2, 2, gamma=0.9, rng=5)
    pi = np.random.default_rng(2).dirichlet([1, 1], size=30)
    R = np.arange(30.0)
    P = dense_P(mdp)
    Ppi = pi[:, 0, None] * P[0] + pi[:, 1, None] * P[1]
    np.testing.assert_allclose(dmirl.policy_values(mdp, pi, R),
                               np.linalg.solve(np.eye(30) - 0.9 * Ppi, R), atol=1e-10)


def test_feature_expectations_adjoint_equals_per_state_solve():
    mdp = random_mdp(25, 3, 6, gamma=0.9, rng=2)
    pol = np.random.default_rng(0).integers(0, 3, size=25)
    mu = dmirl.feature_expectations(mdp, pol)
    per = dmirl.feature_expectations(mdp, pol, per_state=True)
    P = dense_P(mdp)[pol, np.arange(25)]
    ref = np.linalg.solve(np.eye(25) - 0.9 * P, mdp.features)
    np.testing.assert_allclose(per, ref, atol=1e-10)
    np.testing.assert_allclose(mu, mdp.start @ ref, atol=1e-10)


def test_feature_expectations_accepts_sparse_features():
    Phi = sp.random(30, 200, density=0.05, random_state=0, format="csr")
    mdp = dmirl.grid_mdp(5, 6, Phi, 0.9)
    pol = np.zeros(30, dtype=int)
    dense = mdp.with_features(Phi.toarray())
    np.testing.assert_allclose(dmirl.feature_expectations(mdp, pol),
                               dmirl.feature_expectations(dense, pol), atol=1e-12)


def test_occupancy_sums_to_horizon_and_matches_dense():
    mdp = random_mdp(20, 2, 1, gamma=0.7, deterministic=True, rng=9)
    pol = np.ones(20, dtype=int)
    x = discounted_occupancy(mdp, pol)
    assert x.sum() == pytest.approx(1 / 0.3)
    P = dense_P(mdp)[pol, np.arange(20)]
    np.testing.assert_allclose(x, np.linalg.solve((np.eye(20) - 0.7 * P).T, mdp.start))


def test_stochastic_policy_values_and_occupancy_match_dense_solves():
    mdp = slippery_grid(9, 11, np.random.default_rng(0).random((99, 3)), 0.97)
    pi = np.random.default_rng(1).dirichlet(np.ones(4), size=99)
    P = dense_P(mdp)
    Ppi = np.einsum("sa,ast->st", pi, P)
    R = np.random.default_rng(2).normal(size=(99, 2))
    np.testing.assert_allclose(dmirl.policy_values(mdp, pi, R),
                               np.linalg.solve(np.eye(99) - 0.97 * Ppi, R),
                               atol=1e-11 * np.abs(R).max() / 0.03)
    x = discounted_occupancy(mdp, pi)
    np.testing.assert_allclose(x, np.linalg.solve((np.eye(99) - 0.97 * Ppi).T, mdp.start),
                               atol=1e-12 / 0.03)
    mu = dmirl.feature_expectations(mdp, pi)
    np.testing.assert_allclose(mu, mdp.features.T @ np.linalg.solve(
        (np.eye(99) - 0.97 * Ppi).T, mdp.start), rtol=1e-11)


def test_occupancy_is_certified_iteratively_where_mass_piles_up(monkeypatch):
    # every state drifts to state 0, which keeps itself: x[0] ~ 1 / (1 - gamma)
    # while D = 1 / S; an inf-norm certificate relative to max D would sit below
    # the residual's round-off floor there and always fall back to sparse LU
    S, gamma = 300, 0.99
    rng = np.random.default_rng(5)
    mats = []
    for _ in range(2):
        P = np.zeros((S, S))
        P[np.arange(1, S), np.arange(S - 1)] = 0.7  # one step towards 0
        P[np.arange(S), rng.integers(0, S, S)] += 0.3
        P[0] = 0.0
        P[0, 0] = 1.0
        mats.append(sp.csr_matrix(P / P.sum(axis=1, keepdims=True)))
    mdp = dmirl.TabularMDP(mats, np.eye(S)[:, :3], gamma)

    def no_lu(*args, **kwargs):
        raise AssertionError("the iterative solve was not certified")

    monkeypatch.setattr("dmirl.mdp.evaluation.spla.splu", no_lu)
    pol = rng.integers(0, 2, S)
    x = discounted_occupancy(mdp, pol)
    M = np.eye(S) - gamma * dense_P(mdp)[pol, np.arange(S)]
    exact = np.linalg.solve(M.T, mdp.start)
    assert exact[0] > 1000 * mdp.start.max()  # the mass did pile up
    certificate = max(1e-13, 16 * np.finfo(float).eps / (1 - gamma))  # the documented one
    assert np.abs(x - exact).sum() <= 2 * certificate / (1 - gamma)
    assert np.abs(mdp.start - M.T @ x).sum() <= 2 * certificate


def test_bad_rewards_and_policies_are_named():
    mdp = dmirl.grid_mdp(2, 2, np.ones((4, 1)), 0.9)
    with pytest.raises(ValueError, match="reward: has 3 rows"):
        dmirl.solve(mdp, np.ones(3))
    with pytest.raises(ValueError, match="reward: 1 value is not finite"):
        dmirl.solve(mdp, np.array([0, np.inf, 0, 0]))
    with pytest.raises(ValueError, match=r"policy: values must be < 4"):
        dmirl.policy_values(mdp, np.array([0, 1, 2, 4]), np.ones(4))
    with pytest.raises(ValueError, match="rows of a stochastic"):
        dmirl.policy_values(mdp, np.full((4, 4), 0.3), np.ones(4))
