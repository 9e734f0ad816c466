"""Demonstrator dynamics of the transfer experiment (the paper, "Transfer Experiment", Fig. 2c).

On the left half of the terrain, demonstrations come from three demonstrators
whose dynamics differ from the learner's deterministic 4-connected grid:

1. :func:`stuck_in_trees_mdp` -- once in a tree cell, every action keeps it there forever;
2. :func:`escape_trees_mdp` -- in a tree cell each move succeeds with probability 0.5
   (otherwise it stays put), elsewhere moves are deterministic;
3. :func:`random_moves_mdp` -- in every cell, with probability 0.5 the move goes in a
   uniformly random one of the four directions instead of the chosen one.

Each follows a given policy with probability 0.75 and otherwise takes the action 90
degrees clockwise of it (:func:`noisy_policy`).

A **tree cell** is a majority-tree cell: more than half of its pixels are labelled
tree (:func:`tree_cells`). Actions follow :func:`dmirl.mdp.grid_next_states`:
0 up, 1 right, 2 down, 3 left (clockwise), and moves into the border stay put.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..mdp import TabularMDP, grid_next_states
from .labels import TREE

__all__ = [
    "tree_cells",
    "stuck_in_trees_mdp",
    "escape_trees_mdp",
    "random_moves_mdp",
    "noisy_policy",
    "transfer_demonstrators",
]


def tree_cells(terrain, threshold: float = 0.5) -> np.ndarray:
    """``(S,)`` bool: cells whose tree fraction exceeds ``threshold`` (majority-tree by default).

    ``terrain`` is a :class:`~dmirl.terrain.Terrain` with labels.
    """
    return terrain.cell_fractions()[:, TREE] > threshold


def _check_mask(trees, S):
    trees = np.asarray(trees)
    if trees.shape != (S,) or trees.dtype != bool:
        raise ValueError(f"trees: expected an (S,) = ({S},) bool mask, got shape {trees.shape}, dtype {trees.dtype}")
    return trees


def _move_matrix(next_state_a, S):
    return sp.csr_matrix((np.ones(S), (np.arange(S), next_state_a)), shape=(S, S))


def stuck_in_trees_mdp(height, width, trees, features, gamma, start=None) -> TabularMDP:
    """Demonstrator 1: absorbed forever by the first tree cell it enters.

    Parameters
    ----------
    height, width : int
        Grid size in cells, ``S = height * width`` row-major.
    trees : (S,) bool
        Tree cells (see :func:`tree_cells`).
    features : (S, k) array
    gamma : float
    start : (S,) array, optional

    Returns
    -------
    TabularMDP with deterministic ``next_state[a, s] = s`` for tree cells ``s``.
    """
    nxt = grid_next_states(height, width).copy()
    trees = _check_mask(trees, nxt.shape[1])
    nxt[:, trees] = np.flatnonzero(trees)[None, :]
    return TabularMDP(nxt, features, gamma, start)


def escape_trees_mdp(height, width, trees, features, gamma, p_escape: float = 0.5, start=None) -> TabularMDP:
    """Demonstrator 2: from a tree cell a move succeeds with probability ``p_escape``.

    With probability ``1 - p_escape`` it stays in the tree cell; outside tree cells
    moves are the grid's deterministic ones.

    Returns
    -------
    TabularMDP with sparse ``P[a]``: row ``s`` is ``e_{move(a, s)}`` off trees and
    ``p_escape e_{move(a, s)} + (1 - p_escape) e_s`` on trees.
    """
    if not 0.0 <= p_escape <= 1.0:
        raise ValueError(f"p_escape: must be a probability, got {p_escape}")
    nxt = grid_next_states(height, width)
    S = nxt.shape[1]
    trees = _check_mask(trees, S)
    stay = sp.diags(np.where(trees, 1.0 - p_escape, 0.0)).tocsr()
    go = sp.diags(np.where(trees, p_escape, 1.0)).tocsr()
    P = [(go @ _move_matrix(nxt[a], S) + stay).tocsr() for a in range(nxt.shape[0])]
    return TabularMDP(P, features, gamma, start)


def random_moves_mdp(height, width, features, gamma, p_random: float = 0.5, start=None) -> TabularMDP:
    """Demonstrator 3: with probability ``p_random`` a step goes in a random direction.

    The random direction is uniform over the four moves (so it may coincide with the
    chosen one): ``P[a] = (1 - p_random) M_a + p_random / 4 sum_b M_b``.
    """
    if not 0.0 <= p_random <= 1.0:
        raise ValueError(f"p_random: must be a probability, got {p_random}")
    nxt = grid_next_states(height, width)
    A, S = nxt.shape
    M = [_move_matrix(nxt[a], S) for a in range(A)]
    mean = sum(M) / A
    P = [((1.0 - p_random) * M[a] + p_random * mean).tocsr() for a in range(A)]
    return TabularMDP(P, features, gamma, start)


def noisy_policy(policy, n_actions: int = 4, p_follow: float = 0.75) -> np.ndarray:
    """A stochastic policy that follows ``policy`` w.p. ``p_follow``, else turns 90 degrees clockwise.

    Parameters
    ----------
    policy : (S,) int
        Deterministic policy (actions numbered clockwise, so the clockwise
        neighbour of ``a`` is ``(a + 1) % 4``).
    p_follow : float

    Returns
    -------
    pi : (S, A) float ndarray, rows sum to 1.
    """
    policy = np.asarray(policy)
    if policy.ndim != 1 or not np.issubdtype(policy.dtype, np.integer):
        raise ValueError(f"policy: expected an (S,) int array, got shape {policy.shape}, dtype {policy.dtype}")
    if policy.size and (policy.min() < 0 or policy.max() >= n_actions):
        raise ValueError(f"policy: actions must lie in [0, {n_actions})")
    if not 0.0 <= p_follow <= 1.0:
        raise ValueError(f"p_follow: must be a probability, got {p_follow}")
    S = len(policy)
    pi = np.zeros((S, n_actions))
    pi[np.arange(S), policy] += p_follow
    pi[np.arange(S), (policy + 1) % n_actions] += 1.0 - p_follow
    return pi


def transfer_demonstrators(terrain, features=None, gamma=None):
    """The three demonstrator MDPs of the paper's transfer experiment over a terrain's grid.

    Parameters
    ----------
    terrain : Terrain (with labels)
    features : (S, k) array, optional
        Phi of the MDPs (default the terrain's small pool).
    gamma : float, optional
        Default the terrain's.

    Returns
    -------
    [stuck, escape, random_moves] : list of 3 TabularMDP
    """
    phi = terrain.features("small") if features is None else features
    g = terrain.gamma if gamma is None else gamma
    trees = tree_cells(terrain)
    h, w = terrain.height, terrain.width
    return [
        stuck_in_trees_mdp(h, w, trees, phi, g),
        escape_trees_mdp(h, w, trees, phi, g),
        random_moves_mdp(h, w, phi, g),
    ]
