"""The benchmark's tasks: seven tabular MDPs with a known true reward.

Every builder takes a ``numpy`` Generator and the discount and returns a
:class:`BenchTask`: the learner's MDP (its features ``Phi (S, k)`` are what
every method fits), the true reward ``R (S,)`` the raters score with, and the
walk length. The true reward need not be linear in ``Phi``: on the objectworld
and the terrains it is not, and every linear method is mis-specified there.

* ``chain``: IDRL's chain shape (Lindner et al., NeurIPS 2021): a 1 x 12
  corridor, the reward growing towards the far end, 4 Gaussian-bump features.
* ``junction``: IDRL's junction shape: a corridor of 6 states ending in a fork
  into two branches of 5; one branch pays a steady small reward, the other a
  cost along the way and a large reward at its end. Features: 4 bumps on the
  depth, a branch indicator and its product with the depth.
* ``objectworld``: Levine et al. (NIPS 2011), 10 x 10: 10 objects of two
  colours; features ``1[distance to nearest object of colour c <= d]`` for
  ``d = 1..5`` (10 binary features); reward +1 within 3 of colour 0 and 2 of
  colour 1, -1 within 3 of colour 0 only, 0 elsewhere (not linear in the
  features).
* ``frozenlake``: Gymnasium's FrozenLake 8 x 8 (slippery) through
  :func:`dmirl.integrations.gym.mdp_from_gymnasium`, walks started uniformly;
  features: hole, goal, row, column (0 on the end state); reward ``-1`` on a
  hole, ``+1`` on the goal, a random slope in row and column (sd 0.5).
* ``road-small``, ``road-expanded``: the paper's terrain yell-road
  (:mod:`dmirl.terrain`) with its true cell rewards, learned on the small pool
  (5 features) or the expanded pool (63,056 features, read from the disk cache
  ``DMIRL_CACHE_DIR``; 50 held-out walks instead of 100 to keep it affordable,
  and fitted in the coordinates of the span of the states' feature vectors,
  :func:`span_basis`, 1,350 columns instead of 63,056).
* ``meadow``: the held-out terrain yell-meadow, small pool: a terrain built
  from an image and labels as ``dmirl terrain build`` does, on which no setting
  of dmirl was tuned.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ....mdp import TabularMDP

__all__ = ["BenchTask", "TASKS", "make_task", "span_basis"]

TASKS = ("chain", "junction", "objectworld", "frozenlake", "road-small", "road-expanded",
         "meadow")


@dataclass(frozen=True)
class BenchTask:
    """One task: ``mdp`` (features ``Phi (S, k)``), true reward ``R (S,)``, walk length."""

    name: str
    mdp: TabularMDP
    Phi: np.ndarray
    R: np.ndarray
    length: int
    n_held_out: int = 100


def _bumps(x, n, width):
    centres = np.linspace(0, 1, n)
    return np.exp(-((x[:, None] - centres[None, :]) ** 2) / (2 * width ** 2))


def _chain(rng, gamma):
    import dmirl

    n = 12
    Phi = _bumps(np.arange(n) / (n - 1), 4, 0.15)
    w = np.array([0.0, 0.1, 0.3, 1.0]) + 0.05 * rng.normal(size=4)
    return BenchTask("chain", dmirl.grid_mdp(1, n, Phi, gamma), Phi, Phi @ w, 15)


def _junction(rng, gamma):
    import dmirl

    trunk, branch = 6, 5
    S = trunk + 2 * branch
    # states 0..trunk-1: the corridor (trunk-1 is the fork); then branch A, then branch B
    depth = np.zeros(S)
    upper = np.zeros(S)
    depth[:trunk] = np.arange(trunk)
    for b in range(2):
        idx = trunk + b * branch + np.arange(branch)
        depth[idx] = trunk + np.arange(branch)
        upper[idx] = 1.0 - b
    x = depth / depth.max()
    Phi = np.column_stack([_bumps(x, 4, 0.15), upper, upper * x])
    # actions: 0 back, 1 forward (branch A at the fork), 2 forward (branch B at the fork)
    nxt = np.tile(np.arange(S), (3, 1))
    for s in range(S):
        if s < trunk:
            nxt[0, s] = max(s - 1, 0)
            nxt[1, s] = s + 1 if s < trunk - 1 else trunk
            nxt[2, s] = s + 1 if s < trunk - 1 else trunk + branch
        else:
            b, i = divmod(s - trunk, branch)
            first = trunk + b * branch
            nxt[0, s] = trunk - 1 if i == 0 else s - 1
            nxt[1, s] = nxt[2, s] = min(s + 1, first + branch - 1)
    R = np.zeros(S)
    R[:trunk] = 0.05 * np.arange(trunk) / trunk
    R[trunk:trunk + branch] = 0.3 + 0.05 * rng.normal(size=branch)
    R[trunk + branch:] = -0.2 + 0.05 * rng.normal(size=branch)
    R[-1] = 2.0 + 0.2 * rng.normal()
    # the true reward, projected on the features (the task is realisable)
    w = np.linalg.lstsq(Phi, R, rcond=None)[0]
    mdp = dmirl.TabularMDP(nxt, Phi, gamma, start=np.arange(trunk))
    return BenchTask("junction", mdp, Phi, Phi @ w, 15)


def _objectworld(rng, gamma):
    import dmirl

    n, n_obj = 10, 10
    cells = rng.choice(n * n, size=n_obj, replace=False)
    colour = np.arange(n_obj) % 2
    yy, xx = np.divmod(np.arange(n * n), n)
    oy, ox = np.divmod(cells, n)
    dist = np.maximum(np.abs(yy[:, None] - oy[None, :]), np.abs(xx[:, None] - ox[None, :]))
    near = np.column_stack([dist[:, colour == c].min(axis=1) for c in (0, 1)])
    Phi = np.column_stack([(near[:, c] <= d).astype(float) for c in (0, 1)
                           for d in range(1, 6)])
    R = np.where(near[:, 0] <= 3, np.where(near[:, 1] <= 2, 1.0, -1.0), 0.0)
    return BenchTask("objectworld", dmirl.grid_mdp(n, n, Phi, gamma), Phi, R, 20)


def _frozenlake(rng, gamma):
    import gymnasium as gym

    from ....integrations.gym import mdp_from_gymnasium

    env = gym.make("FrozenLake-v1", map_name="8x8", is_slippery=True)
    desc = np.asarray(env.unwrapped.desc).astype(str).ravel()  # type: ignore[attr-defined]
    nS = desc.size
    row, col = np.divmod(np.arange(nS), 8)
    Phi = np.column_stack([desc == "H", desc == "G", row / 7, col / 7]).astype(float)
    frozen = np.flatnonzero(np.isin(desc, ("F", "S")))
    start = np.zeros(nS)
    start[frozen] = 1.0 / frozen.size
    mdp = mdp_from_gymnasium(env, features=Phi, gamma=gamma, start=start)
    env.close()
    w = np.r_[-1.0, 1.0, 0.5 * rng.normal(size=2)]
    Phi = np.asarray(mdp.features if not hasattr(mdp.features, "toarray")
                     else mdp.features.toarray())
    return BenchTask("frozenlake", mdp, Phi, Phi @ w, 20)


def _terrain(name, pool, gamma):
    from .... import terrain

    t = terrain.load(name, gamma=gamma)
    if pool == "small":
        return t.mdp, np.asarray(t.features("small")), np.asarray(t.cell_reward, float)
    Phi = span_basis(t.features("expanded", cache_dir=os.environ.get("DMIRL_CACHE_DIR")))
    return t.mdp.with_features(Phi), Phi, np.asarray(t.cell_reward, float)


def span_basis(Phi) -> np.ndarray:
    """``(S, m)`` coordinates of the rows of ``Phi (S, D)`` in an orthonormal basis of their span.

    ``Phi = B V^T`` with ``V`` orthonormal, from the eigendecomposition of the
    Gram matrix ``Phi Phi^T = U diag(lam) U^T``: ``B = U sqrt(lam)`` (the
    directions with ``lam`` above ``1e-10 max(lam)``). Dot products and
    distances between states are kept, so every method whose penalty or
    kernel depends on them only (L2 penalties, the isotropic priors, the RBF
    kernel) learns the same reward on ``B`` as on ``Phi``, at the cost of
    ``m <= S`` features instead of ``D``. (Per-feature scaling, as RatingRL's
    and RankingLoss's ``feature_scale="max"``, is not rotation invariant: on
    ``B`` these fit a different but equally linear reward.)
    """
    A = np.asarray(Phi, dtype=np.float64)
    lam, U = np.linalg.eigh(A @ A.T)
    keep = lam > 1e-10 * lam.max()
    return U[:, keep] * np.sqrt(lam[keep])


_TERRAIN_CACHE: dict = {}


def make_task(name: str, rng, gamma: float) -> BenchTask:
    """The task ``name`` (one of :data:`TASKS`); ``rng`` draws its random parts."""
    if name == "chain":
        return _chain(rng, gamma)
    if name == "junction":
        return _junction(rng, gamma)
    if name == "objectworld":
        return _objectworld(rng, gamma)
    if name == "frozenlake":
        return _frozenlake(rng, gamma)
    spec = {"road-small": ("yell-road", "small", 100), "road-expanded":
            ("yell-road", "expanded", 50), "meadow": ("yell-meadow", "small", 100)}
    if name not in spec:
        raise ValueError(f"task: unknown {name!r} (one of {', '.join(TASKS)})")
    terrain_name, pool, held = spec[name]
    key = (terrain_name, pool, gamma)
    if key not in _TERRAIN_CACHE:  # the terrains are fixed: one load per process
        _TERRAIN_CACHE.clear() if pool == "expanded" else None
        _TERRAIN_CACHE[key] = _terrain(terrain_name, pool, gamma)
    mdp, Phi, R = _TERRAIN_CACHE[key]
    return BenchTask(name, mdp, Phi, R, 30, held)
