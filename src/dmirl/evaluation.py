"""The learning score f(w_hat) and its floor and roof (SPEC §3).

``f(w_hat) = e_true(mu(pi*_{w_hat})) / e_true(mu(pi*_{w_true}))`` with
``e_true(mu(pi)) = w_true . mu(pi)``: the true value, from the start
distribution, of the policy that is optimal for the learned reward, divided
by the best achievable. The true reward is first shifted by its minimum so
that every value is non-negative (the paper's footnote 4), so f lies in
[0, 1].
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ._validation import as_features, as_float_array
from .mdp import TabularMDP, _as_policy, _as_reward, discounted_occupancy, solve

__all__ = [
    "learning_score",
    "linear_ceiling_reward",
    "policy_score",
    "random_policy",
]


def _shifted_true(mdp: TabularMDP, true_reward) -> np.ndarray:
    R = as_float_array(true_reward, "true_reward", shape=(mdp.n_states,))
    return R - R.min()


def _optimal_value(mdp: TabularMDP, Rs: np.ndarray) -> float:
    V, _ = solve(mdp, Rs)
    return float(mdp.start @ V)


def _ratio(num, den):
    # A constant true reward makes every policy optimal: f = 1 by convention.
    if den <= 0:
        return np.ones_like(np.asarray(num, dtype=float))
    return np.clip(np.asarray(num) / den, 0.0, 1.0)


def learning_score(mdp: TabularMDP, true_reward, learned_reward):
    """The learning score f of a learned reward (SPEC §3).

    Parameters
    ----------
    mdp : TabularMDP
        The MDP in which the learned policy acts (the learner's own).
    true_reward : (S,) array
        ``R_true``; shifted by its minimum before use.
    learned_reward : (S,) or (S, n) array
        ``R_hat = Phi @ w_hat``; a batch of n rewards is scored in one call.

    Returns
    -------
    f : float, or (n,) ndarray for a batch
        In [0, 1]. The learned policy is the greedy optimal policy of
        :func:`dmirl.solve` for ``R_hat``: among actions whose values tie
        within ``1e-12 * max|R_hat| / (1 - gamma)`` the lowest action index is
        taken, so a constant learned reward gives the "always action 0" policy.
        A constant true reward gives f = 1 (every policy is optimal).
    """
    Rs = _shifted_true(mdp, true_reward)
    Rl, was_1d = _as_reward(mdp, learned_reward, "learned_reward")
    _, pol = solve(mdp, Rl)
    best = _optimal_value(mdp, Rs)
    num = np.array([float(discounted_occupancy(mdp, pol[:, j]) @ Rs)
                    for j in range(pol.shape[1])])
    f = _ratio(num, best)
    return float(f[0]) if was_1d else f


def policy_score(mdp: TabularMDP, true_reward, policy) -> float:
    """f of an arbitrary (deterministic or stochastic) policy: its true value / the optimum."""
    Rs = _shifted_true(mdp, true_reward)
    _as_policy(mdp, policy)
    value = float(discounted_occupancy(mdp, policy) @ Rs)
    return float(_ratio(value, _optimal_value(mdp, Rs)))


def random_policy(mdp: TabularMDP) -> np.ndarray:
    """The uniform-random stochastic policy, (S, A); its f is the floor of a figure."""
    return np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)


def linear_ceiling_reward(true_reward, features) -> np.ndarray:
    """The best linear-in-features reward: least squares of R_true on Phi.

    Parameters
    ----------
    true_reward : (S,) array
    features : (S, k) array or sparse

    Returns
    -------
    (S,) ndarray
        ``Phi @ w`` with ``w = argmin ||Phi w - R_true||_2`` (minimum norm);
        its f is the roof any DM-IRL fit on these features can hope for.
    """
    Phi = as_features(features, "features")
    R = as_float_array(true_reward, "true_reward", shape=(Phi.shape[0],))
    if sp.issparse(Phi):
        from scipy.sparse.linalg import lsqr
        w = lsqr(Phi, R, atol=1e-12, btol=1e-12)[0]
        return np.asarray(Phi @ w).ravel()
    w = np.linalg.lstsq(Phi, R, rcond=None)[0]
    return Phi @ w
