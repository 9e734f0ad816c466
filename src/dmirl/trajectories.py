"""Trajectories: validated ragged state sequences, rollouts, discounted feature sums.

A trajectory is a sequence of states ``s_0 .. s_{n-1}`` (actions optional).
Its discounted accrued features are ``psi(tau) = sum_t gamma^t phi(s_t)``
(docs/design.md, "Conventions"); stacking them for r trajectories gives the
``(r, k)`` matrix ``M`` that DM-IRL regresses the judge's scores on.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, overload

import numpy as np
import scipy.sparse as sp

from ._typing import ArrayLike, FeaturesLike
from ._validation import (
    as_features,
    as_int_array,
    as_policy,
    check_gamma,
    check_positive_int,
    check_rng,
    describe_indices,
)
from .linalg import blocked_left_matmul
from .mdp import TabularMDP, sample_next_states

__all__ = [
    "TrajectoriesLike",
    "TrajectorySet",
    "as_trajectory_set",
    "discounted_feature_sums",
    "discounted_visitation",
    "rollout",
    "visitation_feature_sums",
]


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.int64, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class TrajectorySet:
    """An immutable set of r ragged trajectories.

    Stored flat: trajectory ``i`` is ``states[offsets[i]:offsets[i + 1]]``.
    Build one with :meth:`from_sequences` or :meth:`from_array` (or get one
    from :func:`rollout`); the constructor validates its arguments.

    Attributes
    ----------
    states : (N,) int64 ndarray, read-only
        All states of all trajectories, concatenated.
    offsets : (r + 1,) int64 ndarray, read-only
        Start of each trajectory in ``states``; ``offsets[-1] == N``.
    actions : (N,) int64 ndarray or None, read-only
        ``actions[j]`` is the action taken in ``states[j]`` (optional).
    n_states : int or None
        Size of the state space the states index into, when known; states
        are then checked to lie in ``[0, n_states)``.

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> trajs = dmirl.TrajectorySet.from_sequences([[0, 1, 2], [2, 2]])
    >>> trajs
    TrajectorySet(n_trajectories=2, lengths=2..3, actions=no)
    >>> trajs.states, trajs.offsets
    (array([0, 1, 2, 2, 2]), array([0, 3, 5]))
    >>> trajs[1]
    array([2, 2])
    """

    states: np.ndarray
    offsets: np.ndarray
    actions: np.ndarray | None = None
    n_states: int | None = None
    _lengths: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        states = as_int_array(self.states, "states", ndim=1, low=0)
        offsets = as_int_array(self.offsets, "offsets", ndim=1, low=0)
        if offsets.size < 2:
            raise ValueError("trajectories: at least one trajectory is required")
        if offsets[0] != 0 or offsets[-1] != states.size:
            raise ValueError(f"offsets: must start at 0 and end at len(states) = "
                             f"{states.size}, got {offsets[0]} .. {offsets[-1]}")
        lengths = np.diff(offsets)
        if np.any(lengths <= 0):
            raise ValueError(f"trajectories: empty trajectories are not allowed "
                             f"({describe_indices(lengths <= 0)})")
        if self.n_states is not None:
            n_states = int(self.n_states)
            if n_states < 1:
                raise ValueError(f"n_states: must be >= 1, got {self.n_states}")
            if states.max() >= n_states:
                bad = np.flatnonzero(states >= n_states)
                traj = np.searchsorted(offsets, bad, side="right") - 1
                raise ValueError(
                    f"trajectories: {bad.size} states are out of range [0, {n_states}) "
                    f"(in trajectories {describe_indices(np.unique(traj))[3:]}; "
                    f"largest {int(states.max())})"
                )
            object.__setattr__(self, "n_states", n_states)
        object.__setattr__(self, "states", _frozen(states))
        object.__setattr__(self, "offsets", _frozen(offsets))
        object.__setattr__(self, "_lengths", _frozen(lengths))
        if self.actions is not None:
            actions = as_int_array(self.actions, "actions", shape=(states.size,), low=0)
            object.__setattr__(self, "actions", _frozen(actions))

    # -- constructors ------------------------------------------------------
    @classmethod
    def from_sequences(cls, sequences: Sequence[ArrayLike],
                       actions: Sequence[ArrayLike] | None = None,
                       n_states: int | None = None) -> TrajectorySet:
        """From a list of 1-D state sequences (and optional action sequences)."""
        if isinstance(sequences, np.ndarray) and sequences.ndim == 2:
            return cls.from_array(sequences, actions=actions, n_states=n_states)
        seqs = list(sequences)
        if not seqs:
            raise ValueError("trajectories: at least one trajectory is required")
        parts = []
        for i, s in enumerate(seqs):
            arr = as_int_array(s, f"trajectories[{i}]", ndim=1)
            if arr.size == 0:
                raise ValueError(f"trajectories[{i}]: is empty; every trajectory "
                                 "needs at least one state")
            parts.append(arr)
        lengths = np.array([p.size for p in parts])
        offsets = np.concatenate([[0], np.cumsum(lengths)])
        acts = None
        if actions is not None:
            alist = [as_int_array(a, f"actions[{i}]", ndim=1) for i, a in enumerate(actions)]
            if len(alist) != len(parts) or any(a.size != p.size for a, p in zip(alist, parts)):
                raise ValueError("actions: must have one action per state of every "
                                 "trajectory")
            acts = np.concatenate(alist)
        return cls(np.concatenate(parts), offsets, acts, n_states)

    @classmethod
    def from_array(cls, states: ArrayLike, actions: ArrayLike | None = None,
                   n_states: int | None = None) -> TrajectorySet:
        """From an ``(r, T)`` int array of r equal-length trajectories."""
        arr = as_int_array(states, "trajectories", ndim=2)
        r, T = arr.shape
        if r == 0:
            raise ValueError("trajectories: at least one trajectory is required")
        if T == 0:
            raise ValueError("trajectories: trajectories of length 0 are not allowed")
        acts = None
        if actions is not None:
            acts = as_int_array(actions, "actions", shape=(r, T)).ravel()
        return cls(arr.ravel(), np.arange(r + 1) * T, acts, n_states)

    # -- views ---------------------------------------------------------------
    @property
    def lengths(self) -> np.ndarray:
        """(r,) number of states of each trajectory."""
        return self._lengths

    @property
    def n_trajectories(self) -> int:
        return int(self._lengths.size)

    def __len__(self) -> int:
        return self.n_trajectories

    @overload
    def __getitem__(self, i: int | np.integer) -> np.ndarray: ...

    @overload
    def __getitem__(self, i: slice | np.ndarray | Sequence[int]) -> TrajectorySet: ...

    def __getitem__(self, i: int | np.integer | slice | np.ndarray | Sequence[int]
                    ) -> np.ndarray | TrajectorySet:
        """States of trajectory ``i`` (a read-only view), or a subset for a slice/array."""
        if isinstance(i, (int, np.integer)):
            r = len(self)
            if not -r <= i < r:
                raise IndexError(f"trajectory index {i} out of range for {r} trajectories")
            i = int(i) % r
            return self.states[self.offsets[i]:self.offsets[i + 1]]
        return self.subset(np.arange(len(self))[i])

    def __iter__(self) -> Iterator[np.ndarray]:
        for i in range(len(self)):
            yield self[i]

    def time_index(self) -> np.ndarray:
        """(N,) time step t of every stored state within its trajectory."""
        t: np.ndarray = np.arange(self.states.size) - np.repeat(self.offsets[:-1], self._lengths)
        return t

    def trajectory_index(self) -> np.ndarray:
        """(N,) index of the trajectory each stored state belongs to."""
        return np.repeat(np.arange(len(self)), self._lengths)

    def subset(self, indices: ArrayLike) -> TrajectorySet:
        """A new set holding the trajectories at ``indices`` (in that order)."""
        idx = as_int_array(indices, "indices", ndim=1, low=-len(self), high=len(self))
        idx = idx % len(self)
        if idx.size == 0:
            raise ValueError("indices: a subset needs at least one trajectory")
        lengths = self._lengths[idx]
        starts = self.offsets[idx]
        # gather positions without a Python loop over trajectories
        within = np.arange(lengths.sum()) - np.repeat(np.cumsum(lengths) - lengths, lengths)
        pos = np.repeat(starts, lengths) + within
        acts = None if self.actions is None else self.actions[pos]
        return TrajectorySet(self.states[pos], np.concatenate([[0], np.cumsum(lengths)]),
                             acts, self.n_states)

    def to_padded(self, fill: int = -1) -> np.ndarray:
        """(r, T_max) int array, shorter trajectories padded with ``fill``."""
        out = np.full((len(self), int(self._lengths.max())), fill, dtype=np.int64)
        out[self.trajectory_index(), self.time_index()] = self.states
        return out

    def __repr__(self) -> str:
        lo, hi = int(self._lengths.min()), int(self._lengths.max())
        span = f"{lo}" if lo == hi else f"{lo}..{hi}"
        return (f"TrajectorySet(n_trajectories={len(self)}, lengths={span}, "
                f"actions={'yes' if self.actions is not None else 'no'})")


#: A TrajectorySet, an ``(r, T)`` int array or a list of 1-D int arrays.
TrajectoriesLike = TrajectorySet | ArrayLike | Sequence[ArrayLike]


def as_trajectory_set(trajectories: TrajectoriesLike, n_states: int | None = None,
                      name: str = "trajectories") -> TrajectorySet:
    """Accept a TrajectorySet, an ``(r, T)`` int array or a list of 1-D int arrays."""
    if isinstance(trajectories, TrajectorySet):
        if n_states is not None and trajectories.states.max() >= n_states:
            # states beyond this state space: the constructor raises the
            # standard out-of-range error naming the trajectories
            TrajectorySet(trajectories.states, trajectories.offsets,
                          trajectories.actions, n_states)
        return trajectories
    if isinstance(trajectories, np.ndarray) and trajectories.ndim == 2:
        return TrajectorySet.from_array(trajectories, n_states=n_states)
    if isinstance(trajectories, np.ndarray) and trajectories.ndim == 1 and \
            trajectories.dtype != object:
        raise ValueError(f"{name}: a 1-D array is ambiguous; pass [states] for one "
                         "trajectory or an (r, T) array for r trajectories")
    if isinstance(trajectories, (list, tuple, np.ndarray)):
        return TrajectorySet.from_sequences(list(trajectories), n_states=n_states)
    raise TypeError(f"{name}: expected a TrajectorySet, an (r, T) int array or a list "
                    f"of 1-D int arrays, got {type(trajectories).__name__}")


def discounted_visitation(trajectories: TrajectoriesLike, n_states: int,
                          gamma: float) -> sp.csr_matrix:
    """Sparse discounted visitation counts of every trajectory.

    Parameters
    ----------
    trajectories : TrajectorySet, (r, T) int array, or list of 1-D int arrays
    n_states : int
    gamma : float in [0, 1]
        ``gamma = 1`` (undiscounted sums) is allowed here.

    Returns
    -------
    Z : (r, S) csr_matrix
        ``Z[i, s] = sum_t gamma^t [s_t(tau_i) = s]``, so that ``M = Z @ Phi``
        and the true scores are ``Z @ R``.

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> trajs = dmirl.TrajectorySet.from_sequences([[0, 1, 2], [2, 2]])
    >>> dmirl.discounted_visitation(trajs, n_states=3, gamma=0.5).toarray()
    array([[1.  , 0.5 , 0.25],
           [0.  , 0.  , 1.5 ]])
    """
    g = check_gamma(gamma, allow_one=True)
    traj = as_trajectory_set(trajectories, n_states=int(n_states))
    weights = g ** traj.time_index().astype(np.float64)
    Z = sp.csr_matrix((weights, (traj.trajectory_index(), traj.states)),
                      shape=(len(traj), int(n_states)))
    Z.sum_duplicates()
    return Z


def discounted_feature_sums(trajectories: TrajectoriesLike, features: FeaturesLike,
                            gamma: float) -> np.ndarray:
    """The matrix ``M`` of discounted accrued features (docs/design.md, "Conventions").

    Parameters
    ----------
    trajectories : TrajectorySet, (r, T) int array, or list of 1-D int arrays
        State sequences.
    features : (S, k) array or scipy.sparse matrix
        ``Phi``; row ``s`` is ``phi(s)``.
    gamma : float in [0, 1]

    Returns
    -------
    M : (r, k) ndarray
        Row i is ``psi(tau_i) = sum_t gamma^t phi(s_t)``. Computed as one
        sparse discounted-visitation matrix times ``Phi``: no Python loop over
        time steps or trajectories.

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> Phi = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    >>> trajs = dmirl.TrajectorySet.from_sequences([[0, 1, 2], [2, 2]])
    >>> dmirl.discounted_feature_sums(trajs, Phi, gamma=0.5)   # psi = sum_t 0.5^t phi(s_t)
    array([[1.25, 0.75],
           [1.5 , 1.5 ]])
    """
    Phi = as_features(features, "features", keep_float32=True)
    Z = discounted_visitation(trajectories, Phi.shape[0], gamma)
    return visitation_feature_sums(Z, Phi)


def visitation_feature_sums(visitation: Any, features: FeaturesLike) -> np.ndarray:
    """``M = Z @ Phi`` for a discounted-visitation matrix Z, in float64.

    Parameters
    ----------
    visitation : (r, S) sparse matrix
        From :func:`discounted_visitation` (reuse one Z for the features and
        for the true scores ``Z @ R``).
    features : (S, k) array or sparse, float64 or float32

    Returns
    -------
    M : (r, k) float64 ndarray
        Only the visited states' rows of Phi are read, a block of columns at a
        time, so a float32 63,000-column pool is never copied or upcast whole.
    """
    Z = sp.csr_matrix(visitation)
    Phi = as_features(features, "features", keep_float32=True)
    if Z.shape[1] != Phi.shape[0]:
        raise ValueError(f"visitation: has {Z.shape[1]} columns (states), but features "
                         f"has {Phi.shape[0]} rows")
    visited = np.unique(Z.indices)
    Zv = Z[:, visited]
    if sp.issparse(Phi):
        return np.asarray((Zv @ Phi[visited]).toarray())
    return blocked_left_matmul(Zv, Phi, rows=visited)


def _sample_categorical(cum: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Row-wise inverse-CDF sampling: ``cum (n, A)`` cumulative rows, ``u (n,)``."""
    idx = (u[:, None] >= cum).sum(axis=1)
    out: np.ndarray = np.minimum(idx, cum.shape[1] - 1)
    return out


def rollout(mdp: TabularMDP, policy: str | np.ndarray, n: int, length: int,
            rng: np.random.Generator | int | None = None,
            start_states: np.ndarray | None = None) -> TrajectorySet:
    """Simulate n trajectories of ``length`` states each, vectorised over trajectories.

    Parameters
    ----------
    mdp : TabularMDP
    policy : "random", (S,) int array or (S, A) array
        ``"random"`` picks actions uniformly at random; an ``(S,)`` array is a
        deterministic policy; an ``(S, A)`` array a stochastic one.
    n : int
        Number of trajectories.
    length : int
        Number of states per trajectory (``length - 1`` transitions).
    rng : Generator, int or None
    start_states : (n,) int array, optional
        Start states; drawn from ``mdp.start`` when omitted.

    Returns
    -------
    TrajectorySet
        With actions (the action taken in every recorded state, the last one
        included) and ``n_states = mdp.n_states``.

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> mdp = dmirl.grid_mdp(3, 4, np.eye(12), gamma=0.9)
    >>> trajs = dmirl.rollout(mdp, "random", n=5, length=6, rng=0)
    >>> trajs
    TrajectorySet(n_trajectories=5, lengths=6, actions=yes)
    >>> trajs.lengths
    array([6, 6, 6, 6, 6])
    """
    rng = check_rng(rng)
    S, A = mdp.n_states, mdp.n_actions
    n, length = check_positive_int(n, "n"), check_positive_int(length, "length")
    if isinstance(policy, str):
        if policy != "random":
            raise ValueError(f"policy: the only named policy is 'random', got {policy!r}")
        kind, pol = "random", np.zeros(0, dtype=np.int64)  # pol unused
    else:
        kind, pol = as_policy(mdp, policy)
        if kind == "stoch":
            cum = np.cumsum(pol, axis=1)
            cum[:, -1] = 1.0
    if start_states is None:
        cum_start = np.cumsum(mdp.start)
        s = np.minimum(np.searchsorted(cum_start, rng.random(n) * cum_start[-1],
                                       side="right"), S - 1)
    else:
        s = as_int_array(start_states, "start_states", shape=(n,), low=0, high=S)
    states = np.empty((n, length), dtype=np.int64)
    actions = np.empty((n, length), dtype=np.int64)
    for t in range(length):
        states[:, t] = s
        if kind == "random":
            a = rng.integers(0, A, size=n)
        elif kind == "det":
            a = pol[s]
        else:
            a = _sample_categorical(cum[s], rng.random(n))
        actions[:, t] = a
        if t == length - 1:
            break
        if mdp.is_deterministic:
            s = mdp.next_state[a, s]
        else:
            # inverse CDF within each (s, a) row: exact for tiny probabilities
            s = sample_next_states(mdp, s, a, rng.random(n))
    return TrajectorySet(states.ravel(), np.arange(n + 1) * length, actions.ravel(), S)
