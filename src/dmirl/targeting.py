"""Policy targeting: a policy whose feature expectation is a chosen point.

The LP and MILP of docs/design.md, "Hardness".

The achievable feature expectations ``mu(pi) = sum_{s, a} x(s, a) phi(s)`` of
*randomised* policies are the image of the polytope of discounted occupancy
measures ``x(s, a) >= 0`` (the flow constraints below), so aiming a
randomised policy at a target is a linear program; aiming a *deterministic*
stationary one is strongly NP-hard (the reduction of
:func:`dmirl.hardness.cnf_to_mdp`) and is solved here exactly as a MILP.
:mod:`dmirl.hardness` uses it to check the reduction, query design to aim
the trajectories it asks the judge about.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.optimize import LinearConstraint, linprog, milp

from ._validation import as_float_array
from .mdp import TabularMDP, feature_expectations, stacked_transitions

__all__ = ["target_policy"]


def _distinct_actions(mdp: TabularMDP) -> np.ndarray:
    """(A, S) bool: action a is the first of its class of identical transition rows.

    Actions whose rows ``P[a][s, :]`` coincide are interchangeable (features
    are per state), so the programs below only carry one of them.
    """
    A, S = mdp.n_actions, mdp.n_states
    keep = np.ones((A, S), dtype=bool)
    if mdp.is_deterministic:
        nxt = mdp.next_state
        for a in range(1, A):
            keep[a] = ~np.any(nxt[:a] == nxt[a][None, :], axis=0)
        return keep
    P = mdp.P
    for a in range(1, A):
        for b in range(a):
            same = np.asarray(abs(P[a] - P[b]).sum(axis=1)).ravel() <= 1e-15
            keep[a] &= ~same
    return keep


def _occupancy_program(mdp: TabularMDP):
    """Columns (state, action) of the occupancy programs and their matrices.

    Returns ``cols_s, cols_a`` (ncols,), the flow matrix ``F`` (S, ncols)
    with ``F x = D`` expressing ``x(s') = D(s') + gamma sum P(s'|s,a) x(s,a)``
    summed over actions, and ``G`` (k, ncols) with ``G x = mu``.
    """
    keep = _distinct_actions(mdp)
    cols_a, cols_s = np.nonzero(keep)
    order = np.lexsort((cols_a, cols_s))
    cols_s, cols_a = cols_s[order], cols_a[order]
    S, n = mdp.n_states, cols_s.size
    E = sp.csr_matrix((np.ones(n), (cols_s, np.arange(n))), shape=(S, n))
    Pst = stacked_transitions(mdp)  # (A * S, S)
    rows = Pst[cols_a * S + cols_s]  # (ncols, S): P(. | s, a) per column
    F = sp.csr_matrix(E - mdp.gamma * rows.T)
    Phi = mdp.features
    G = (Phi.T @ E) if not sp.issparse(Phi) else (Phi.T @ E).toarray()
    return cols_s, cols_a, F, np.asarray(G)


def _policy_from_occupancy(mdp, cols_s, cols_a, x):
    S, A = mdp.n_states, mdp.n_actions
    pol = np.zeros((S, A))
    np.add.at(pol, (cols_s, cols_a), np.maximum(x, 0.0))
    tot = pol.sum(axis=1)
    empty = tot <= 1e-14
    pol[~empty] /= tot[~empty, None]
    pol[empty] = 0.0
    pol[empty, 0] = 1.0  # unreached states: any action will do
    return pol


def _max_occupancy(mdp: TabularMDP, sweeps: int = 12) -> np.ndarray:
    """Upper bounds on the discounted occupancy any policy gives each state (big-M).

    Value iteration for the (S, S) batch of indicator rewards, started from
    the trivial bound ``1 / (1 - gamma)``: the Bellman operator is monotone and
    maps that constant to something smaller, so every sweep is again a valid
    upper bound; no convergence is needed (exact after a few sweeps on
    layered MDPs such as the reduction).
    """
    S, g = mdp.n_states, mdp.gamma
    top = 1.0 / (1.0 - g)
    if S > 2000:
        return np.full(S, top)
    V = np.full((S, S), top)  # V[s, t]: max occupancy of t starting from s
    eye = np.eye(S)
    for _ in range(sweeps):
        V = eye + g * np.maximum.reduce([P @ V for P in mdp.P])
    return np.minimum(mdp.start @ V, top) * (1 + 1e-9) + 1e-12


def target_policy(mdp: TabularMDP, target, deterministic: bool = False,
                  atol: float = 1e-7, closest: bool = False,
                  time_limit: float | None = None, basis=None):
    """A policy whose feature expectation equals ``target`` (docs/design.md, "Hardness").

    Randomised (``deterministic=False``): the linear program over discounted
    occupancy measures ``x(s, a) >= 0``::

        minimise  ||G x - target||_1
        s.t.      sum_a x(s', a) - gamma sum_{s, a} P(s' | s, a) x(s, a) = D(s')

    with ``G x = sum_{s, a} x(s, a) phi(s) = mu``; the policy is
    ``pi(a | s) = x(s, a) / sum_a' x(s, a')``. Polynomial (HiGHS).

    Deterministic (``deterministic=True``): the same flow constraints plus
    binaries ``y(s, a)`` with ``sum_a y(s, a) = 1`` and ``x(s, a) <= U_s
    y(s, a)`` (``U_s`` the largest occupancy of s under any policy), and
    ``|G x - target| <= atol / 10`` componentwise; solved exactly by HiGHS
    branch and bound, which either finds a policy or proves that none
    exists. Binaries exist only where actions differ, so the search is over
    the real choices. NP-hard in general (the reduction of
    :func:`cnf_to_mdp`).

    Every returned policy is re-evaluated with :func:`feature_expectations`.

    Parameters
    ----------
    mdp : TabularMDP
    target : (k,) array
        Desired ``mu(pi) = D^T (I - gamma P_pi)^{-1} Phi``.
    deterministic : bool
        Search deterministic stationary policies instead of randomised ones.
    atol : float
        Accept a policy when ``max |mu(pi) - target| <= atol``.
    closest : bool
        When no policy reaches the target, return the policy whose ``mu`` is
        closest to it in L1 (instead of None).
    time_limit : float, optional
        Seconds allowed to the MILP; hitting it raises ``TimeoutError``.
    basis : (k, m) array, optional
        Match ``mu`` to the target only in these coordinates: the programs use
        ``basis^T G x = basis^T target`` (m rows instead of k) and ``atol`` is
        measured on ``basis^T (mu(pi) - target)``. With many features the k dense
        rows of G make the LP slow (1,350 features on a 1,350-state grid: minutes
        per policy); a few chosen directions keep it small.

    Returns
    -------
    policy : (S,) int ndarray, (S, A) ndarray, or None
        ``(S,)`` actions when deterministic, ``(S, A)`` probabilities
        otherwise; None when no policy of that kind has ``mu`` within
        ``atol`` of the target (and ``closest`` is False).
    """
    tgt = as_float_array(target, "target", shape=(mdp.n_features,))
    if not (np.isfinite(atol) and atol > 0):
        raise ValueError(f"atol: must be a positive number, got {atol!r}")
    cols_s, cols_a, F, G = _occupancy_program(mdp)
    Q = None
    if basis is not None:
        Q = as_float_array(basis, "basis", ndim=2)
        if Q.shape[0] != mdp.n_features or Q.shape[1] == 0:
            raise ValueError(f"basis: expected shape ({mdp.n_features}, m) with m >= 1, "
                             f"got {Q.shape}")
        G, tgt_full, tgt = Q.T @ G, tgt, Q.T @ tgt
    else:
        tgt_full = tgt

    def miss(pol) -> float:  # max |mu(pi) - target| in the matched coordinates
        d = feature_expectations(mdp, pol) - tgt_full
        return float(np.abs(d if Q is None else Q.T @ d).max())

    S, k, n = mdp.n_states, tgt.size, cols_s.size
    D = np.asarray(mdp.start, dtype=np.float64)
    if not deterministic:
        # variables [x (n), s_plus (k), s_minus (k)]
        c = np.concatenate([np.zeros(n), np.ones(2 * k)])
        A_eq = sp.vstack([sp.hstack([F, sp.csr_matrix((S, 2 * k))]),
                          sp.hstack([sp.csr_matrix(G), -sp.identity(k), sp.identity(k)])],
                         format="csr")
        b_eq = np.concatenate([D, tgt])
        res = linprog(c, A_eq=A_eq, b_eq=b_eq, bounds=(0, None), method="highs")
        if res.status != 0:
            raise RuntimeError(f"target_policy: the occupancy LP failed ({res.message})")
        pol = _policy_from_occupancy(mdp, cols_s, cols_a, res.x[:n])
        return pol if (closest or miss(pol) <= atol) else None

    # deterministic: binaries for states with more than one distinct action
    n_choice = np.bincount(cols_s, minlength=S)
    has_bin = n_choice[cols_s] > 1
    bin_cols = np.flatnonzero(has_bin)
    nb = bin_cols.size
    U = _max_occupancy(mdp)
    # variables [x (n), y (nb), s_plus (k), s_minus (k)]
    nv = n + nb + 2 * k
    blocks, lbs, ubs = [], [], []
    blocks.append(sp.hstack([F, sp.csr_matrix((S, nv - n))]))
    lbs.append(D)
    ubs.append(D)
    band = 0.0 if closest else atol / 10
    blocks.append(sp.hstack([sp.csr_matrix(G), sp.csr_matrix((k, nb)),
                             -sp.identity(k), sp.identity(k)]))
    lbs.append(tgt)
    ubs.append(tgt)
    if nb:
        bin_states = np.unique(cols_s[bin_cols])
        row_of = np.searchsorted(bin_states, cols_s[bin_cols])
        one = sp.csr_matrix((np.ones(nb), (row_of, n + np.arange(nb))),
                            shape=(bin_states.size, nv))
        blocks.append(one)
        lbs.append(np.ones(bin_states.size))
        ubs.append(np.ones(bin_states.size))
        link = sp.csr_matrix((np.concatenate([np.ones(nb), -U[cols_s[bin_cols]]]),
                              (np.concatenate([np.arange(nb)] * 2),
                               np.concatenate([bin_cols, n + np.arange(nb)]))),
                             shape=(nb, nv))
        blocks.append(link)
        lbs.append(np.full(nb, -np.inf))
        ubs.append(np.zeros(nb))
    A = sp.vstack(blocks, format="csr")
    cost = np.zeros(nv)
    if closest:
        cost[n + nb:] = 1.0
    upper = np.concatenate([np.full(n, np.inf), np.ones(nb),
                            np.full(2 * k, np.inf if closest else band / 2)])
    integrality = np.concatenate([np.zeros(n), np.ones(nb), np.zeros(2 * k)])
    options: dict[str, bool | float] = {"disp": False}
    if time_limit is not None:
        options["time_limit"] = float(time_limit)
    res = milp(cost, integrality=integrality,
               bounds=(np.zeros(nv), upper),
               constraints=LinearConstraint(A, np.concatenate(lbs), np.concatenate(ubs)),
               options=options)
    if res.status == 2:
        return None
    if res.status == 1 or (res.status != 0 and res.x is None):
        raise TimeoutError(f"target_policy: the MILP stopped before a proof "
                           f"({res.message})")
    if res.status != 0:
        raise RuntimeError(f"target_policy: the MILP failed ({res.message})")
    pol = np.zeros(S, dtype=np.int64)
    pol[cols_s] = cols_a  # states with one distinct action: that action
    if nb:
        y = res.x[n:n + nb]
        best = np.full(S, -1.0)
        for col, val in zip(bin_cols, y):  # argmax of y per state
            s = cols_s[col]
            if val > best[s]:
                best[s] = val
                pol[s] = cols_a[col]
    err = miss(pol)
    if err <= atol or closest:
        return pol
    raise RuntimeError(
        f"target_policy: the MILP found a policy within its tolerances, but its exact "
        f"feature expectation is {err:.3g} from the target (> atol = {atol:g}); "
        "rescale the features or loosen atol")
