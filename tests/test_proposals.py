"""dmirl.proposals: randomised policies aimed at the least-covered feature directions."""

import numpy as np
import pytest

import dmirl
from dmirl import active, bounds, proposals
from dmirl.proposals import propose_policies


def test_propose_policies_lives_in_proposals_and_stays_importable_from_active_and_bounds():
    assert proposals.propose_policies.__module__ == "dmirl.proposals"
    assert bounds.propose_policies is proposals.propose_policies
    assert active.propose_policies is proposals.propose_policies
    assert active.difference_basis is proposals.difference_basis


def _brute_force_feature_expectations(next_state, Phi, gamma):
    """mu of every deterministic policy and of the uniform random one, by dense solves.

    ``next_state[a, s]`` deterministic successors, uniform start; mu =
    Phi^T (I - gamma P_pi)^{-T} D. Returns ``(mus (A^S, k), mu_random (k,))``.
    """
    import itertools

    A, S = next_state.shape
    D = np.full(S, 1.0 / S)
    P = np.zeros((A, S, S))
    P[np.repeat(np.arange(A), S), np.tile(np.arange(S), A), next_state.ravel()] = 1.0

    def mu(P_pi):
        return Phi.T @ np.linalg.solve((np.eye(S) - gamma * P_pi).T, D)

    mus = np.array([mu(P[list(pol), np.arange(S)])
                    for pol in itertools.product(range(A), repeat=S)])
    return mus, mu(P.mean(axis=0))


def test_propose_policies_extends_each_direction_along_its_further_side():
    """Every proposed direction u points to the side of the achievable set that
    reaches further from the random policy's mu: max_pi (mu_pi - c) . u, found by
    enumerating all deterministic policies, beats the same along -u."""
    from dmirl.mdp import TabularMDP

    rng = np.random.default_rng(3)
    S, A, k, gamma = 6, 2, 3, 0.8
    next_state = rng.integers(0, S, size=(A, S))
    Phi = rng.random((S, k)) ** 3  # skewed features: the set is lopsided around c
    mdp = TabularMDP(next_state, Phi, gamma)
    mus, c = _brute_force_feature_expectations(next_state, Phi, gamma)
    np.testing.assert_allclose(dmirl.feature_expectations(mdp, np.full((S, A), 1 / A)), c,
                               rtol=1e-10)
    M = rng.random((4, k))
    policies, dirs = propose_policies(mdp, M, 6, rng=0, reach=0.9)
    assert dirs.shape == (6, k)
    for u, pol in zip(dirs, policies):
        further, other = np.max((mus - c) @ u), np.max((mus - c) @ -u)
        assert abs(further - other) > 1e-3  # the two sides differ: the choice matters
        assert further > other
        # and the policy moves along u, no further than the set reaches
        step = (dmirl.feature_expectations(mdp, pol) - c) @ u
        assert 0 < step <= further + 1e-9


def test_many_features_aim_along_few_directions_and_still_reach_out():
    """Above ``lp_directions`` features the LP matches mu along u and a few more
    least-covered directions only; each policy still moves out along its u, as far
    as the unprojected program takes it (within 5 %), and ``None`` is that program."""

    Phi = np.random.default_rng(1).random((36, 12))
    mdp = dmirl.grid_mdp(6, 6, Phi, gamma=0.9)
    M = np.random.default_rng(2).random((5, 12))
    c = dmirl.feature_expectations(mdp, np.full((36, 4), 0.25))
    few, dirs = propose_policies(mdp, M, 4, rng=0, lp_directions=3)
    full, dirs_full = propose_policies(mdp, M, 4, rng=0, lp_directions=None)
    np.testing.assert_array_equal(dirs, dirs_full)  # the same aims
    for u, p, q in zip(dirs, few, full):
        step = (dmirl.feature_expectations(mdp, p) - c) @ u
        step_full = (dmirl.feature_expectations(mdp, q) - c) @ u
        assert step_full > 0 and step >= 0.95 * step_full
        _, best = dmirl.solve(mdp, Phi @ u)  # the furthest any policy goes along u
        assert step <= (dmirl.feature_expectations(mdp, best) - c) @ u + 1e-9
    with pytest.raises(ValueError, match="lp_directions"):
        propose_policies(mdp, M, 1, lp_directions=0)
