"""Distances between rewards that ignore what no policy can see: EPIC.

Gleave, Dennis, Legg, Russell and Leike, "Quantifying differences in reward
functions", ICLR 2021. EPIC first *canonicalises* a reward
``R(s, a, s')`` with coverage distributions ``D_S`` over states and ``D_A`` over
actions,

    C(R)(s, a, s') = R(s, a, s') + E[gamma R(s', A, S') - R(s, A, S') - gamma R(S, A, S')]

with ``S, S' ~ D_S`` and ``A ~ D_A`` independent, which removes potential
shaping ``gamma Phi(s') - Phi(s)`` and constant shifts; then it takes the
Pearson distance ``sqrt((1 - rho) / 2)`` of the two canonical rewards over
``(s, a, s')`` drawn from ``D_S x D_A x D_S``, which also ignores positive
scaling. It lies in [0, 1]: 0 for rewards that order every policy alike in
every MDP on those states and actions, 1 for opposite ones.

dmirl's rewards are of the state (docs/design.md, "Conventions"): ``R(s, a, s')
= R(s)``, for which the canonical reward is ``gamma (R(s') - E_D R)`` and EPIC
is the Pearson distance of the two rewards over ``D_S``; :func:`epic_distance`
uses that closed form when both are ``(S,)`` and the dense ``(S, A, S)`` form
otherwise.
"""

from __future__ import annotations

import numpy as np

from ._validation import as_float_array, check_gamma

__all__ = ["canonical_reward", "epic_distance"]


def _dist(p, n, name):
    if p is None:
        return np.full(n, 1.0 / n)
    d = as_float_array(p, name, ndim=1)
    if d.size != n or np.any(d < 0) or not np.isclose(d.sum(), 1.0):
        raise ValueError(f"{name}: expected {n} non-negative probabilities summing to 1")
    return d


def _as_sas(R, n_actions=1):
    R = as_float_array(R, "reward", ndim=(1, 3))
    if R.ndim == 1:
        return np.broadcast_to(R[:, None, None], (R.size, n_actions, R.size))
    if R.shape[0] != R.shape[2]:
        raise ValueError(f"reward: an (S, A, S) array needs equal first and last axes, got "
                         f"{R.shape}")
    return R


def canonical_reward(reward, gamma, state_dist=None, action_dist=None) -> np.ndarray:
    """EPIC's canonically shaped reward ``C(R) (S, A, S)`` (module docstring).

    Parameters
    ----------
    reward : (S,) or (S, A, S) array
        A state reward (``R(s, a, s') = R(s)``) or a transition reward.
    gamma : float in [0, 1]
    state_dist : (S,) array, optional
        ``D_S`` (default uniform).
    action_dist : (A,) array, optional
        ``D_A`` (default uniform).

    Returns
    -------
    (S, A, S) ndarray
    """
    g = check_gamma(gamma, allow_one=True)
    A = 1 if action_dist is None else np.asarray(action_dist).size
    R = _as_sas(reward, A)
    S, A = R.shape[0], R.shape[1]
    ds, da = _dist(state_dist, S, "state_dist"), _dist(action_dist, A, "action_dist")
    # m(x) = E_{A, S'}[R(x, A, S')]; c = E_{S, A, S'}[R(S, A, S')]
    m = np.einsum("xay,a,y->x", R, da, ds)
    c = float(ds @ m)
    return R + g * m[None, None, :] - m[:, None, None] - g * c


def epic_distance(reward_a, reward_b, gamma, state_dist=None, action_dist=None) -> float:
    """EPIC distance between two rewards, in [0, 1] (module docstring).

    Parameters
    ----------
    reward_a, reward_b : (S,) or (S, A, S) arrays
    gamma : float in [0, 1]
    state_dist, action_dist : arrays, optional
        Coverage distributions (default uniform); the Pearson correlation is taken
        over ``D_S x D_A x D_S``.

    Returns
    -------
    float
        ``sqrt((1 - rho) / 2)``; 0.5 (no correlation) when either canonical reward
        is constant.
    """
    a = as_float_array(reward_a, "reward_a", ndim=(1, 3))
    b = as_float_array(reward_b, "reward_b", ndim=(1, 3))
    if a.shape[0] != b.shape[0]:
        raise ValueError(f"reward_a, reward_b: {a.shape[0]} and {b.shape[0]} states")
    if a.ndim == 1 and b.ndim == 1:
        check_gamma(gamma, allow_one=True)
        w = _dist(state_dist, a.size, "state_dist")
        xa, xb = a - w @ a, b - w @ b
        num, den = w @ (xa * xb), np.sqrt((w @ xa ** 2) * (w @ xb ** 2))
    else:
        A = a.shape[1] if a.ndim == 3 else b.shape[1]
        if a.ndim == 3 and b.ndim == 3 and a.shape != b.shape:
            raise ValueError(f"reward_a, reward_b: shapes {a.shape} and {b.shape} differ")
        ca = canonical_reward(a, gamma, state_dist, action_dist if a.ndim == 3 or
                              action_dist is not None else np.full(A, 1.0 / A))
        cb = canonical_reward(b, gamma, state_dist, action_dist if b.ndim == 3 or
                              action_dist is not None else np.full(A, 1.0 / A))
        S = ca.shape[0]
        ds = _dist(state_dist, S, "state_dist")
        da = _dist(action_dist, A, "action_dist")
        w = ds[:, None, None] * da[None, :, None] * ds[None, None, :]
        xa, xb = ca - (w * ca).sum(), cb - (w * cb).sum()
        num, den = (w * xa * xb).sum(), np.sqrt((w * xa ** 2).sum() * (w * xb ** 2).sum())
    rho = float(num / den) if den > 0 else 0.0
    return float(np.sqrt(max(1.0 - min(rho, 1.0), 0.0) / 2.0))
