"""Policies aimed at what the scored trajectories cover least.

The trajectories a judge has scored cover some directions of feature space
well (``||M u||`` large for a unit direction u) and others hardly at all; a
reward is only identified along the covered ones. :func:`propose_policies` finds randomised policies whose feature
expectations reach out along the least-covered directions, through the
occupancy LP of :func:`dmirl.targeting.target_policy`; rolled out and scored,
they add the missing contrasts (docs/design.md, "Hardness": why the policies
are randomised). :func:`difference_basis` gives the directions
in which feature expectations can differ at all.

:func:`dmirl.active.candidate_pool` puts their rollouts in an active-selection
pool and the judge app's loop (``source=proposed``) adds them to a study; both
names are also exported by :mod:`dmirl.active`.
"""

from __future__ import annotations

import numbers
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from ._validation import as_feature_sums, check_positive_int, check_rng
from .mdp import TabularMDP, feature_expectations, solve

if TYPE_CHECKING:
    from ._typing import FeaturesLike, RNGLike

__all__ = ["difference_basis", "propose_policies"]




def difference_basis(Phi: FeaturesLike, tol: float = 1e-10) -> np.ndarray:
    """Orthonormal basis (k, d) of span{phi(s) - phi(s')}: where mu's can differ.

    Every occupancy measure has total mass 1 / (1 - gamma), so two policies'
    feature expectations differ by ``Phi^T z`` with ``sum z = 0``; directions
    outside this span (e.g. the all-ones direction of class-probability
    features, which sum to 1 in every state) are the same for every policy.
    """
    dense = Phi.toarray() if sp.issparse(Phi) else np.asarray(Phi)
    C = dense - dense.mean(axis=0)
    _, s, Vt = np.linalg.svd(C, full_matrices=False)
    keep = s > tol * max(1.0, s.max() if s.size else 0.0)
    basis: np.ndarray = Vt[keep].T
    return basis


def _null_directions(A: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """n random unit directions in the null space of A (r, k), k large.

    With more features than trajectories every null-space direction has
    coverage zero, so random ones are as good as any; computed with the
    small (r, r) Gram matrix, never a (k, k) one.
    """
    G = A @ A.T
    Z = rng.normal(size=(n, A.shape[1]))
    coef = np.linalg.lstsq(G, A @ Z.T, rcond=None)[0]  # (r, n)
    Z = Z - (A.T @ coef).T
    norms = np.linalg.norm(Z, axis=1, keepdims=True)
    if np.any(norms < 1e-12):
        raise ValueError("M: has full column rank; pass max_features >= k to rank "
                         "covered directions")
    unit: np.ndarray = Z / norms
    return unit


def _aim_basis(u: np.ndarray, dirs: np.ndarray, j: int, m: int) -> np.ndarray:
    """(k, m') orthonormal columns, m' <= m: u first, then the least-covered
    directions after row j of ``dirs`` (d, k), cycling, as far as they add rank."""
    d = dirs.shape[0]
    cand = np.vstack([u[None, :]] + [dirs[(j + i) % d][None, :]
                                     for i in range(1, min(m, d))])
    Q, R = np.linalg.qr(cand.T)
    keep = np.abs(np.diag(R)) > 1e-10 * max(1.0, float(np.abs(R[0, 0])))
    keep[0] = True
    Q = Q[:, keep]
    return Q if Q[:, 0] @ u > 0 else -Q


def propose_policies(mdp: TabularMDP, M: FeaturesLike, n: int, rng: RNGLike = None,
                     reach: float = 0.9, max_features: int = 2000,
                     lp_directions: int | None = 32) -> tuple[list[np.ndarray], np.ndarray]:
    """Randomised policies whose feature expectations cover what M covers least.

    The coverage of a unit direction u by the scored trajectories is
    ``||M u||``; the least-covered directions are the eigenvectors of
    ``B^T M^T M B`` with the smallest eigenvalues, where B spans the
    directions in which feature expectations can differ at all (the span of
    feature differences). For the j-th least-covered direction u (cycling
    when n exceeds their number, with a random sign and a random mix of the
    next one for variety), the achievable extent along ``+u`` and ``-u``
    from the centre ``c = mu(uniform random policy)`` is found by two MDP
    solves (reward ``+-Phi u``); the side that reaches further is chosen and
    the target is ``c + reach * extent * u``. The policy is the randomised
    one whose ``mu`` is L1-closest to that target, from the occupancy LP of
    :func:`dmirl.targeting.target_policy` -- typically a strict mixture, which
    is why randomisation matters here: aiming a *deterministic* policy at a
    point is NP-hard (the paper, Theorem 3). With more than ``lp_directions``
    features the LP matches the target only along u and the next least-covered
    directions (``lp_directions`` of them in all): the policy reaches out along
    u, stays at the centre along the other poorly covered directions and is
    free along the well-covered ones, and the LP has that many dense rows
    instead of k (on a 1,350-state grid with 1,350 features: seconds, not ten
    minutes, per policy).

    Parameters
    ----------
    mdp : TabularMDP
        The learner's MDP (its start distribution defines mu).
    M : (r, k) array
        Discounted feature sums of the trajectories scored so far.
    n : int
        Number of policies.
    rng : Generator, int or None
    reach : float in (0, 1]
        How far towards the boundary of the achievable set to aim.
    max_features : int
        Above this k (large feature pools, k > r) the directions are random
        unit vectors of the null space of M, all of which have coverage 0;
        the (k, k) eigenproblem and the feature-difference span are skipped.
    lp_directions : int or None
        Above this k the occupancy LP matches the target in this many
        directions only (see above); None: in all k coordinates, however many.

    Returns
    -------
    policies : list of n (S, A) ndarrays
        Stochastic policies; roll them out and have the results scored.
    directions : (n, k) ndarray
        The unit direction each policy aims at.
    """
    from .evaluation import random_policy
    from .targeting import target_policy

    A = as_feature_sums(M)
    k = A.shape[1]
    if mdp.n_features != k:
        raise ValueError(f"M: has {k} columns but the MDP has {mdp.n_features} features")
    n = check_positive_int(n, "n")
    if not (isinstance(reach, numbers.Real) and 0 < reach <= 1):
        raise ValueError(f"reach: must lie in (0, 1], got {reach!r}")
    rng = check_rng(rng)
    if lp_directions is not None:
        lp_directions = check_positive_int(lp_directions, "lp_directions")
    if k <= max_features:
        B = difference_basis(mdp.features)
        if B.shape[1] == 0:
            raise ValueError("mdp: every state has the same features; all policies have "
                             "the same feature expectations")
        MB = A @ B
        evals, evecs = np.linalg.eigh(MB.T @ MB)  # ascending: least covered first
        dirs = (B @ evecs).T  # (d, k), unit rows
    else:
        dirs = _null_directions(A, int(n), rng)
    Phi = mdp.features
    c = feature_expectations(mdp, random_policy(mdp))
    policies, chosen = [], []
    d = dirs.shape[0]
    for j in range(int(n)):
        u = dirs[j % d].copy()
        if j >= d:  # another pass: vary the aim inside the least-covered subspace
            u = u + rng.normal(scale=0.5) * dirs[(j + 1) % d]
            u /= np.linalg.norm(u)
        if rng.random() < 0.5:
            u = -u
        ext = []
        for sgn in (1.0, -1.0):
            _, pol = solve(mdp, sgn * np.asarray(Phi @ u).ravel())
            ext.append(sgn * (feature_expectations(mdp, pol) - c) @ u)
        if ext[1] > ext[0]:
            u, e = -u, ext[1]
        else:
            e = ext[0]
        target = c + reach * max(e, 0.0) * u
        basis = None
        if lp_directions is not None and k > lp_directions:
            basis = _aim_basis(u, dirs, j % d, lp_directions)
        policies.append(target_policy(mdp, target, closest=True, basis=basis))
        chosen.append(u)
    return policies, np.array(chosen)
