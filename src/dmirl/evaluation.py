"""The learning score f(w_hat) and its floor and roof (docs/design.md, "The learning score").

``f(w_hat) = e_true(mu(pi*_{w_hat})) / e_true(mu(pi*_{w_true}))`` with
``e_true(mu(pi)) = w_true . mu(pi)``: the true value, from the start
distribution, of the policy that is optimal for the learned reward, divided
by the best achievable. The true reward is first shifted by its minimum so
that every value is non-negative (the paper, footnote 4), so f lies in
[0, 1] whenever the optimum is right.

f is not clipped: a ratio outside [0, 1] by more than rounding means that the
"optimal" policy was not optimal (e.g. a solver stopped at its iteration
cap), and :class:`ScoreRangeWarning` says so; the unclipped ratio is
returned so that the error stays visible. Within rounding (``1e-9`` of the
optimum) the ratio is clipped to [0, 1].
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import scipy.sparse as sp

from ._typing import ArrayLike, FeaturesLike
from ._validation import as_features, as_float_array, as_policy, as_reward
from .linalg import (
    blocked_left_matmul,
    cholesky_if_well_conditioned,
    chunked_matmul,
    gram,
    psd_solve,
)
from .mdp import TabularMDP, discounted_occupancy, solve

__all__ = [
    "ScoreRangeWarning",
    "learning_score",
    "linear_ceiling_reward",
    "policy_score",
    "random_policy",
]

#: Relative slack (of the optimum) within which f is clipped to [0, 1] silently.
SCORE_RTOL = 1e-9


class ScoreRangeWarning(RuntimeWarning):
    """f left [0, 1] by more than rounding: the optimum it divides by is not optimal."""


def _shifted_true(mdp: TabularMDP, true_reward: ArrayLike) -> np.ndarray:
    R = as_float_array(true_reward, "true_reward", shape=(mdp.n_states,))
    shifted: np.ndarray = R - R.min()
    return shifted


def _optimal_value(mdp: TabularMDP, Rs: np.ndarray) -> float:
    """True value of the optimal policy for ``Rs``, evaluated exactly from its occupancy."""
    _, pol = solve(mdp, Rs)
    return float(discounted_occupancy(mdp, pol) @ Rs)


def _ratio(num: ArrayLike, den: float, what: str) -> np.ndarray:
    num = np.asarray(num, dtype=float)
    # A constant true reward makes every policy optimal: f = 1 by convention.
    if den <= 0:
        return np.ones_like(num)
    f = num / den
    out = (f < -SCORE_RTOL) | (f > 1.0 + SCORE_RTOL)
    if np.any(out):
        warnings.warn(
            f"{what}: f = {f[out].ravel()[0]!r} lies outside [0, 1] by more than "
            f"rounding ({int(out.sum())} of {f.size}): the policy taken as optimal for "
            "the true reward is not optimal (did the solver stop at its cap?); the "
            "unclipped ratio is returned", ScoreRangeWarning, stacklevel=3)
    ratio: np.ndarray = np.where(out, f, np.clip(f, 0.0, 1.0))
    return ratio


def learning_score(mdp: TabularMDP, true_reward: ArrayLike,
                   learned_reward: ArrayLike) -> float | np.ndarray:
    """The learning score f of a learned reward (the paper, Sec. "Experimental Results").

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
        A constant true reward gives f = 1 (every policy is optimal). Both
        values are exact policy evaluations (occupancy measures). A ratio
        outside [0, 1] by more than ``SCORE_RTOL`` is returned unclipped
        with a :class:`ScoreRangeWarning`.

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> rng = np.random.default_rng(0)
    >>> Phi = rng.random((20, 3))
    >>> mdp = dmirl.grid_mdp(4, 5, Phi, gamma=0.9)
    >>> R_true = Phi @ np.array([1.0, 0.0, -1.0])
    >>> dmirl.learning_score(mdp, R_true, R_true)      # the true reward's own policy
    1.0
    >>> f = dmirl.learning_score(mdp, R_true, -R_true)  # the worst reward there is
    >>> bool(0.0 <= f < 0.5)
    True
    """
    Rs = _shifted_true(mdp, true_reward)
    Rl, was_1d = as_reward(mdp, learned_reward, "learned_reward")
    _, pol = solve(mdp, Rl)
    best = _optimal_value(mdp, Rs)
    num = np.array([float(discounted_occupancy(mdp, pol[:, j]) @ Rs)
                    for j in range(pol.shape[1])])
    f = _ratio(num, best, "learning_score")
    return float(f[0]) if was_1d else f


def policy_score(mdp: TabularMDP, policy: ArrayLike, true_reward: ArrayLike) -> float:
    """f of an arbitrary policy: its true value divided by the optimum.

    The arguments come in the order of :func:`dmirl.policy_values`: the MDP,
    the policy, the reward (docs/design.md, "The learning score").

    Parameters
    ----------
    mdp : TabularMDP
    policy : (S,) int array or (S, A) array
        Deterministic or stochastic.
    true_reward : (S,) array
        Shifted by its minimum before use.

    Returns
    -------
    float
        In [0, 1]; unclipped with a :class:`ScoreRangeWarning` when the
        policy beats the solver's optimum by more than rounding.

    Notes
    -----
    The order ``(mdp, true_reward, policy)`` of earlier releases still works
    for one release, with a ``FutureWarning``: it is recognised when
    ``policy`` is not a policy of ``mdp`` but ``true_reward`` is. A reward
    whose values are all valid action indices cannot be told from a
    deterministic policy and is read in the new order.

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> mdp = dmirl.TabularMDP(np.array([[0, 1], [1, 0]]), np.eye(2), gamma=0.5)
    >>> dmirl.policy_score(mdp, np.array([0, 1]), [1.0, 0.0])   # optimal: go to state 0, stay
    1.0
    >>> round(dmirl.policy_score(mdp, np.array([1, 1]), [1.0, 0.0]), 4)
    0.6667
    """
    try:
        as_policy(mdp, policy)
    except (TypeError, ValueError):
        if not _is_policy(mdp, true_reward):
            raise
        warnings.warn("policy_score(mdp, true_reward, policy) is deprecated: pass "
                      "policy_score(mdp, policy, true_reward), the order of policy_values",
                      FutureWarning, stacklevel=2)
        policy, true_reward = true_reward, policy
    Rs = _shifted_true(mdp, true_reward)
    value = float(discounted_occupancy(mdp, policy) @ Rs)
    return float(_ratio(value, _optimal_value(mdp, Rs), "policy_score"))


def _is_policy(mdp: TabularMDP, x: object) -> bool:
    try:
        as_policy(mdp, x)
    except (TypeError, ValueError):
        return False
    return True


def random_policy(mdp: TabularMDP) -> np.ndarray:
    """The uniform-random stochastic policy, (S, A); its f is the floor of a figure.

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> mdp = dmirl.TabularMDP(np.array([[0, 1], [1, 0]]), np.eye(2), gamma=0.5)
    >>> dmirl.random_policy(mdp)
    array([[0.5, 0.5],
           [0.5, 0.5]])
    """
    return np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)


def linear_ceiling_reward(true_reward: ArrayLike, fit_features: FeaturesLike,
                          apply_features: FeaturesLike | None = None) -> np.ndarray:
    """The best linear-in-features reward: least squares of R_true on Phi.

    Its f is the roof that any DM-IRL fit on these features can hope for
    (docs/design.md, "The learning score").

    Parameters
    ----------
    true_reward : (S,) array
        ``R_true`` on the states the fit sees.
    fit_features : (S, k) array
        ``Phi`` of those states.
    apply_features : (S', k) array, optional
        ``Phi`` of the states the reward is used on (default: ``fit_features``).

    Returns
    -------
    (S',) ndarray
        ``Phi_apply @ w`` with ``w`` the minimum-norm least-squares solution of
        ``Phi_fit w = R_true``. For ``k > S`` (the expanded pool) it is
        computed in the dual, ``w = Phi_fit^T (Phi_fit Phi_fit^T)^+ R_true``,
        which costs one (S, S) Gram matrix instead of an (S, k) SVD.

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> Phi = np.ones((3, 1))                            # one constant feature
    >>> dmirl.linear_ceiling_reward([1.0, 2.0, 3.0], Phi)  # the best it can do: the mean
    array([2., 2., 2.])
    """
    Phi = as_features(fit_features, "fit_features", keep_float32=True)
    R = as_float_array(true_reward, "true_reward", shape=(Phi.shape[0],))
    if apply_features is None:
        apply = Phi
    else:
        apply = as_features(apply_features, "apply_features", keep_float32=True)
        if apply.shape[1] != Phi.shape[1]:
            raise ValueError(f"apply_features: has {apply.shape[1]} columns, but "
                             f"fit_features has {Phi.shape[1]}")
    S, k = Phi.shape
    if not isinstance(Phi, np.ndarray):  # sparse
        Phi = Phi.toarray()
    if k <= S:
        w = np.linalg.lstsq(np.asarray(Phi, dtype=np.float64), R, rcond=None)[0]
        return _apply(apply, w)
    if apply_features is None:
        # Full row rank means the fit interpolates; a spread subset of 2 S
        # columns shows it without forming the whole (S, S) Gram matrix.
        idx = np.unique(np.linspace(0, k - 1, min(k, 2 * S)).astype(np.int64))
        if cholesky_if_well_conditioned(gram(Phi[:, idx])) is not None:
            interpolated: np.ndarray = R.copy()
            return interpolated
        G = gram(Phi)
        fitted: np.ndarray = G @ psd_solve(G, R)
        return fitted
    a = psd_solve(gram(Phi), R)
    # w = Phi^T a, then apply @ w, both without a float64 copy of Phi.
    return _apply(apply, blocked_left_matmul(a[None, :], Phi)[0])


def _apply(apply: Any, w: np.ndarray) -> np.ndarray:
    """``apply @ w`` as a float64 (S',) array for a dense (any float) or sparse ``apply``."""
    if sp.issparse(apply):
        return np.asarray(apply @ w, dtype=np.float64).ravel()
    return chunked_matmul(apply, w)
