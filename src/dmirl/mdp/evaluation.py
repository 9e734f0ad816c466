"""Values, occupancies and feature expectations of fixed policies.

Deterministic policies on deterministic MDPs are summed exactly by pointer
doubling (:mod:`dmirl.mdp.doubling`); every other evaluation solves ``(I -
gamma P_pi) X = B`` or its adjoint by BiCGSTAB certified on the true residual
(:mod:`dmirl.mdp.bicgstab`), compiled when numba is available, with sparse LU
as the fallback.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .._typing import ArrayLike, FeaturesLike, PolicyLike
from .._validation import as_features, as_policy, as_reward
from . import _compiled
from .bicgstab import bicgstab_rows, evaluation_tolerance, max_matvecs, occupancy_tolerance
from .doubling import occupancy_by_doubling, values_by_doubling
from .model import TabularMDP

__all__ = ["discounted_occupancy", "feature_expectations", "policy_values"]


def _det_successors(mdp: TabularMDP, pol: np.ndarray) -> np.ndarray:
    """Successor of every state under deterministic policies ``pol (S, n)``."""
    succ: np.ndarray = mdp.next_state[pol, np.arange(mdp.n_states)[:, None]]
    return succ


def _solve_chain(mdp: TabularMDP, kind: str, pol: np.ndarray, B: np.ndarray,
                 tol: np.ndarray, transpose: bool = False,
                 one_norm: bool = False) -> np.ndarray:
    """``X (S, n)`` with ``||B - (I - gamma P_pi) X||_inf <= tol`` column by column.

    With ``transpose`` the system is ``(I - gamma P_pi)^T X = B`` (occupancies);
    with ``one_norm`` the certificate is on the residual's 1-norm.
    BiCGSTAB checked on the true residual: compiled per column with numba (on
    the ELL layout of ``P_pi``, gathered from the stack for a deterministic
    policy; for the transpose, a compiled counting sort builds ``P_pi^T`` in
    the same layout), else batched over the columns in numpy (one
    sparse-times-dense product per step); a column it cannot certify is solved
    by sparse LU.
    """
    S, n = B.shape
    gamma = mdp.gamma
    B = np.asarray(B, dtype=np.float64)
    max_mv = max_matvecs(gamma)
    P = None
    X: np.ndarray
    if _compiled.available():
        if kind == "det":
            E = _compiled.policy_ell(_compiled.stack_ell(mdp), S, mdp.n_actions, pol)
        else:
            E = _compiled.ell_from_csr([mdp.transition_matrix(pol)])
        X, ok = _compiled.solve_chain_compiled(E, gamma, B, tol, max_mv, transpose,
                                                one_norm)
    else:
        P = mdp.transition_matrix(pol)
        Pop = sp.csr_matrix(P.T) if transpose else P
        X = np.ascontiguousarray(B.T).copy()

        def op(Y: np.ndarray) -> np.ndarray:
            out: np.ndarray = Y - gamma * np.asarray(Pop @ Y.T).T
            return out

        ok = bicgstab_rows(op, np.ascontiguousarray(B.T), X, np.asarray(tol, float), max_mv,
                           one_norm)
        X = X.T.copy()
    if not ok.all():
        P = mdp.transition_matrix(pol) if P is None else P
        M = sp.identity(S, format="csr") - gamma * P
        lu = spla.splu(sp.csc_matrix(M.T if transpose else M))
        bad = np.flatnonzero(~ok)
        X[:, bad] = lu.solve(np.ascontiguousarray(B[:, bad]))
    return X


def policy_values(mdp: TabularMDP, policy: PolicyLike, reward: ArrayLike) -> np.ndarray:
    """Exact values of a fixed policy: ``V = (I - gamma P_pi)^{-1} R``.

    Parameters
    ----------
    mdp : TabularMDP
    policy : (S,) int array or (S, A) array
        Deterministic or stochastic policy.
    reward : (S,) or (S, n) array
        State reward(s).

    Returns
    -------
    values : (S,) or (S, n) ndarray
        Expected discounted return from every state (the paper,
        Eq. 1). Deterministic
        policies on deterministic MDPs are evaluated by pointer doubling; all
        others by BiCGSTAB with a certified residual (``|V - V_exact| <=
        1e-13 max|R| / (1 - gamma)`` for gamma up to about 0.98), sparse LU
        as the fallback.

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> mdp = dmirl.TabularMDP(np.array([[0, 1], [1, 0]]), np.eye(2), gamma=0.5)
    >>> dmirl.policy_values(mdp, np.array([1, 1]), [1.0, 0.0])  # 1 + 0.25 + 0.0625 + ...
    array([1.33333333, 0.66666667])
    """
    kind, pol = as_policy(mdp, policy)
    R, was_1d = as_reward(mdp, reward)
    if kind == "det" and mdp.is_deterministic:
        succ = _det_successors(mdp, pol[:, None])[:, 0]
        V = values_by_doubling(R, np.broadcast_to(succ[:, None], R.shape), mdp.gamma)
    else:
        scale = np.abs(R).max(axis=0) / (1.0 - mdp.gamma)
        scale = np.where(scale > 0, scale, 1.0)
        V = _solve_chain(mdp, kind, pol, R, evaluation_tolerance(scale, mdp.gamma))
    return V[:, 0] if was_1d else V



def feature_expectations(mdp: TabularMDP, policy: PolicyLike, per_state: bool = False,
                         features: FeaturesLike | None = None) -> np.ndarray:
    """Discounted feature expectations ``mu(pi)`` of a policy (the paper, Eq. 2).

    Parameters
    ----------
    mdp : TabularMDP
    policy : (S,) int array or (S, A) array
    per_state : bool
        If True return ``(I - gamma P_pi)^{-1} Phi`` of shape (S, k): the
        feature expectations from every start state. Otherwise return
        ``mu = D^T (I - gamma P_pi)^{-1} Phi`` of shape (k,), computed with
        one adjoint solve ``(I - gamma P_pi)^T x = D`` and ``mu = Phi^T x``
        (one right-hand side, whatever k is).
    features : (S, k') array, optional
        Features to use instead of ``mdp.features``.

    Returns
    -------
    mu : (k,) or (S, k) ndarray

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> mdp = dmirl.TabularMDP(np.array([[0, 1], [1, 0]]), np.eye(2), gamma=0.5)
    >>> dmirl.feature_expectations(mdp, np.array([0, 0]))  # stay put (one-hot features)
    array([1., 1.])
    """
    kind, pol = as_policy(mdp, policy)
    Phi = mdp.features if features is None else as_features(features, "features",
                                                            n_states=mdp.n_states)
    if per_state:
        dense = np.asarray(Phi) if isinstance(Phi, np.ndarray) else Phi.toarray()  # else CSR
        return policy_values(mdp, pol, dense)
    x = discounted_occupancy(mdp, pol)
    mu = Phi.T @ x
    return np.asarray(mu).ravel()


def discounted_occupancy(mdp: TabularMDP, policy: PolicyLike) -> np.ndarray:
    """Discounted state occupancy ``x = (I - gamma P_pi)^{-T} D`` of a policy.

    Parameters
    ----------
    mdp : TabularMDP
        ``D`` is ``mdp.start``.
    policy : (S,) int array or (S, A) array
        Deterministic or stochastic policy.

    Returns
    -------
    x : (S,) ndarray
        ``x[s] = sum_t gamma^t Pr(s_t = s)`` from the start distribution;
        ``x.sum() == 1 / (1 - gamma)``. Deterministic chains are summed by
        pointer doubling; otherwise the adjoint system is solved by BiCGSTAB,
        certified to ``||x - x_exact||_1 <= 1e-13 / (1 - gamma)`` (a relative
        1e-13; see :func:`dmirl.mdp.bicgstab.occupancy_tolerance` for gamma
        near 1).

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> mdp = dmirl.TabularMDP(np.array([[0, 1], [1, 0]]), np.eye(2), gamma=0.5)
    >>> dmirl.discounted_occupancy(mdp, np.array([1, 1]))  # always switch: half the time in each
    array([1., 1.])
    """
    kind, pol = as_policy(mdp, policy)
    if kind == "det" and mdp.is_deterministic:
        succ = mdp.next_state[pol, np.arange(mdp.n_states)]
        return occupancy_by_doubling(np.asarray(mdp.start), succ, mdp.gamma)
    # the adjoint system (I - gamma P_pi)^T x = D, by the same certified iteration
    d = np.asarray(mdp.start, dtype=np.float64)
    return _solve_chain(mdp, kind, pol, d[:, None], np.array([occupancy_tolerance(mdp.gamma)]),
                       transpose=True, one_norm=True)[:, 0]
