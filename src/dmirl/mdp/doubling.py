"""Exact values and occupancies of deterministic chains by pointer doubling.

A deterministic policy on a deterministic MDP is a functional graph
``s -> succ[s]``; its values ``V = sum_t gamma^t R[succ^t(s)]`` need no linear
solve. After k doublings (squarings of the successor map) the sum holds 2^k
terms; the tail is below round-off once ``gamma^(2^k) < 1e-17``, so the work is
O(S log(1/(1 - gamma))) per chain.
"""

from __future__ import annotations

import numpy as np

__all__ = ["doubling_horizon", "flat_values_by_doubling", "occupancy_by_doubling",
           "values_by_doubling"]


def doubling_horizon(gamma: float, rel_tol: float = 1e-17) -> int:
    """Number of squarings k with gamma^(2^k) < rel_tol (tail below round-off)."""
    if gamma == 0.0:
        return 0
    steps = np.log(rel_tol) / np.log(gamma)
    return max(0, int(np.ceil(np.log2(max(steps, 1.0)))))


def values_by_doubling(R: np.ndarray, succ: np.ndarray, gamma: float) -> np.ndarray:
    """Exact values of n deterministic chains: ``V (S, n)`` from ``R, succ (S, n)``.

    ``V[:, j] = sum_t gamma^t R[succ^t(s), j]`` along column j's successors.
    """
    S, n = R.shape
    # Flat indices into the C-ordered (S, n) arrays: column j stays column j.
    nxt = (succ * n + np.arange(n)).ravel()
    r = np.ascontiguousarray(R, dtype=np.float64).ravel()
    return flat_values_by_doubling(r, nxt, gamma).reshape(S, n)


def flat_values_by_doubling(r: np.ndarray, succ: np.ndarray, gamma: float) -> np.ndarray:
    """Values ``sum_t gamma^t r[succ^t(i)]`` of one flat functional graph, (N,).

    ``r, succ: (N,)``; several chains laid side by side (successor indices
    offset per chain) are one graph.
    """
    acc: np.ndarray = r.copy()
    nxt = succ
    g = gamma
    for _ in range(doubling_horizon(gamma)):
        acc += g * acc[nxt]
        nxt = nxt[nxt]
        g *= g
    return acc


def occupancy_by_doubling(d: np.ndarray, succ: np.ndarray, gamma: float) -> np.ndarray:
    """Discounted occupancy ``x = sum_t gamma^t (P^T)^t d`` of a deterministic chain.

    ``d, succ: (S,)``. The adjoint of :func:`values_by_doubling`: mass is
    pushed forward with ``bincount`` while the successor map is squared.
    """
    S = d.shape[0]
    acc = d.astype(np.float64, copy=True)
    nxt = succ
    g = gamma
    for _ in range(doubling_horizon(gamma)):
        acc = acc + g * np.bincount(nxt, weights=acc, minlength=S)
        nxt = nxt[nxt]
        g *= g
    return acc
