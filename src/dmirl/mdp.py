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

import numbers
import warnings
from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from . import _fast
from ._validation import (
    as_features,
    as_float_array,
    as_int_array,
    as_policy,
    as_reward,
    check_gamma,
    check_rng,
    describe_indices,
)

__all__ = [
    "GRID_ACTIONS",
    "SolverConvergenceWarning",
    "TabularMDP",
    "feature_expectations",
    "grid_mdp",
    "grid_next_states",
    "policy_values",
    "random_mdp",
    "solve",
    "stacked_transitions",
]

#: Action names of :func:`grid_mdp`, numbered clockwise, so that the action
#: 90 degrees clockwise of ``a`` is ``(a + 1) % 4``.
GRID_ACTIONS = ("up", "right", "down", "left")

_STOCHASTIC_ATOL = 1e-9


class SolverConvergenceWarning(RuntimeWarning):
    """:func:`solve` stopped at its iteration cap ``max_iter`` before convergence.

    The values returned are then the exact values of the returned policies,
    but some of those policies may not be optimal.
    """


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr = np.array(arr, copy=True)
    arr.setflags(write=False)
    return arr



def _classify_transitions(transitions):
    """Tell deterministic successors from stochastic matrices: ``("det", (A, S) int)``
    or ``("stoch", list of A matrices)``.

    One rule: anything that reads as a 2-D numeric array (an ndarray, nested
    lists) is ``next_state[a, s]`` and must hold integers (integral floats are
    accepted, as everywhere in dmirl); a 3-D array or a sequence of matrices
    is the stochastic form.
    """
    if sp.issparse(transitions):
        raise TypeError("transitions: a single sparse matrix is not an MDP; pass a sequence "
                        "of A (S, S) matrices (one per action) or an (A, S) int array "
                        "of next states")
    arr = None
    if isinstance(transitions, np.ndarray):
        arr = transitions
    elif isinstance(transitions, Sequence) and not isinstance(transitions, (str, bytes)):
        if not any(sp.issparse(t) for t in transitions):
            try:
                arr = np.asarray(transitions)
            except (ValueError, TypeError):
                arr = None  # ragged: checked matrix by matrix below
            if arr is not None and arr.dtype == object:
                arr = None
    else:
        raise TypeError(
            "transitions: expected an (A, S) int array of next states or a "
            f"sequence of A (S, S) matrices, got {type(transitions).__name__}"
        )
    if arr is None:
        return "stoch", list(transitions)
    if arr.ndim == 3:
        return "stoch", list(arr)
    if arr.ndim != 2:
        raise ValueError(f"transitions: expected an (A, S) array of next states or A "
                         f"(S, S) matrices, got an array of shape {arr.shape}")
    if arr.dtype == bool or not (np.issubdtype(arr.dtype, np.integer)
                                 or np.issubdtype(arr.dtype, np.floating)):
        raise TypeError(f"transitions: an (A, S) array of next states must hold integers, "
                        f"got dtype {arr.dtype}")
    if np.issubdtype(arr.dtype, np.floating):
        bad = ~np.isfinite(arr) | (arr != np.round(np.nan_to_num(arr)))
        if bad.any():
            raise ValueError(
                f"transitions: a 2-D array is read as (A, S) next states, but "
                f"{int(bad.sum())} of its values are not integers "
                f"({describe_indices(bad)}, as (action, state)); pass stochastic "
                f"dynamics as a sequence of A (S, S) matrices"
            )
    return "det", as_int_array(arr, "transitions", ndim=2)


def _as_start(start, n_states: int) -> np.ndarray:
    """The start distribution ``D`` (S,) from None, a state, states, or a distribution."""
    S = n_states
    if start is None:
        return np.full(S, 1.0 / S)
    if isinstance(start, (bool, np.bool_)):
        raise TypeError("start: expected a state index, a list of states or an (S,) "
                        "distribution, got a bool")
    if isinstance(start, numbers.Integral):
        start = int(start)
        if not 0 <= start < S:
            raise ValueError(f"start: state {start} is outside [0, {S})")
        d = np.zeros(S)
        d[start] = 1.0
        return d
    try:
        arr = np.asarray(start)
    except (ValueError, TypeError) as exc:
        raise TypeError(f"start: cannot be read as an array ({exc})") from None
    if arr.dtype == bool:
        raise TypeError("start: a boolean mask is ambiguous; pass the state indices "
                        "(np.flatnonzero(mask)) or a float (S,) distribution")
    if arr.size == 0:
        raise ValueError("start: state indices must be a non-empty 1-D list, got an "
                         "empty array")
    if np.issubdtype(arr.dtype, np.integer):
        # Integer arrays are state indices, uniform over them.
        if arr.ndim == 0:
            return _as_start(int(arr), S)
        if arr.ndim != 1 or arr.size == 0:
            raise ValueError(f"start: state indices must be a non-empty 1-D list, got "
                             f"shape {arr.shape}")
        if arr.min() < 0 or arr.max() >= S:
            bad = (arr < 0) | (arr >= S)
            raise ValueError(f"start: state indices must lie in [0, {S}), {int(bad.sum())} "
                             f"do not ({describe_indices(bad)})")
        if np.unique(arr).size != arr.size:
            raise ValueError("start: an integer array is read as state indices and these "
                             "repeat; pass a float (S,) array for a start distribution")
        d = np.zeros(S)
        d[arr] = 1.0 / arr.size
        return d
    d = as_float_array(arr, "start", shape=(S,))
    if np.any(d < 0):
        raise ValueError(f"start: probabilities must be non-negative "
                         f"({describe_indices(d < 0)})")
    if abs(d.sum() - 1.0) > 1e-9:
        raise ValueError(f"start: must sum to 1, sums to {d.sum():.12g}")
    return d


class TabularMDP:
    """A finite MDP ``(S, A, T, D, gamma)`` with a state feature map ``Phi``.

    Parameters
    ----------
    transitions : (A, S) int array, or sequence of A (S, S) matrices
        Deterministic successors ``next_state[a, s]``, or row-stochastic
        transition matrices ``P[a]`` (scipy.sparse or dense). Anything that
        reads as a 2-D array (nested lists, integral floats) is the
        deterministic form; a 3-D array or a list of matrices the stochastic.
    features : (S, k) array or scipy.sparse matrix
        ``phi(s)`` for every state (SPEC §1).
    gamma : float in [0, 1)
        Discount factor.
    start : int, (m,) int array or (S,) float array, optional
        Start distribution ``D`` (SPEC §3): uniform over all states by default;
        an int is one start state; an integer array is a set of distinct start
        states (uniform over them); a float array is the distribution itself.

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
        kind, transitions = _classify_transitions(transitions)
        if kind == "det":
            nxt = transitions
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
                m.sort_indices()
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
        d = _as_start(start, self.n_states)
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
        """Alias of :func:`stacked_transitions` (kept for callers not yet switched)."""
        return stacked_transitions(self)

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
            return stacked_transitions(self)[pol * S + np.arange(S)]
        # sum_a diag(pi[:, a]) P[a] = [diag(pi_0) ... diag(pi_{A-1})] @ stacked
        mix = sp.csr_matrix((pol.T.ravel(), (np.tile(np.arange(S), self.n_actions),
                                             np.arange(S * self.n_actions))),
                            shape=(S, S * self.n_actions))
        out = sp.csr_matrix(mix @ stacked_transitions(self))
        out.eliminate_zeros()
        out.sort_indices()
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


def stacked_transitions(mdp: TabularMDP) -> sp.csr_matrix:
    """All transition matrices stacked vertically: the ``(A * S, S)`` csr matrix.

    Row ``a * S + s`` is ``Pr(. | s, a)``, so ``stacked_transitions(mdp) @ V``
    reshaped to ``(A, S)`` is every action's expected next value. Built once per
    MDP and cached (the MDP is immutable); do not modify the returned matrix.
    Column indices are sorted within each row and explicit zeros are removed.
    """
    if getattr(mdp, "_Pstack", None) is None:
        P = sp.vstack(mdp.P, format="csr")
        P.sort_indices()
        mdp._Pstack = P
    return mdp._Pstack


def _ell_stack(mdp: TabularMDP):
    """The stacked transitions, rows ordered ``s * A + a``, in ELL layout (cached).

    The layout the compiled backup reads front to back (all of a state's
    actions are adjacent; :func:`stacked_transitions` is action-major), with
    fixed-width rows padded by the state itself (:class:`dmirl._fast.Ell`).
    """
    if getattr(mdp, "_Pell", None) is None:
        mdp._Pell = _fast.ell_from_csr(list(mdp.P))
    return mdp._Pell


#: Deprecated private name of :func:`stacked_transitions` (other modules used it).
_stacked_P = stacked_transitions


def _row_cumsums(mdp: TabularMDP) -> np.ndarray:
    """Within-row cumulative sums of the stacked matrix's data (cached), (nnz,).

    Computed row by row (a loop over the position within a row, vectorised
    over rows) so that every row's sums start from 0: one cumulative sum over
    the whole matrix would make a probability of 1e-9 lose several percent
    at A * S = 10^6 rows (round-off of a running total near 10^6).
    """
    if getattr(mdp, "_Pcum", None) is None:
        P = stacked_transitions(mdp)
        lengths = np.diff(P.indptr)
        cum = P.data.astype(np.float64, copy=True)
        rows = np.flatnonzero(lengths > 1)
        for k in range(1, int(lengths.max(initial=0))):
            rows = rows[lengths[rows] > k]
            pos = P.indptr[rows] + k
            cum[pos] += cum[pos - 1]
        mdp._Pcum = cum
    return mdp._Pcum


def _sample_next_states(mdp: TabularMDP, states: np.ndarray, actions: np.ndarray,
                        u: np.ndarray) -> np.ndarray:
    """Successors of ``(states, actions)`` (n,) by inverse CDF of ``u`` (n,) in [0, 1).

    Each draw searches only its own row ``a * S + s`` of the stacked matrix,
    whose within-row cumulative sums are exact to round-off of numbers <= 1.
    """
    if mdp.is_deterministic:
        return mdp._next_state[actions, states]
    P = stacked_transitions(mdp)
    cum = _row_cumsums(mdp)
    rows = actions * mdp.n_states + states
    lo = P.indptr[rows].astype(np.int64)
    hi = P.indptr[rows + 1].astype(np.int64) - 1  # the answer lies in [lo, hi]
    target = u * cum[hi]
    while True:
        open_ = lo < hi
        if not open_.any():
            break
        mid = (lo + hi) // 2
        right = open_ & (cum[mid] <= target)
        left = open_ & ~right
        lo = np.where(right, mid + 1, lo)
        hi = np.where(left, mid, hi)
    return P.indices[lo].astype(np.int64)


# ---------------------------------------------------------------------------
# policies


# The validation of policies and rewards is shared with the other core modules.
_as_policy = as_policy
_as_reward = as_reward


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
    max_mv = _max_matvecs(gamma)
    P = None
    if _fast.available():
        if kind == "det":
            E = _fast.policy_ell(_ell_stack(mdp), S, mdp.n_actions, pol)
        else:
            E = _fast.ell_from_csr([mdp.transition_matrix(pol)])
        X, ok = _fast.solve_chain_compiled(E, gamma, B, tol, max_mv, transpose, one_norm)
    else:
        P = mdp.transition_matrix(pol)
        Pop = sp.csr_matrix(P.T) if transpose else P
        X = np.ascontiguousarray(B.T).copy()

        def op(Y):
            return Y - gamma * np.asarray(Pop @ Y.T).T

        ok = _bicgstab_rows(op, np.ascontiguousarray(B.T), X, np.asarray(tol, float), max_mv,
                            one_norm)
        X = X.T.copy()
    if not ok.all():
        P = mdp.transition_matrix(pol) if P is None else P
        M = sp.identity(S, format="csr") - gamma * P
        lu = spla.splu(sp.csc_matrix(M.T if transpose else M))
        bad = np.flatnonzero(~ok)
        X[:, bad] = lu.solve(np.ascontiguousarray(B[:, bad]))
    return X


def _max_matvecs(gamma: float) -> int:
    """A generous cap on BiCGSTAB's matrix-vector products (then sparse LU)."""
    return 40 * int(np.ceil(np.log(1e-16) / np.log(min(max(gamma, 1e-3), 1 - 1e-9)))) + 200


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
        others by BiCGSTAB with a certified residual (``|V - V_exact| <=
        1e-13 max|R| / (1 - gamma)`` for gamma up to about 0.98), sparse LU
        as the fallback.
    """
    kind, pol = _as_policy(mdp, policy)
    R, was_1d = _as_reward(mdp, reward)
    if kind == "det" and mdp.is_deterministic:
        succ = _det_successors(mdp, pol[:, None])[:, 0]
        V = _values_by_doubling(R, np.broadcast_to(succ[:, None], R.shape), mdp.gamma)
    else:
        scale = np.abs(R).max(axis=0) / (1.0 - mdp.gamma)
        scale = np.where(scale > 0, scale, 1.0)
        V = _solve_chain(mdp, kind, pol, R, _evaluation_tolerance(scale, mdp.gamma))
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
        ``x.sum() == 1 / (1 - gamma)``. Deterministic chains are summed by
        pointer doubling; otherwise the adjoint system is solved by BiCGSTAB,
        certified to ``||x - x_exact||_1 <= 1e-13 / (1 - gamma)`` (a relative
        1e-13; see :func:`_occupancy_tolerance` for gamma near 1).
    """
    kind, pol = _as_policy(mdp, policy)
    if kind == "det" and mdp.is_deterministic:
        succ = mdp._next_state[pol, np.arange(mdp.n_states)]
        return _occupancy_by_doubling(np.asarray(mdp.start), succ, mdp.gamma)
    # the adjoint system (I - gamma P_pi)^T x = D, by the same certified iteration
    d = np.asarray(mdp.start, dtype=np.float64)
    return _solve_chain(mdp, kind, pol, d[:, None], np.array([_occupancy_tolerance(mdp.gamma)]),
                        transpose=True, one_norm=True)[:, 0]


def _occupancy_tolerance(gamma: float) -> float:
    """Certificate of an occupancy: ``||D - (I - gamma P_pi)^T x||_1 <= tol`` (``|D|_1 = 1``).

    Then ``||x - x_exact||_1 <= tol / (1 - gamma)``: a relative error of ``tol``
    against ``||x||_1 = 1 / (1 - gamma)``, so ``|mu - mu_exact| <= tol
    max|Phi| / (1 - gamma)``. 1e-13, or a few ulps of the residual's round-off
    floor ``eps (1 + gamma) ||x||_1`` for gamma near 1. (An inf-norm bound
    relative to ``max D`` cannot be met where mass piles up, ``x >> D``.)
    """
    return max(1e-13, 16 * np.finfo(float).eps / (1.0 - gamma))


# ---------------------------------------------------------------------------
# optimal control


def _greedy(Q: np.ndarray, tie_tol: np.ndarray) -> np.ndarray:
    """Lowest-index action whose Q is within ``tie_tol`` of the maximum: (S, n)."""
    qmax = Q.max(axis=0)
    return np.argmax(Q >= (qmax - tie_tol)[None], axis=0)


def solve(mdp: TabularMDP, reward, tol: float = 1e-10,
          max_iter: int = 10_000) -> tuple[np.ndarray, np.ndarray]:
    """Optimal values and a deterministic optimal policy for state reward(s).

    Howard policy iteration with exact policy evaluation, so the returned
    values are those of the returned policy, which is optimal (no action
    improves any state by more than the tie tolerance). Batched over the
    columns of ``reward``.

    * Deterministic MDPs: with numba (the ``fast`` extra) each evaluation is an
      O(S) walk of the policy's functional graph (:mod:`dmirl._fast`);
      otherwise a few value-iteration sweeps warm-start policy iteration whose
      evaluations use pointer doubling, in pure numpy.
    * Stochastic MDPs: inexact Howard policy iteration whose evaluations are
      BiCGSTAB solves warm-started from the previous values (loose while the
      policy changes, certified at the end: evaluation residual
      ``<= max(1e-13 (1 - gamma), 16 eps) max|R| / (1 - gamma)``). With numba
      it runs on a padded row layout of the transitions built once per MDP,
      and the rewards of a batch are spread over the cores (the environment
      variable ``DMIRL_SOLVER_THREADS`` sets how many threads; the answer does
      not depend on it); otherwise it is vectorised over the reward columns in
      numpy/scipy. A column that an iterative solve cannot certify falls back
      to sparse LU. See docs/performance.md for the measured speed.

    **Ties.** Whatever the path (numba or numpy, deterministic or stochastic),
    the returned policy is canonical: in every state it takes the lowest
    action index whose Q value is within ``1e-12 * max|R| / (1 - gamma)`` of
    the state's best, and the values are then re-evaluated exactly for that
    policy. So equal rewards give the same policy on every install.

    Parameters
    ----------
    mdp : TabularMDP
    reward : (S,) or (S, n) array
        State reward(s); n rewards are solved in one vectorised call.
    tol : float
        Stopping tolerance of the deterministic numpy path's value-iteration
        warm start (MacQueen bound on the sup-norm error), relative to
        ``max|R| / (1 - gamma)``; the result is exact whatever it is.
    max_iter : int
        Cap on policy-iteration steps (policy evaluations) per reward. If a reward
        has not converged at the cap, a :class:`SolverConvergenceWarning` is
        issued; its values are still exact for its returned policy.

    Returns
    -------
    values : (S,) or (S, n) ndarray
        Optimal values V*.
    policy : (S,) or (S, n) int ndarray
        Greedy deterministic optimal policy (lowest index among ties).
    """
    R, was_1d = _as_reward(mdp, reward)
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol: must be a positive number, got {tol!r}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, numbers.Integral) or max_iter < 1:
        raise ValueError(f"max_iter: must be a positive integer, got {max_iter!r}")
    max_iter = int(max_iter)
    gamma = mdp.gamma
    scale = np.abs(R).max(axis=0) / (1.0 - gamma)  # (n,) bound on |V|
    scale = np.where(scale > 0, scale, 1.0)
    tie_tol = 1e-12 * scale
    S, n = R.shape

    if mdp.is_deterministic:
        out = None
        if _fast.available():
            out = _fast.solve_deterministic_compiled(mdp._next_state, R, gamma, tie_tol,
                                                     max_iter)
        if out is None:
            out = _solve_deterministic(mdp._next_state, R, gamma, tol * scale, tie_tol,
                                       max_iter)
        V, pol, converged = out
    else:
        V, pol, converged = _solve_stochastic(mdp, R, tol * scale, tie_tol, max_iter)
    _warn_unconverged(converged, max_iter)
    return _shape_out(V, pol, was_1d)


def _warn_unconverged(converged: np.ndarray, max_iter: int) -> None:
    if not np.all(converged):
        bad = ~np.asarray(converged, dtype=bool)
        warnings.warn(
            f"solve: policy iteration reached max_iter={max_iter} before converging for "
            f"{int(bad.sum())} of {bad.size} rewards ({describe_indices(bad)}); their "
            f"values are exact for the returned policies, which may not be optimal",
            SolverConvergenceWarning, stacklevel=3)


def _evaluation_tolerance(scale: np.ndarray, gamma: float) -> np.ndarray:
    """Certificate of an iterative evaluation: ``||R + gamma P_pi V - V||_inf <= tol``.

    Then ``|V - V_pi| <= tol / (1 - gamma) <= 1e-13 * scale`` (a tenth of the tie
    tolerance), unless that is below what float64 can certify, a few ulps of
    ``scale`` (only for gamma within about 0.02 of 1).
    """
    return np.maximum(1e-13 * (1.0 - gamma) * scale, 16 * np.finfo(float).eps * scale)


def _solve_stochastic(mdp: TabularMDP, R: np.ndarray, vi_tol: np.ndarray,
                      tie_tol: np.ndarray, max_iter: int):
    """Stochastic path of :func:`solve`: ``(V (S, n), pol (S, n), converged (n,))``.

    Inexact Howard policy iteration: each evaluation is a BiCGSTAB solve of
    ``(I - gamma P_pi) V = R`` warm-started from the previous values, to a
    tolerance of a tenth of the Bellman residual while the policy changes and
    to the exactness certificate of :func:`_evaluation_tolerance` at the end;
    then the canonical tie pass and one more certified evaluation. Compiled
    (:mod:`dmirl._fast`) when numba is available, else the same algorithm
    vectorised over the reward columns in numpy/scipy.
    """
    scale = tie_tol / 1e-12
    eval_tol = _evaluation_tolerance(scale, mdp.gamma)
    if _fast.available():
        out = _fast.solve_stochastic_compiled(_ell_stack(mdp), mdp.n_states,
                                              mdp.n_actions, R, mdp.gamma, tie_tol,
                                              eval_tol, max_iter)
        V, pol, status = out[:3]
        if not np.any(status == 2):
            return V, pol, status == 0
        # an evaluation stalled (not seen in practice): redo those columns in numpy
        bad = np.flatnonzero(status == 2)
        Vb, pb, cb = _solve_stochastic_numpy(mdp, R[:, bad], tie_tol[bad], eval_tol[bad],
                                             max_iter)
        V, pol = V.copy(), pol.copy()
        V[:, bad], pol[:, bad] = Vb, pb
        conv = status == 0
        conv[bad] = cb
        return V, pol, conv
    return _solve_stochastic_numpy(mdp, R, tie_tol, eval_tol, max_iter)


def _solve_stochastic_numpy(mdp, R, tie_tol, eval_tol, max_iter):
    gamma = mdp.gamma
    S, n = R.shape
    Pst = stacked_transitions(mdp)

    def backup(V):
        EV = (Pst @ V).reshape(mdp.n_actions, S, V.shape[1])
        return R[None] + gamma * EV

    V = R.copy()
    pol = _greedy(backup(V), tie_tol)
    converged = np.zeros(n, dtype=bool)
    tol = np.maximum(eval_tol, 0.1 * np.abs(backup(V).max(axis=0) - V).max(axis=0))
    tight = np.zeros(n, dtype=bool)
    for it in range(max_iter):
        V = _evaluate_stochastic_batch(mdp, pol, R, V, np.where(tight, eval_tol, tol))
        Q = backup(V)
        qmax = Q.max(axis=0)
        improve = qmax > np.take_along_axis(Q, pol[None], axis=0)[0] + tie_tol
        changed = improve.any(axis=0)
        converged = ~changed & tight
        if converged.all() or it == max_iter - 1:
            break
        tight = ~changed  # an unchanged policy is evaluated once more, tightly
        tol = np.maximum(eval_tol, 0.1 * np.abs(qmax - V).max(axis=0))
        pol = np.where(improve, _greedy(Q, tie_tol), pol)
    if not (converged.all() and tight.all()):
        loose = ~(converged & tight)
        V[:, loose] = _evaluate_stochastic_batch(mdp, pol[:, loose], R[:, loose],
                                                 V[:, loose], eval_tol[loose])
    # The canonical tie pass: lowest index within the tolerance, then exact values.
    canon = _greedy(backup(V), tie_tol)
    ch = np.any(canon != pol, axis=0)
    if ch.any():
        V[:, ch] = _evaluate_stochastic_batch(mdp, canon[:, ch], R[:, ch], V[:, ch],
                                              eval_tol[ch])
    return V, canon, converged


def _policy_block_operator(mdp: TabularMDP, pol: np.ndarray) -> sp.csr_matrix:
    """Block-diagonal ``diag(P_pi_1, ..., P_pi_n)`` (n S, n S) for policies ``pol (S, n)``.

    Block j's rows are the stacked matrix's rows ``pol[s, j] * S + s``, so the
    values of all n policies are one sparse matrix-vector product of the
    flattened ``(n, S)`` layout.
    """
    S, n = pol.shape
    Pst = stacked_transitions(mdp)
    rows = (pol.T * S + np.arange(S)).ravel()
    sub = Pst[rows]
    counts = np.diff(sub.indptr)
    offs = np.repeat(np.repeat(np.arange(n) * S, S), counts)
    return sp.csr_matrix((sub.data, sub.indices + offs, sub.indptr), shape=(n * S, n * S))


def _evaluate_stochastic_batch(mdp, pol, R, V0, tol):
    """Values of deterministic policies ``pol (S, n)``: ``||residual||_inf <= tol (n,)``.

    Batched BiCGSTAB warm-started from ``V0``, with a sparse LU fallback for
    any column that does not reach ``tol`` (not seen in the tests).
    """
    S, n = R.shape
    gamma = mdp.gamma
    tol = np.asarray(tol, dtype=np.float64)
    if n == 1:  # one policy: its own rows, no block operator, no reshaping
        P_pi = stacked_transitions(mdp)[pol[:, 0] * S + np.arange(S)]
        V = np.array(V0, dtype=np.float64, copy=True)
        ok = np.array([_bicgstab_vec(lambda v: v - gamma * (P_pi @ v), R[:, 0], V[:, 0],
                                     float(tol[0]), _max_matvecs(gamma))])
    else:
        Pb = _policy_block_operator(mdp, pol)

        def op(X):  # (I - gamma P_pi) X for the (n, S) layout
            return X - gamma * (Pb @ X.ravel()).reshape(n, S)

        B = np.ascontiguousarray(R.T)
        X = np.ascontiguousarray(V0.T, dtype=np.float64).copy()
        ok = _bicgstab_rows(op, B, X, tol, _max_matvecs(gamma))
        V = X.T.copy()
    for j in np.flatnonzero(~ok):
        V[:, j] = spla.splu(_policy_system(mdp, "det", pol[:, j])).solve(R[:, j])
    return V


def _bicgstab_vec(op, b, x, tol, max_matvecs, one_norm=False) -> bool:
    """BiCGSTAB for one system ``op(x) = b`` (vectors (S,)), in place; the numpy twin
    of ``dmirl._fast_kernels.evaluate_stochastic``.

    Scalars are Python floats and every step is one numpy call, so the Python
    overhead per step is a third of the batched version's (which masks n rows).
    Stops when the true residual's norm is <= ``tol``; the recursive residual
    only triggers that check, and a false alarm or a breakdown restarts the
    method from the current x. Returns whether it converged.
    """
    def norm(v):
        return float(np.abs(v).sum() if one_norm else np.abs(v).max())

    r = b - op(x)
    nmv = 1
    res = norm(r)
    restart = True
    rho = alpha = omega = rho1 = 1.0
    rhat = p = v = None
    while res > tol and np.isfinite(res) and nmv < max_matvecs:
        if restart:
            rhat = r.copy()
            p = np.zeros_like(r)
            v = np.zeros_like(r)
            rho = alpha = omega = 1.0
            rho1 = float(r @ r)
            restart = False
        beta = (rho1 / rho) * (alpha / omega)
        p = r + beta * (p - omega * v)
        v = op(p)
        nmv += 1
        den = float(rhat @ v)
        if den == 0.0 or not np.isfinite(den):
            r = b - op(x)
            nmv += 1
            res = norm(r)
            restart = True
            continue
        alpha = rho1 / den
        sv = r - alpha * v
        t = op(sv)
        nmv += 1
        tt = float(t @ t)
        omega = float(t @ sv) / tt if tt > 0.0 else 0.0
        x += alpha * p
        x += omega * sv
        r = sv - omega * t
        rho = rho1
        rho1 = float(rhat @ r)
        if not np.isfinite(rho1) or omega == 0.0 or rho1 == 0.0 or norm(r) <= tol:
            r = b - op(x)
            nmv += 1
            res = norm(r)
            restart = True
    return bool(res <= tol)


def _bicgstab_rows(op, B, X, tol, max_matvecs, one_norm=False):
    """BiCGSTAB for n independent systems at once (rows of ``B, X (n, S)``), in place.

    Each row has its own scalars; a row stops when its true residual's
    inf-norm (1-norm with ``one_norm``) is <= ``tol[row]`` (a recursive
    residual below it triggers a check of the true one and, on a false alarm,
    a restart). Returns ok (n,).
    """
    n = B.shape[0]
    if n == 1:
        ok = _bicgstab_vec(lambda v: op(v[None])[0], B[0], X[0], float(tol[0]), max_matvecs,
                           one_norm)
        return np.array([ok])

    def norms(Y):
        return np.abs(Y).sum(axis=1) if one_norm else np.abs(Y).max(axis=1)

    Rr = B - op(X)
    nmv = 1
    done = norms(Rr) <= tol
    Rhat = Rr.copy()
    P = np.zeros_like(X)
    Vv = np.zeros_like(X)
    rho = np.ones(n)
    alpha = np.ones(n)
    omega = np.ones(n)
    done_bad = np.zeros(n, dtype=bool)

    def rows_dot(a, b):
        return np.einsum("ij,ij->i", a, b)

    while not done.all() and nmv < max_matvecs:
        act = ~done
        rho1 = rows_dot(Rhat, Rr)
        bad = act & ((rho1 == 0) | (omega == 0))
        if bad.any():  # breakdown: restart those rows
            Rhat[bad] = Rr[bad]
            P[bad] = 0.0
            Vv[bad] = 0.0
            rho[bad] = alpha[bad] = omega[bad] = 1.0
            rho1[bad] = rows_dot(Rhat[bad], Rr[bad])
        with np.errstate(divide="ignore", invalid="ignore"):
            beta = np.where(act, (rho1 / rho) * (alpha / omega), 0.0)
            P = Rr + beta[:, None] * (P - omega[:, None] * Vv)
            Vv = op(P)
            den = rows_dot(Rhat, Vv)
            alpha = np.where(act & (den != 0), rho1 / den, 0.0)
            Sv = Rr - alpha[:, None] * Vv
            T = op(Sv)
            tt = rows_dot(T, T)
            omega = np.where(act & (tt > 0), rows_dot(T, Sv) / tt, 0.0)
        nmv += 2
        X += alpha[:, None] * P + omega[:, None] * Sv
        Rr = Sv - omega[:, None] * T
        rho = np.where(act, rho1, rho)
        alpha = np.where(act, alpha, 1.0)
        omega = np.where(act, omega, 1.0)
        broken = act & ~np.isfinite(Rr).all(axis=1)
        if broken.any():  # a breakdown produced NaN or inf: give up, the caller uses LU
            done_bad[broken] = True
            done |= broken
        hit = act & ~broken & (norms(Rr) <= tol)
        if hit.any():
            true = B - op(X)
            nmv += 1
            good = hit & (norms(true) <= tol)
            done |= good
            again = hit & ~good
            Rr[again] = true[again]
            Rhat[again] = true[again]
            P[again] = 0.0
            Vv[again] = 0.0
            rho[again] = alpha[again] = omega[again] = 1.0
    return done & ~done_bad


def _solve_deterministic(next_state, R, gamma, vi_tol, tie_tol, max_iter,
                         vi_sweeps: int = 20):
    """Deterministic numpy path of :func:`solve`, batched over reward columns.

    A few value-iteration sweeps (stopped early by MacQueen's bound) warm-start
    Howard policy iteration whose evaluations are exact (pointer doubling).
    A column leaves the batch as soon as no action improves any of its states
    by more than ``tie_tol``; its values are then the exact values of its
    policy. At most ``max_iter`` evaluations per column; a column still
    improving then keeps its last policy and is reported unconverged. Finally
    the canonical tie pass (lowest index within the tolerance) and one exact
    evaluation. Internally rewards are laid out ``(n, S)`` and flattened, so
    each gather reads one reward's states contiguously.

    Returns
    -------
    V : (S, n), pol : (S, n) int64, converged : (n,) bool
    """
    A, S = next_state.shape
    n = R.shape[1]
    rT = np.ascontiguousarray(R.T)  # (n, S)
    c = gamma / (1.0 - gamma) if gamma > 0 else 0.0
    V = rT.copy()
    for _ in range(min(vi_sweeps, max_iter)):
        Vn = rT + gamma * np.maximum.reduce(V[:, next_state], axis=1)
        d = Vn - V
        V = Vn
        if np.all(c * (d.max(axis=1) - d.min(axis=1)) <= vi_tol):
            break
    tie = np.asarray(tie_tol, dtype=np.float64)[:, None]  # (n, 1)
    # Q = r + gamma * V[next] is monotone in V[next]: compare V[next] with tie / gamma.
    t_all = tie / max(gamma, 1e-300)
    states = np.arange(S)[None, :]

    def canonical(Vb, t):
        Q = Vb[:, next_state]  # (m, A, S)
        qmax = Q.max(axis=1)
        return Q, qmax, np.argmax(Q >= (qmax - t)[:, None, :], axis=1)

    def evaluate(rows, pol):
        m = rows.size
        offs = (np.arange(m) * S)[:, None]
        succ = (next_state[pol, states] + offs).ravel()
        return _flat_values_by_doubling(rT[rows].ravel(), succ, gamma).reshape(m, S)

    V_out = V.copy()
    pol_out = np.zeros((n, S), dtype=np.int64)
    converged = np.zeros(n, dtype=bool)
    active = np.arange(n)
    pol = canonical(V, t_all)[2]
    V = evaluate(active, pol)
    n_eval = 1
    while True:
        t = t_all[active]
        Q, qmax, cand = canonical(V, t)
        cur = np.take_along_axis(Q, pol[:, None, :], axis=1)[:, 0, :]
        better = (qmax - cur) > t
        done = ~better.any(axis=1)
        if done.any() or n_eval >= max_iter:
            leave = done if n_eval < max_iter else np.ones_like(done)
            V_out[active[leave]] = V[leave]
            pol_out[active[leave]] = pol[leave]
            converged[active[done]] = True
            keep = ~leave
            active, V, pol, better, cand = (active[keep], V[keep], pol[keep],
                                            better[keep], cand[keep])
            if active.size == 0:
                break
        pol = np.where(better, cand, pol)
        V = evaluate(active, pol)
        n_eval += 1
    # The canonical tie pass on every column, then exact values of that policy.
    canon = canonical(V_out, t_all)[2]
    changed = np.flatnonzero(np.any(canon != pol_out, axis=1))
    if changed.size:
        V_out[changed] = evaluate(changed, canon[changed])
        pol_out[changed] = canon[changed]
    return V_out.T, pol_out.T, converged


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
