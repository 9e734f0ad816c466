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


def _chunked_matmul(A, B, chunk: int = 4096) -> np.ndarray:
    """``A @ B`` in float64 without a float64 copy of a large float32 ``A`` (S, k)."""
    A_is_wide = A.shape[1] > chunk
    if not A_is_wide or A.dtype == np.float64:
        return np.asarray(A, dtype=np.float64) @ B
    out = np.zeros((A.shape[0],) + B.shape[1:])
    for j in range(0, A.shape[1], chunk):
        out += np.asarray(A[:, j:j + chunk], dtype=np.float64) @ B[j:j + chunk]
    return out


def _gram(Phi, chunk: int = 4096) -> np.ndarray:
    """``Phi @ Phi.T`` in float64, accumulated over column chunks: (S, S)."""
    S, k = Phi.shape
    G = np.zeros((S, S))
    for j in range(0, k, chunk):
        blk = np.asarray(Phi[:, j:j + chunk], dtype=np.float64)
        G += blk @ blk.T
    return G


def linear_ceiling_reward(true_reward, fit_features, apply_features=None) -> np.ndarray:
    """The best linear-in-features reward: least squares of R_true on Phi (SPEC §7).

    Its f is the roof that any DM-IRL fit on these features can hope for.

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
    if sp.issparse(Phi):
        Phi = Phi.toarray()
        apply = apply.toarray() if sp.issparse(apply) else apply
    if k <= S:
        w = np.linalg.lstsq(np.asarray(Phi, dtype=np.float64), R, rcond=None)[0]
        return np.asarray(apply, dtype=np.float64) @ w
    if apply_features is None:
        # Full row rank (checked on a spread subset of 2 S columns, about 20x
        # cheaper than the whole Gram matrix) means the fit interpolates.
        idx = np.unique(np.linspace(0, k - 1, min(k, 2 * S)).astype(np.int64))
        if _cholesky_if_well_conditioned(_gram(Phi[:, idx])) is not None:
            return R.copy()
        G = _gram(Phi)
        return G @ _psd_solve(G, R)
    a = _psd_solve(_gram(Phi), R)
    # w = Phi^T a, then apply @ w, both without a float64 copy of Phi.
    return _chunked_matmul(apply, _transpose_matvec(Phi, a))


def _cholesky_if_well_conditioned(G: np.ndarray):
    """Cholesky factor of a symmetric PSD ``G`` if cond(G) < 1 / (S eps), else None."""
    import scipy.linalg as sla
    try:
        c = sla.cho_factor(G, lower=True, check_finite=False)
    except np.linalg.LinAlgError:
        return None
    d = np.diag(c[0])
    if d.min() ** 2 > d.max() ** 2 * G.shape[0] * np.finfo(float).eps:
        return c
    return None


def _psd_solve(G: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``G^+ R`` for a symmetric PSD ``G``: Cholesky when it is well conditioned,
    an eigendecomposition (pseudo-inverse) otherwise (about ten times dearer)."""
    import scipy.linalg as sla
    c = _cholesky_if_well_conditioned(G)
    if c is not None:
        return sla.cho_solve(c, R, check_finite=False)
    evals, evecs = np.linalg.eigh(G)
    keep = evals > evals.max() * G.shape[0] * np.finfo(float).eps
    return evecs[:, keep] @ ((evecs[:, keep].T @ R) / evals[keep])


def _transpose_matvec(Phi, a, chunk: int = 4096) -> np.ndarray:
    """``Phi.T @ a`` in float64 for a large float32 ``Phi`` (S, k): (k,)."""
    k = Phi.shape[1]
    out = np.empty(k)
    for j in range(0, k, chunk):
        out[j:j + chunk] = np.asarray(Phi[:, j:j + chunk], dtype=np.float64).T @ a
    return out
