"""Finite MDPs with state features: the tabular core of dmirl.

Conventions (documented once, used everywhere)
-----------------------------------------------
* States are ``0 .. S-1``, actions ``0 .. A-1``.
* Transitions are either

  - deterministic: an int array ``next_state`` of shape ``(A, S)``, where
    ``next_state[a, s]`` is the successor of ``s`` under ``a`` (fast path), or
  - stochastic: a sequence of ``A`` row-stochastic ``(S, S)`` matrices
    ``P[a]`` (scipy.sparse or dense), ``P[a][s, s'] = Pr(s' | s, a)``, as in
    the usual MDP toolboxes.

* Rewards are state rewards ``R(s)`` received in the state occupied at time
  ``t`` (the first state counts, undiscounted), so the value of a policy is
  ``V = sum_t gamma^t P_pi^t R`` and ``V = R + gamma P_pi V`` (SPEC §1).
* A deterministic policy is an int array ``(S,)`` of actions; a stochastic
  policy is an ``(S, A)`` array whose rows are distributions over actions.
* Feature expectations ``mu(pi) = D^T (I - gamma P_pi)^{-1} Phi`` (SPEC §3),
  with ``D`` the start distribution (uniform unless given).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from . import _fast
from ._validation import (
    as_features,
    as_float_array,
    as_int_array,
    check_gamma,
    check_rng,
    describe_indices,
)

__all__ = [
    "GRID_ACTIONS",
    "TabularMDP",
    "feature_expectations",
    "grid_mdp",
    "grid_next_states",
    "policy_values",
    "random_mdp",
    "solve",
]

#: Action names of :func:`grid_mdp`, numbered clockwise, so that the action
#: 90 degrees clockwise of ``a`` is ``(a + 1) % 4``.
GRID_ACTIONS = ("up", "right", "down", "left")

_STOCHASTIC_ATOL = 1e-9


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr = np.array(arr, copy=True)
    arr.setflags(write=False)
    return arr


class TabularMDP:
    """A finite MDP ``(S, A, T, D, gamma)`` with a state feature map ``Phi``.

    Parameters
    ----------
    transitions : (A, S) int array, or sequence of A (S, S) matrices
        Deterministic successors ``next_state[a, s]``, or row-stochastic
        transition matrices ``P[a]`` (scipy.sparse or dense).
    features : (S, k) array or scipy.sparse matrix
        ``phi(s)`` for every state (SPEC §1).
    gamma : float in [0, 1)
        Discount factor.
    start : (S,) array, optional
        Start distribution ``D``; uniform over all states by default (SPEC §3).

    Attributes
    ----------
    n_states, n_actions, n_features : int
    next_state : (A, S) int ndarray or None
        Deterministic successors (None for stochastic MDPs).
    P : list of A (S, S) csr_matrix
        Transition matrices (built on first use for deterministic MDPs).
    is_deterministic : bool

    The object is immutable: arrays are stored as read-only copies, and
    ``with_features`` / ``with_start`` / ``with_gamma`` return new MDPs.
    """

    def __init__(self, transitions, features, gamma, start=None):
        self._next_state = None
        self._P = None
        if isinstance(transitions, np.ndarray) and transitions.ndim == 2 and not (
            np.issubdtype(transitions.dtype, np.floating)
        ):
            nxt = as_int_array(transitions, "transitions", ndim=2)
            n_actions, n_states = nxt.shape
            if n_actions == 0 or n_states == 0:
                raise ValueError(f"transitions: expected shape (A, S) with A, S >= 1, "
                                 f"got {nxt.shape}")
            if nxt.min() < 0 or nxt.max() >= n_states:
                bad = (nxt < 0) | (nxt >= n_states)
                raise ValueError(
                    f"transitions: next states must lie in [0, {n_states}), "
                    f"{int(bad.sum())} do not ({describe_indices(bad)}, as (action, state))"
                )
            self._next_state = _readonly(nxt)
        else:
            if isinstance(transitions, np.ndarray) and transitions.ndim == 3:
                transitions = list(transitions)
            if sp.issparse(transitions) or not isinstance(transitions, Sequence):
                raise TypeError(
                    "transitions: expected an (A, S) int array of next states or a "
                    f"sequence of A (S, S) matrices, got {type(transitions).__name__}"
                )
            if len(transitions) == 0:
                raise ValueError("transitions: at least one action is required")
            mats = []
            for a, Pa in enumerate(transitions):
                name = f"transitions[{a}]"
                if sp.issparse(Pa):
                    m = sp.csr_matrix(Pa, dtype=np.float64)
                    m.sum_duplicates()
                    vals = m.data
                else:
                    dense = as_float_array(Pa, name, ndim=2)
                    m = sp.csr_matrix(dense)
                    vals = dense
                if m.shape[0] != m.shape[1]:
                    raise ValueError(f"{name}: must be square (S, S), got {m.shape}")
                if mats and m.shape != mats[0].shape:
                    raise ValueError(f"{name}: shape {m.shape} differs from "
                                     f"transitions[0] {mats[0].shape}")
                if not np.all(np.isfinite(vals)):
                    raise ValueError(f"{name}: contains non-finite probabilities")
                if np.any(vals < 0):
                    raise ValueError(f"{name}: contains negative probabilities")
                rows = np.asarray(m.sum(axis=1)).ravel()
                bad = np.abs(rows - 1.0) > _STOCHASTIC_ATOL
                if bad.any():
                    raise ValueError(
                        f"{name}: rows must sum to 1, {int(bad.sum())} do not "
                        f"({describe_indices(bad)})"
                    )
                m.eliminate_zeros()
                mats.append(m)
            n_actions, n_states = len(mats), mats[0].shape[0]
            self._P = tuple(mats)
        self.n_states = int(n_states)
        self.n_actions = int(n_actions)
        self.gamma = check_gamma(gamma)
        feats = as_features(features, "features", n_states=self.n_states)
        if isinstance(feats, np.ndarray):
            feats = _readonly(feats)
        self.features = feats
        self.n_features = int(feats.shape[1])
        if start is None:
            d = np.full(self.n_states, 1.0 / self.n_states)
        else:
            d = as_float_array(start, "start", shape=(self.n_states,))
            if np.any(d < 0):
                raise ValueError(f"start: probabilities must be non-negative "
                                 f"({describe_indices(d < 0)})")
            if abs(d.sum() - 1.0) > 1e-9:
                raise ValueError(f"start: must sum to 1, sums to {d.sum():.12g}")
        self.start = _readonly(d)

    # -- views -------------------------------------------------------------
    @property
    def is_deterministic(self) -> bool:
        return self._next_state is not None

    @property
    def next_state(self):
        """(A, S) int ndarray of deterministic successors, or None."""
        return self._next_state

    @property
    def P(self) -> tuple:
        """Transition matrices ``P[a]``: tuple of A csr ``(S, S)`` matrices."""
        if self._P is None:
            S = self.n_states
            rows = np.arange(S)
            self._P = tuple(
                sp.csr_matrix((np.ones(S), (rows, self._next_state[a])), shape=(S, S))
                for a in range(self.n_actions)
            )
        return self._P

    def _stacked_P(self) -> sp.csr_matrix:
        """(A * S, S) vertical stack of the transition matrices (cached)."""
        if getattr(self, "_Pstack", None) is None:
            self._Pstack = sp.vstack(self.P, format="csr")
        return self._Pstack

    def with_features(self, features) -> TabularMDP:
        """A new MDP with the same dynamics and another feature map (S, k')."""
        return TabularMDP(self._transitions(), features, self.gamma, self.start)

    def with_start(self, start) -> TabularMDP:
        """A new MDP with another start distribution (S,)."""
        return TabularMDP(self._transitions(), self.features, self.gamma, start)

    def with_gamma(self, gamma) -> TabularMDP:
        """A new MDP with another discount factor."""
        return TabularMDP(self._transitions(), self.features, gamma, self.start)

    def _transitions(self):
        return self._next_state if self.is_deterministic else list(self._P)

    def transition_matrix(self, policy) -> sp.csr_matrix:
        """The state-to-state matrix ``P_pi`` (S, S) of a policy.

        Parameters
        ----------
        policy : (S,) int array or (S, A) array
            Deterministic or stochastic policy.
        """
        kind, pol = _as_policy(self, policy)
        S = self.n_states
        if kind == "det":
            if self.is_deterministic:
                cols = self._next_state[pol, np.arange(S)]
                return sp.csr_matrix((np.ones(S), (np.arange(S), cols)), shape=(S, S))
            out = sp.csr_matrix((S, S))
            for a in range(self.n_actions):
                out = out + sp.diags((pol == a).astype(float)) @ self.P[a]
            return sp.csr_matrix(out)
        out = sp.csr_matrix((S, S))
        for a in range(self.n_actions):
            out = out + sp.diags(pol[:, a]) @ self.P[a]
        out = sp.csr_matrix(out)
        out.eliminate_zeros()
        return out

    def __repr__(self) -> str:
        kind = "deterministic" if self.is_deterministic else "stochastic"
        return (f"TabularMDP(n_states={self.n_states}, n_actions={self.n_actions}, "
                f"n_features={self.n_features}, gamma={self.gamma}, {kind})")

    @classmethod
    def from_gymnasium(cls, env, features=None, **kwargs) -> TabularMDP:
        """A toy-text Gymnasium env's model; see :func:`dmirl.integrations.gym.mdp_from_gymnasium`."""
        from .integrations.gym import mdp_from_gymnasium  # optional extra, imported lazily
        return mdp_from_gymnasium(env, features, **kwargs)


# ---------------------------------------------------------------------------
# policies


def _as_policy(mdp: TabularMDP, policy, name: str = "policy"):
    """Classify and validate a policy: ``("det", (S,) int)`` or ``("stoch", (S, A))``."""
    arr = np.asarray(policy)
    S, A = mdp.n_states, mdp.n_actions
    if arr.ndim == 1:
        pol = as_int_array(arr, name, shape=(S,), low=0, high=A)
        return "det", pol
    if arr.ndim == 2:
        pol = as_float_array(arr, name, shape=(S, A))
        if np.any(pol < 0):
            raise ValueError(f"{name}: probabilities must be non-negative "
                             f"({describe_indices(pol < 0)})")
        bad = np.abs(pol.sum(axis=1) - 1.0) > 1e-9
        if bad.any():
            raise ValueError(f"{name}: rows of a stochastic (S, A) policy must sum to 1, "
                             f"{int(bad.sum())} do not ({describe_indices(bad)})")
        return "stoch", pol
    raise ValueError(f"{name}: expected a deterministic (S,) = ({S},) int array or a "
                     f"stochastic (S, A) = ({S}, {A}) array, got shape {arr.shape}")


def _as_reward(mdp: TabularMDP, reward, name: str = "reward"):
    """Validate a reward ``(S,)`` or ``(S, n)``; return ``(R (S, n), was_1d)``."""
    R = as_float_array(reward, name, ndim=(1, 2))
    if R.shape[0] != mdp.n_states:
        raise ValueError(f"{name}: has {R.shape[0]} rows but the MDP has "
                         f"{mdp.n_states} states")
    if R.ndim == 1:
        return R[:, None], True
    if R.shape[1] == 0:
        raise ValueError(f"{name}: an (S, n) batch needs n >= 1 rewards")
    return R, False


# ---------------------------------------------------------------------------
# evaluation of fixed policies


def _doubling_horizon(gamma: float, rel_tol: float = 1e-17) -> int:
    """Number of squarings k with gamma^(2^k) < rel_tol (tail below round-off)."""
    if gamma == 0.0:
        return 0
    steps = np.log(rel_tol) / np.log(gamma)
    return max(0, int(np.ceil(np.log2(max(steps, 1.0)))))


def _det_successors(mdp: TabularMDP, pol: np.ndarray) -> np.ndarray:
    """Successor of every state under deterministic policies ``pol (S, n)``."""
    return mdp._next_state[pol, np.arange(mdp.n_states)[:, None]]


def _values_by_doubling(R: np.ndarray, succ: np.ndarray, gamma: float) -> np.ndarray:
    """Exact values of deterministic chains by pointer doubling.

    ``V = sum_t gamma^t R[succ^t(s)]`` with ``R, succ: (S, n)``: after k
    doublings the sum holds 2^k terms; the tail is below round-off once
    gamma^(2^k) < 1e-17. O(S n log(1/(1-gamma))) work, no linear solve.
    """
    S, n = R.shape
    # Flat indices into the C-ordered (S, n) arrays: column j stays column j.
    nxt = (succ * n + np.arange(n)).ravel()
    r = np.ascontiguousarray(R, dtype=np.float64).ravel()
    return _flat_values_by_doubling(r, nxt, gamma).reshape(S, n)


def _occupancy_by_doubling(d: np.ndarray, succ: np.ndarray, gamma: float) -> np.ndarray:
    """Discounted occupancy ``x = sum_t gamma^t (P^T)^t d`` of a deterministic chain.

    ``d, succ: (S,)``. The adjoint of :func:`_values_by_doubling`: mass is
    pushed forward with ``bincount`` while the successor map is squared.
    """
    S = d.shape[0]
    acc = d.astype(np.float64, copy=True)
    nxt = succ
    g = gamma
    for _ in range(_doubling_horizon(gamma)):
        acc = acc + g * np.bincount(nxt, weights=acc, minlength=S)
        nxt = nxt[nxt]
        g *= g
    return acc


def _policy_system(mdp: TabularMDP, kind: str, pol: np.ndarray) -> sp.csc_matrix:
    S = mdp.n_states
    P_pi = mdp.transition_matrix(pol if kind == "det" else pol)
    return sp.csc_matrix(sp.identity(S, format="csr") - mdp.gamma * P_pi)


def policy_values(mdp: TabularMDP, policy, reward) -> np.ndarray:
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
        Expected discounted return from every state (SPEC §3). Deterministic
        policies on deterministic MDPs are evaluated by pointer doubling; all
        others by one sparse LU factorisation.
    """
    kind, pol = _as_policy(mdp, policy)
    R, was_1d = _as_reward(mdp, reward)
    if kind == "det" and mdp.is_deterministic:
        succ = _det_successors(mdp, pol[:, None])[:, 0]
        V = _values_by_doubling(R, np.broadcast_to(succ[:, None], R.shape), mdp.gamma)
    else:
        lu = spla.splu(_policy_system(mdp, kind, pol))
        V = lu.solve(R)
    return V[:, 0] if was_1d else V


def feature_expectations(mdp: TabularMDP, policy, per_state: bool = False,
                         features=None) -> np.ndarray:
    """Discounted feature expectations of a policy (SPEC §3).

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
    """
    kind, pol = _as_policy(mdp, policy)
    Phi = mdp.features if features is None else as_features(features, "features",
                                                            n_states=mdp.n_states)
    if per_state:
        dense = Phi.toarray() if sp.issparse(Phi) else np.asarray(Phi)
        return policy_values(mdp, pol, dense)
    x = discounted_occupancy(mdp, pol)
    mu = Phi.T @ x
    return np.asarray(mu).ravel()


def discounted_occupancy(mdp: TabularMDP, policy) -> np.ndarray:
    """Discounted state occupancy ``x = (I - gamma P_pi)^{-T} D`` of a policy.

    Returns
    -------
    x : (S,) ndarray
        ``x[s] = sum_t gamma^t Pr(s_t = s)`` from the start distribution;
        ``x.sum() == 1 / (1 - gamma)``.
    """
    kind, pol = _as_policy(mdp, policy)
    if kind == "det" and mdp.is_deterministic:
        succ = mdp._next_state[pol, np.arange(mdp.n_states)]
        return _occupancy_by_doubling(np.asarray(mdp.start), succ, mdp.gamma)
    A = _policy_system(mdp, kind, pol)
    return spla.splu(sp.csc_matrix(A.T)).solve(np.asarray(mdp.start, dtype=np.float64))


# ---------------------------------------------------------------------------
# optimal control


def _q_values(mdp: TabularMDP, R: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Q[a, s, j] = R[s, j] + gamma * E[V[s', j] | s, a]; shape (A, S, n)."""
    if mdp.is_deterministic:
        EV = V[mdp._next_state]  # (A, S, n) gather
    else:
        EV = (mdp._stacked_P() @ V).reshape(mdp.n_actions, mdp.n_states, V.shape[1])
    return R[None] + mdp.gamma * EV


def _greedy(Q: np.ndarray, tie_tol: np.ndarray) -> np.ndarray:
    """Lowest-index action whose Q is within ``tie_tol`` of the maximum: (S, n)."""
    qmax = Q.max(axis=0)
    return np.argmax(Q >= (qmax - tie_tol)[None], axis=0)


def solve(mdp: TabularMDP, reward, tol: float = 1e-10, max_iter: int = 10_000):
    """Optimal values and a deterministic optimal policy for state reward(s).

    Howard policy iteration with exact policy evaluation, so the returned
    values are those of the returned policy, which is optimal (no action
    improves any state by more than the tie tolerance). Batched over the
    columns of ``reward``.

    * Deterministic MDPs: with numba (the ``fast`` extra) each evaluation is an
      O(S) walk of the policy's functional graph (:mod:`dmirl._fast`);
      otherwise a few value-iteration sweeps warm-start policy iteration whose
      evaluations use pointer doubling, in pure numpy.
    * Stochastic MDPs: value iteration with MacQueen's bounds to ``tol``, then
      policy iteration with sparse LU evaluations.

    Parameters
    ----------
    mdp : TabularMDP
    reward : (S,) or (S, n) array
        State reward(s); n rewards are solved in one vectorised call.
    tol : float
        Stopping tolerance of the value-iteration warm start (MacQueen bound
        on the sup-norm error), relative to ``max|R| / (1 - gamma)``; the
        result is exact whatever it is. Ties between
        actions within ``1e-12 * max|R| / (1 - gamma)`` are broken towards the
        lowest action index, so equal rewards give reproducible policies.
    max_iter : int
        Cap on value-iteration sweeps (policy iteration always finishes).

    Returns
    -------
    values : (S,) or (S, n) ndarray
        Optimal values V*.
    policy : (S,) or (S, n) int ndarray
        Greedy deterministic optimal policy.
    """
    R, was_1d = _as_reward(mdp, reward)
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol: must be a positive number, got {tol!r}")
    gamma = mdp.gamma
    scale = np.abs(R).max(axis=0) / (1.0 - gamma)  # (n,) bound on |V|
    scale = np.where(scale > 0, scale, 1.0)
    tie_tol = 1e-12 * scale
    S, n = R.shape

    if mdp.is_deterministic:
        if _fast.available():
            out = _fast.solve_deterministic_compiled(mdp._next_state, R, gamma, tie_tol)
            if out is not None:
                return _shape_out(*out, was_1d)
        V, pol = _solve_deterministic(mdp._next_state, R, gamma, tol * scale, tie_tol,
                                      max_iter)
        return _shape_out(V, pol, was_1d)

    # Phase 1: value iteration with MacQueen bounds. The error of the midpoint
    # estimate is at most gamma / (1 - gamma) * span(V_new - V) / 2.
    V = R.copy()
    c = gamma / (1.0 - gamma) if gamma > 0 else 0.0
    for _ in range(max_iter):
        Vn = _q_values(mdp, R, V).max(axis=0)
        d = Vn - V
        lo, hi = d.min(axis=0), d.max(axis=0)
        V = Vn
        if np.all(c * (hi - lo) <= tol * scale):
            V = Vn + c * (lo + hi) / 2.0
            break

    # Phase 2: policy iteration from the greedy policy, exact evaluation.
    pol = _greedy(_q_values(mdp, R, V), tie_tol)
    for _ in range(10 * S + 10):
        V = _evaluate_batch(mdp, pol, R)
        Q = _q_values(mdp, R, V)
        improve = Q.max(axis=0) > V + tie_tol
        if not improve.any():
            break
        new = _greedy(Q, tie_tol)
        pol = np.where(improve, new, pol)
    return _shape_out(V, pol, was_1d)


def _solve_deterministic(next_state, R, gamma, vi_tol, tie_tol, max_iter,
                         vi_sweeps: int = 20):
    """Deterministic fast path of :func:`solve`, batched over reward columns.

    A few value-iteration sweeps (stopped early by MacQueen's bound) warm-start
    Howard policy iteration whose evaluations are exact (pointer doubling).
    A column leaves the batch as soon as no action improves any of its states
    by more than ``tie_tol``; its values are then the exact values of its
    policy. Internally rewards are laid out ``(n, S)`` and flattened, so each
    gather reads one reward's states contiguously.
    """
    A, S = next_state.shape
    n = R.shape[1]
    rT = np.ascontiguousarray(R.T)  # (n, S)
    V_out = np.empty((n, S))
    pol_out = np.empty((n, S), dtype=np.int64)
    c = gamma / (1.0 - gamma) if gamma > 0 else 0.0
    V = rT.copy()
    for _ in range(min(vi_sweeps, max_iter)):
        Vn = rT + gamma * np.maximum.reduce(V[:, next_state], axis=1)
        d = Vn - V
        V = Vn
        if np.all(c * (d.max(axis=1) - d.min(axis=1)) <= vi_tol):
            break
    active = np.arange(n)
    pol = None
    tie = np.asarray(tie_tol, dtype=np.float64)[:, None]  # (n, 1)
    g_safe = max(gamma, 1e-300)
    for _ in range(10 * S + 10):
        m = active.size
        Q = V[:, next_state]  # (m, A, S); r + gamma * () is monotone, skip it
        qmax = Q.max(axis=1)
        t = tie[active] / g_safe
        cand = np.argmax(Q >= (qmax - t)[:, None, :], axis=1)
        if pol is None:
            pol = cand
        else:
            cur = np.take_along_axis(Q, pol[:, None, :], axis=1)[:, 0, :]
            better = (qmax - cur) > t
            done = ~better.any(axis=1)
            if done.any():
                V_out[active[done]] = V[done]
                pol_out[active[done]] = pol[done]
                keep = ~done
                active, V, pol, better, cand = (active[keep], V[keep], pol[keep],
                                                better[keep], cand[keep])
                if active.size == 0:
                    break
            pol = np.where(better, cand, pol)
        m = active.size
        offs = (np.arange(m) * S)[:, None]
        succ = (next_state[pol, np.arange(S)[None, :]] + offs).ravel()
        V = _flat_values_by_doubling(rT[active].ravel(), succ, gamma).reshape(m, S)
    return V_out.T, pol_out.T


def _flat_values_by_doubling(r: np.ndarray, succ: np.ndarray, gamma: float) -> np.ndarray:
    """Values ``sum_t gamma^t r[succ^t(i)]`` of a flat functional graph (see below)."""
    acc = r.copy()
    nxt = succ
    g = gamma
    for _ in range(_doubling_horizon(gamma)):
        acc += g * acc[nxt]
        nxt = nxt[nxt]
        g *= g
    return acc


def _evaluate_batch(mdp: TabularMDP, pol: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Exact values of deterministic policies ``pol (S, n)`` for rewards ``R (S, n)``."""
    if mdp.is_deterministic:
        return _values_by_doubling(R, _det_successors(mdp, pol), mdp.gamma)
    out = np.empty_like(R)
    for j in range(R.shape[1]):
        out[:, j] = spla.splu(_policy_system(mdp, "det", pol[:, j])).solve(R[:, j])
    return out


def _shape_out(V, pol, was_1d):
    pol = pol.astype(np.int64)
    return (V[:, 0], pol[:, 0]) if was_1d else (V, pol)


# ---------------------------------------------------------------------------
# constructors


def grid_next_states(height: int, width: int) -> np.ndarray:
    """Successors on a 4-connected grid: (4, S) int array, S = height * width.

    States are numbered row-major, ``s = row * width + col``; actions are
    :data:`GRID_ACTIONS` (0 up, 1 right, 2 down, 3 left); a move into the
    border leaves the state unchanged.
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


def grid_mdp(height: int, width: int, features, gamma: float, start=None) -> TabularMDP:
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
    """
    return TabularMDP(grid_next_states(height, width), features, gamma, start)


def random_mdp(n_states: int, n_actions: int, n_features: int, gamma: float = 0.9,
               deterministic: bool = False, branching: int = 3,
               rng=None) -> TabularMDP:
    """A random MDP with non-negative features, for tests, demos and benchmarks.

    Stochastic MDPs have ``branching`` successors per (s, a) with Dirichlet
    probabilities; features are uniform on [0, 1).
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
