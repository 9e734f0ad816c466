"""Episodes of any environment with their discounted feature sums (numpy only).

:class:`EpisodeSet` is what :func:`dmirl.integrations.gym.collect` and the
``imitation`` readers return: per-step observations (discrete or continuous),
actions, the environment's rewards, the features ``phi(o_t)`` of every
observation and ``psi(tau) = sum_t gamma^t phi(o_t)`` (docs/design.md,
"Conventions"). DM-IRL needs
only ``psi`` and one score per episode, so ``DMIRL().fit(episodes.psi,
scores)`` works unchanged on continuous tasks.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._validation import check_gamma, describe_indices

__all__ = ["EpisodeSet", "features_of", "raw_features"]


def _ro(a, dtype=None):
    a = np.array(a, dtype=dtype, copy=True)
    a.setflags(write=False)
    return a


def raw_features(obs) -> np.ndarray:
    """The observation itself as features, flattened: ``phi(o) = o`` (k = its size).

    The plainest ``feature_fn`` for Box observations (CartPole's position, velocity,
    angle and angular velocity), as ``module:attr``:
    ``dmirl.integrations.episodes:raw_features``.
    """
    return np.asarray(obs, dtype=np.float64).ravel()


def features_of(feature_fn, observations, where: str = "") -> np.ndarray:
    """``phi(o)`` of each observation as an ``(n, k)`` float64 array, validated.

    Parameters
    ----------
    feature_fn : callable
        ``feature_fn(obs) -> (k,)`` array-like of finite numbers.
    observations : sequence of n observations
    where : str
        Appended to error messages (for example "in episode 3").

    Raises
    ------
    TypeError, ValueError
        Naming ``feature_fn``, the step and the problem: not callable, not
        numeric, not 1-D, a changing length, non-finite values.
    """
    if not callable(feature_fn):
        raise TypeError(f"feature_fn: expected a callable obs -> (k,) array, got "
                        f"{type(feature_fn).__name__}")
    rows = []
    k = None
    for t, obs in enumerate(observations):
        try:
            phi = np.asarray(feature_fn(obs), dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"feature_fn: did not return numbers at step {t}{where} "
                             f"({exc})") from None
        if phi.ndim != 1 or phi.size == 0:
            raise ValueError(f"feature_fn: must return a 1-D array of k >= 1 features, got "
                             f"shape {phi.shape} at step {t}{where}")
        if k is None:
            k = phi.size
        elif phi.size != k:
            raise ValueError(f"feature_fn: returned {phi.size} features at step {t}{where}, "
                             f"but {k} before")
        if not np.all(np.isfinite(phi)):
            raise ValueError(f"feature_fn: returned non-finite values at step {t}{where} "
                             f"({describe_indices(~np.isfinite(phi))})")
        rows.append(phi)
    if not rows:
        raise ValueError(f"observations: none to compute features of{where}")
    return np.stack(rows)


@dataclass(frozen=True, eq=False)
class EpisodeSet:
    """An immutable set of r episodes with per-step features and psi.

    Stored flat like :class:`dmirl.TrajectorySet`: episode i has the
    observations ``observations[offsets[i]:offsets[i+1]]`` (``T_i + 1`` of
    them: the reset observation and one after each of its ``T_i`` steps,
    the final one included) and the actions and rewards
    ``actions[action_offsets[i]:action_offsets[i+1]]`` (``T_i`` each), where
    ``action_offsets = offsets - arange(r + 1)``.

    Attributes
    ----------
    observations : ``(N, *obs_shape)`` ndarray, read-only
    offsets : (r + 1,) int64 ndarray, read-only
    features : (N, k) float64 ndarray, read-only
        ``phi(o)`` of every observation.
    gamma : float in [0, 1]
    actions : ``(N - r, *act_shape)`` ndarray or None, read-only
    rewards : (N - r,) float64 ndarray or None, read-only
        The environment's reward after each step.
    terminated, truncated : (r,) bool ndarray, read-only
        How each episode ended (both False: stopped by ``max_steps``).
    psi : (r, k) float64 ndarray, read-only (derived)
        ``psi_i = sum_t gamma^t phi(o_t)`` over the episode's observations,
        the final one included (docs/design.md, "Conventions"): the rows of ``M``.
    returns : (r,) float64 ndarray or None (derived)
        Discounted environment return ``sum_t gamma^t r_{t+1}``.
    """

    observations: np.ndarray
    offsets: np.ndarray
    features: np.ndarray
    gamma: float
    actions: np.ndarray | None = None
    rewards: np.ndarray | None = None
    terminated: np.ndarray | None = None
    truncated: np.ndarray | None = None
    psi: np.ndarray = field(init=False)
    returns: np.ndarray | None = field(init=False)

    def __post_init__(self):
        g = check_gamma(self.gamma, allow_one=True)
        obs = np.asarray(self.observations)
        off = np.asarray(self.offsets)
        if off.ndim != 1 or off.size < 2 or not np.issubdtype(off.dtype, np.integer):
            raise ValueError("offsets: expected a 1-D int array of r + 1 >= 2 positions")
        lengths = np.diff(off)
        if off[0] != 0 or off[-1] != len(obs) or np.any(lengths < 1):
            raise ValueError(f"offsets: must rise from 0 to len(observations) = {len(obs)} "
                             "with at least one observation per episode")
        r, N = off.size - 1, len(obs)
        F = np.asarray(self.features, dtype=np.float64)
        if F.ndim != 2 or F.shape[0] != N or F.shape[1] < 1:
            raise ValueError(f"features: expected shape ({N}, k), got {F.shape}")
        if not np.all(np.isfinite(F)):
            raise ValueError("features: contains non-finite values")
        n_steps = N - r
        for name in ("actions", "rewards"):
            val = getattr(self, name)
            if val is not None and len(val) != n_steps:
                raise ValueError(f"{name}: expected {n_steps} entries (one per step), "
                                 f"got {len(val)}")
        flags = {}
        for name in ("terminated", "truncated"):
            val = getattr(self, name)
            val = np.zeros(r, dtype=bool) if val is None else np.asarray(val, dtype=bool)
            if val.shape != (r,):
                raise ValueError(f"{name}: expected {r} flags, got shape {val.shape}")
            flags[name] = _ro(val)
        t = np.arange(N) - np.repeat(off[:-1], lengths)
        ep = np.repeat(np.arange(r), lengths)
        wts = g ** t.astype(np.float64)
        psi = np.zeros((r, F.shape[1]))
        np.add.at(psi, ep, F * wts[:, None])
        rets = None
        if self.rewards is not None:
            rw = np.asarray(self.rewards, dtype=np.float64)
            if rw.ndim != 1 or not np.all(np.isfinite(rw)):
                raise ValueError("rewards: expected a 1-D array of finite numbers")
            steps = lengths - 1
            ts = np.arange(n_steps) - np.repeat(np.cumsum(steps) - steps, steps)
            rets = np.bincount(np.repeat(np.arange(r), steps), weights=rw * g ** ts,
                               minlength=r)
            object.__setattr__(self, "rewards", _ro(rw))
        object.__setattr__(self, "gamma", g)
        object.__setattr__(self, "observations", _ro(obs))
        object.__setattr__(self, "offsets", _ro(off, np.int64))
        object.__setattr__(self, "features", _ro(F))
        if self.actions is not None:
            object.__setattr__(self, "actions", _ro(self.actions))
        object.__setattr__(self, "terminated", flags["terminated"])
        object.__setattr__(self, "truncated", flags["truncated"])
        object.__setattr__(self, "psi", _ro(psi))
        object.__setattr__(self, "returns", None if rets is None else _ro(rets))

    # -- views ---------------------------------------------------------------
    @property
    def n_episodes(self) -> int:
        return int(self.offsets.size - 1)

    def __len__(self) -> int:
        return self.n_episodes

    @property
    def lengths(self) -> np.ndarray:
        """(r,) observations per episode (steps + 1)."""
        return np.diff(self.offsets)

    @property
    def action_offsets(self) -> np.ndarray:
        """(r + 1,) start of each episode's actions and rewards."""
        return self.offsets - np.arange(self.offsets.size)

    def episode(self, i: int) -> dict:
        """Views of episode i: ``observations``, ``features``, ``actions``, ``rewards``."""
        r = self.n_episodes
        if not -r <= i < r:
            raise IndexError(f"episode index {i} out of range for {r} episodes")
        i = int(i) % r
        a, b = self.offsets[i], self.offsets[i + 1]
        c, d = self.action_offsets[i], self.action_offsets[i + 1]
        terminated, truncated = self.terminated, self.truncated
        assert terminated is not None and truncated is not None  # __post_init__ sets both
        return {"observations": self.observations[a:b], "features": self.features[a:b],
                "actions": None if self.actions is None else self.actions[c:d],
                "rewards": None if self.rewards is None else self.rewards[c:d],
                "terminated": bool(terminated[i]), "truncated": bool(truncated[i])}

    def to_trajectory_set(self, n_states: int | None = None):
        """A :class:`dmirl.TrajectorySet` of the observations, for discrete observation spaces.

        The episode's actions are attached with the last observation's action
        set to 0 (dmirl records an action in every state; there was none).
        """
        from ..trajectories import TrajectorySet

        obs = self.observations
        if obs.ndim != 1 or not np.issubdtype(obs.dtype, np.integer):
            raise ValueError("observations: a TrajectorySet needs integer (discrete) "
                             f"observations, got dtype {obs.dtype} and shape {obs.shape}")
        acts = None
        if self.actions is not None and self.actions.ndim == 1 and \
                np.issubdtype(self.actions.dtype, np.integer):
            acts = np.zeros(obs.size, dtype=np.int64)
            last = self.offsets[1:] - 1
            mask = np.ones(obs.size, dtype=bool)
            mask[last] = False
            acts[mask] = self.actions
        return TrajectorySet(obs, self.offsets, acts, n_states)

    def __repr__(self) -> str:
        L = self.lengths
        return (f"EpisodeSet(n_episodes={len(self)}, lengths={int(L.min())}..{int(L.max())}, "
                f"k={self.features.shape[1]}, gamma={self.gamma})")
