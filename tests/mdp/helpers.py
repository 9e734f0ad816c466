"""Independent references and test MDPs shared by the tests of dmirl.mdp."""

import numpy as np
import scipy.sparse as sp

import dmirl
from dmirl.mdp import grid_next_states, random_mdp


def dense_P(mdp):
    """The transitions as a dense (A, S, S) array."""
    return np.stack([P.toarray() for P in mdp.P])


def exact_optimal_values(mdp, R):
    """Independent reference: brute-force policy iteration with dense solves."""
    P = dense_P(mdp)
    S = mdp.n_states
    pol = np.zeros(S, dtype=int)
    for _ in range(1000):
        Ppi = P[pol, np.arange(S)]
        V = np.linalg.solve(np.eye(S) - mdp.gamma * Ppi, R)
        Q = R[None] + mdp.gamma * P @ V
        new = Q.argmax(axis=0)
        if np.all(Q[new, np.arange(S)] <= V + 1e-12):
            return V
        pol = np.where(Q.max(axis=0) > V + 1e-12, new, pol)
    raise AssertionError("reference policy iteration did not converge")


def slippery_grid(H, W, features, gamma, p_slip=0.5):
    """The intended move w.p. 1 - p_slip, else one of the 4 moves or staying, uniformly."""
    nxt = grid_next_states(H, W)
    S = H * W
    succ = np.vstack([nxt, np.arange(S)])  # (5, S)
    mats = []
    for a in range(4):
        cols = np.vstack([nxt[a][None], succ]).T.ravel()
        vals = np.tile([1 - p_slip] + [p_slip / 5] * 5, S)
        mats.append(sp.csr_matrix((vals, (np.repeat(np.arange(S), 6), cols)), shape=(S, S)))
    return dmirl.TabularMDP(mats, features, gamma)


def mdp_with_teleport_rows(S=80, seed=3, gamma=0.93):
    """A random stochastic MDP where two state-actions reach every state.

    Their rows are far longer than twice the mean row length, so the compiled
    path's padded layout puts most of their entries in its overflow part.
    """
    rng = np.random.default_rng(seed)
    base = random_mdp(S, 3, 2, gamma=gamma, branching=3, rng=seed)
    mats = [P.tolil() for P in base.P]
    for a, s in ((1, 5), (2, 40)):
        mats[a][s] = rng.dirichlet(np.ones(S))
    return dmirl.TabularMDP([sp.csr_matrix(m) for m in mats], base.features, gamma,
                            start=rng.dirichlet(np.ones(S)))


def relative_certificate(mdp, R, V, pol):
    """(greedy gap, policy-evaluation residual), dense, relative to max|R| / (1 - gamma)."""
    P = dense_P(mdp)
    S = mdp.n_states
    Q = R[None] + mdp.gamma * P @ V
    gap = np.max(Q.max(axis=0) - Q[pol, np.arange(S)])
    res = np.max(np.abs(R + mdp.gamma * P[pol, np.arange(S)] @ V - V))
    scale = np.abs(R).max() / (1 - mdp.gamma)
    return gap / scale, res / scale
