"""Constructors of common MDPs: the 4-connected grid and random MDPs."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .._typing import ArrayLike, FeaturesLike, RNGLike
from .._validation import check_rng
from .model import TabularMDP

__all__ = ["GRID_ACTIONS", "grid_mdp", "grid_next_states", "random_mdp"]

#: Action names of :func:`grid_mdp`, numbered clockwise, so that the action
#: 90 degrees clockwise of ``a`` is ``(a + 1) % 4``.
GRID_ACTIONS = ("up", "right", "down", "left")


def grid_next_states(height: int, width: int) -> np.ndarray:
    """Successors on a 4-connected grid: (4, S) int array, S = height * width.

    States are numbered row-major, ``s = row * width + col``; actions are
    :data:`GRID_ACTIONS` (0 up, 1 right, 2 down, 3 left); a move into the
    border leaves the state unchanged.

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> dmirl.grid_next_states(2, 3)     # actions up, right, down, left; walls stop a move
    array([[0, 1, 2, 0, 1, 2],
           [1, 2, 2, 4, 5, 5],
           [3, 4, 5, 3, 4, 5],
           [0, 0, 1, 3, 3, 4]])
    """
    for name, v in (("height", height), ("width", width)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"{name}: must be a positive integer, got {v!r}")
    rows, cols = np.divmod(np.arange(height * width), width)
    up = np.maximum(rows - 1, 0) * width + cols
    down = np.minimum(rows + 1, height - 1) * width + cols
    right = rows * width + np.minimum(cols + 1, width - 1)
    left = rows * width + np.maximum(cols - 1, 0)
    return np.stack([up, right, down, left]).astype(np.int64)


def grid_mdp(height: int, width: int, features: FeaturesLike, gamma: float,
             start: ArrayLike | None = None) -> TabularMDP:
    """A deterministic 4-connected grid MDP (the learner's terrain dynamics).

    Parameters
    ----------
    height, width : int
        Grid size in cells; S = height * width states, row-major.
    features : (S, k) array or sparse matrix
        Cell features in row-major order.
    gamma : float
    start : (S,) array, optional
        Start distribution (uniform by default).

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> Phi = np.random.default_rng(0).random((3 * 4, 2))
    >>> mdp = dmirl.grid_mdp(3, 4, Phi, gamma=0.95)    # state = row * 4 + col
    >>> mdp
    TabularMDP(n_states=12, n_actions=4, n_features=2, gamma=0.95, deterministic)
    """
    return TabularMDP(grid_next_states(height, width), features, gamma, start)


def random_mdp(n_states: int, n_actions: int, n_features: int, gamma: float = 0.9,
               deterministic: bool = False, branching: int = 3,
               rng: RNGLike = None) -> TabularMDP:
    """A random MDP with non-negative features, for tests, demos and benchmarks.

    Stochastic MDPs have ``branching`` successors per (s, a) with Dirichlet
    probabilities; features are uniform on [0, 1).

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> dmirl.random_mdp(5, 2, 3, rng=0)
    TabularMDP(n_states=5, n_actions=2, n_features=3, gamma=0.9, stochastic)
    """
    rng = check_rng(rng)
    S, A = int(n_states), int(n_actions)
    Phi = rng.random((S, int(n_features)))
    if deterministic:
        return TabularMDP(rng.integers(0, S, size=(A, S)), Phi, gamma)
    b = max(1, min(int(branching), S))
    mats = []
    for _ in range(A):
        cols = rng.integers(0, S, size=(S, b))  # duplicates are summed by csr
        probs = rng.dirichlet(np.ones(b), size=S)
        mats.append(sp.csr_matrix((probs.ravel(), (np.repeat(np.arange(S), b),
                                                   cols.ravel())), shape=(S, S)))
    return TabularMDP(mats, Phi, gamma)
