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
