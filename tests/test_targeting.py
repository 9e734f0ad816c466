"""dmirl.targeting: its own module, re-exported by dmirl.hardness."""

import numpy as np

import dmirl
from dmirl import hardness, targeting


def test_target_policy_lives_in_targeting_and_hardness_re_exports_it():
    assert hardness.target_policy is targeting.target_policy
    assert targeting.target_policy.__module__ == "dmirl.targeting"


def test_a_mixture_of_two_policies_is_reached_exactly():
    """mu is affine in the occupancy: the midpoint of two deterministic policies' mu
    is reached by a randomised policy, checked by a dense solve."""
    mdp = dmirl.random_mdp(6, 2, 3, gamma=0.8, deterministic=True, rng=2)
    P = np.stack([p.toarray() for p in mdp.P])
    Phi = np.asarray(mdp.features)

    def mu(pol):  # pol (S, A) probabilities
        Ppi = np.einsum("sa,ast->st", pol, P)
        return mdp.start @ np.linalg.solve(np.eye(6) - 0.8 * Ppi, Phi)
    a, b = np.eye(2)[np.zeros(6, int)], np.eye(2)[np.ones(6, int)]
    target = 0.5 * (mu(a) + mu(b))
    pol = targeting.target_policy(mdp, target)
    assert pol is not None
    np.testing.assert_allclose(mu(pol), target, atol=1e-7)


def test_a_basis_matches_the_target_only_in_its_coordinates():
    """With ``basis`` the LP matches basis^T mu: a target that no policy reaches in
    full is reached along a direction that a reachable point shares with it."""
    import pytest

    mdp = dmirl.random_mdp(8, 3, 4, gamma=0.8, deterministic=True, rng=5)
    a = dmirl.feature_expectations(mdp, np.eye(3)[np.zeros(8, int)])
    b = dmirl.feature_expectations(mdp, np.eye(3)[np.full(8, 2)])
    mid = 0.5 * (a + b)
    u = (b - a) / np.linalg.norm(b - a)
    w = np.linalg.qr(np.column_stack([u, np.ones(4)]))[0][:, 1]  # a second direction
    Q = np.column_stack([u, w])
    # leave the two coordinates of Q and move far in the others: out of reach in full
    away = np.linalg.svd(Q.T)[2][2:].T @ np.full(2, 50.0)
    far = mid + away
    assert targeting.target_policy(mdp, far) is None
    pol = targeting.target_policy(mdp, far, basis=Q)
    assert pol is not None
    np.testing.assert_allclose(Q.T @ dmirl.feature_expectations(mdp, pol), Q.T @ mid,
                               atol=1e-7)
    # the identity basis is the unprojected program
    full = targeting.target_policy(mdp, mid, basis=np.eye(4))
    np.testing.assert_allclose(dmirl.feature_expectations(mdp, full), mid, atol=1e-7)
    with pytest.raises(ValueError, match=r"basis: expected shape \(4, m\)"):
        targeting.target_policy(mdp, mid, basis=np.eye(3))
