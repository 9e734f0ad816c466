"""The finite MDP: :class:`TabularMDP`, the parsing of its inputs, and its cached layouts.

The conventions (states, actions, transitions ``P[a]`` / ``next_state``,
rewards, policies) are those of :mod:`dmirl.mdp` (docs/design.md, "Conventions").
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import numpy as np
import scipy.sparse as sp

from .._typing import ArrayLike, FeaturesLike
from .._validation import (
    as_features,
    as_float_array,
    as_int_array,
    as_policy,
    check_gamma,
    describe_indices,
)

__all__ = ["TabularMDP", "cached_layout", "stacked_transitions"]

_STOCHASTIC_ATOL = 1e-9
_T = TypeVar("_T")


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr = np.array(arr, copy=True)
    arr.setflags(write=False)
    return arr


def _classify_transitions(transitions: Any) -> tuple[str, Any]:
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


def _as_start(start: ArrayLike | None, n_states: int) -> np.ndarray:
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
        ``phi(s)`` for every state (docs/design.md, "Conventions").
    gamma : float in [0, 1)
        Discount factor.
    start : int, (m,) int array or (S,) float array, optional
        Start distribution ``D`` (docs/design.md, "The learning score"):
        uniform over all states by default; an int is one start state; an
        integer array is a set of distinct start states (uniform over them); a
        float array is the distribution itself.

    Attributes
    ----------
    n_states, n_actions, n_features : int
    next_state : (A, S) int ndarray or None
        Deterministic successors (None for stochastic MDPs).
    P : tuple of A (S, S) csr_matrix
        Transition matrices (built on first use for deterministic MDPs).
    is_deterministic : bool

    The object is immutable: arrays are stored as read-only copies, and
    ``with_features`` / ``with_start`` / ``with_gamma`` return new MDPs.

    Layouts derived from the transitions (the matrices ``P`` of a
    deterministic MDP, :func:`stacked_transitions`, the compiled solver's
    padded stack and successor table, the sampler's within-row cumulative
    sums) are built on
    first use and kept for the MDP's life in one private cache object that
    the constructor creates and the MDP owns; :func:`cached_layout` is its
    only reader and writer. Since the transitions never change, a layout never
    goes stale, and an MDP made by ``with_*`` starts with an empty cache.

    Examples
    --------
    Two states; action 0 stays, action 1 moves to the other state:

    >>> import numpy as np
    >>> import dmirl
    >>> mdp = dmirl.TabularMDP(np.array([[0, 1], [1, 0]]), np.eye(2), gamma=0.5)
    >>> mdp
    TabularMDP(n_states=2, n_actions=2, n_features=2, gamma=0.5, deterministic)
    >>> values, policy = dmirl.solve(mdp, [1.0, 0.0])
    >>> values, policy
    (array([2., 1.]), array([0, 1]))
    """

    def __init__(self, transitions: Any, features: FeaturesLike,  # validated below
                 gamma: float, start: ArrayLike | None = None) -> None:
        self._next_state = None
        self._P = None
        self._layouts = _Layouts()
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
            mats: list[Any] = []  # csr matrices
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
    def next_state(self) -> Any:
        """(A, S) int ndarray of deterministic successors, or None."""
        return self._next_state

    @property
    def P(self) -> tuple[Any, ...]:
        """Transition matrices ``P[a]``: tuple of A csr ``(S, S)`` matrices."""
        if self._P is not None:
            return self._P
        return cached_layout(self, "P", _deterministic_matrices)

    def with_features(self, features: FeaturesLike) -> TabularMDP:
        """A new MDP with the same dynamics and another feature map (S, k')."""
        return TabularMDP(self._transitions(), features, self.gamma, self.start)

    def with_start(self, start: ArrayLike | None) -> TabularMDP:
        """A new MDP with another start distribution (S,)."""
        return TabularMDP(self._transitions(), self.features, self.gamma, start)

    def with_gamma(self, gamma: float) -> TabularMDP:
        """A new MDP with another discount factor."""
        return TabularMDP(self._transitions(), self.features, gamma, self.start)

    def _transitions(self) -> Any:
        return self._next_state if self.is_deterministic else list(self.P)

    def transition_matrix(self, policy: ArrayLike) -> sp.csr_matrix:
        """The state-to-state matrix ``P_pi`` (S, S) of a policy.

        Parameters
        ----------
        policy : (S,) int array or (S, A) array
            Deterministic or stochastic policy.
        """
        kind, pol = as_policy(self, policy)
        S = self.n_states
        if kind == "det":
            if self._next_state is not None:  # deterministic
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


class _Layouts:
    """The cache of one :class:`TabularMDP`: a slot per layout, None until built."""

    __slots__ = ("P", "stack", "ell", "successors", "cumsums")

    def __init__(self) -> None:
        self.P = self.stack = self.ell = self.successors = self.cumsums = None


def cached_layout(mdp: TabularMDP, name: str, build: Callable[[TabularMDP], _T]) -> _T:
    """The layout ``name`` of ``mdp``'s transitions: ``build(mdp)`` on first use, then kept.

    ``name`` is one of ``"P"`` (a deterministic MDP's matrices), ``"stack"``
    (:func:`stacked_transitions`), ``"ell"`` (the compiled solver's padded
    stack), ``"successors"`` (its ``(S, A)`` table of deterministic
    successors) and ``"cumsums"`` (the sampler's within-row cumulative sums).
    The layout is shared by every caller: do not modify it.
    """
    cache = mdp._layouts
    value: _T | None = getattr(cache, name)
    if value is None:
        value = build(mdp)
        setattr(cache, name, value)
    return value


def _deterministic_matrices(mdp: TabularMDP) -> tuple[Any, ...]:
    S = mdp.n_states
    rows = np.arange(S)
    return tuple(
        sp.csr_matrix((np.ones(S), (rows, mdp.next_state[a])), shape=(S, S))
        for a in range(mdp.n_actions)
    )


def _vertical_stack(mdp: TabularMDP) -> sp.csr_matrix:
    P = sp.vstack(mdp.P, format="csr")
    P.sort_indices()
    return P


def stacked_transitions(mdp: TabularMDP) -> sp.csr_matrix:
    """All transition matrices stacked vertically: the ``(A * S, S)`` csr matrix.

    Row ``a * S + s`` is ``Pr(. | s, a)``, so ``stacked_transitions(mdp) @ V``
    reshaped to ``(A, S)`` is every action's expected next value. Built once per
    MDP and cached (the MDP is immutable); do not modify the returned matrix.
    Column indices are sorted within each row and explicit zeros are removed.
    """
    return cached_layout(mdp, "stack", _vertical_stack)
