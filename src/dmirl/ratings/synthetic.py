"""Synthetic raters: true discounted scores, noise and quantisation.

A judge sees a whole trajectory and gives it one number. The synthetic expert
of the paper scores ``v_true_i = sum_t gamma^t R_true(s_t)`` and then
corrupts it; :class:`SyntheticJudge` bundles the corruption settings so that
experiments can describe a judge as data (docs/design.md, "Scores and noise").
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

from .._typing import ArrayLike, RNGLike
from .._validation import as_float_array, check_gamma, check_positive_int, check_rng
from ..trajectories import (
    TrajectoriesLike,
    TrajectorySet,
    as_trajectory_set,
    discounted_visitation,
)

__all__ = [
    "SyntheticJudge",
    "gaussian_noise",
    "multiplicative_noise",
    "quantise",
    "true_scores",
]


def true_scores(trajectories: TrajectoriesLike, reward: ArrayLike, gamma: float) -> np.ndarray:
    """Noise-free scores ``v_i = sum_t gamma^t R(s_t(tau_i))``.

    The synthetic expert's true score (docs/design.md, "Scores and noise").

    Parameters
    ----------
    trajectories : TrajectorySet, (r, T) int array or list of 1-D int arrays
    reward : (S,) array
        The judge's (true) state reward.
    gamma : float in [0, 1]

    Returns
    -------
    v : (r,) ndarray

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> trajs = dmirl.TrajectorySet.from_sequences([[0, 1, 2], [2, 2]])
    >>> dmirl.true_scores(trajs, [1.0, 0.0, 2.0], gamma=0.5)   # sum_t gamma^t R(s_t)
    array([1.5, 3. ])
    """
    R = as_float_array(reward, "reward", ndim=1)
    traj = _covered_by_reward(trajectories, R.shape[0])
    Z = discounted_visitation(traj, R.shape[0], gamma)
    return np.asarray(Z @ R).ravel()


def _covered_by_reward(trajectories: TrajectoriesLike, n_states: int) -> TrajectorySet:
    """The trajectories as a set, after checking that the reward covers every visited state.

    A reward shorter than the state space is the reward's fault, not the
    trajectories': the message names the reward's length.
    """
    traj = as_trajectory_set(trajectories)
    top = int(traj.states.max())
    if top >= n_states:
        raise ValueError(
            f"reward: has {n_states} entries (one per state), but the trajectories "
            f"visit state {top}; pass the reward of the state space the trajectories "
            f"come from" + (f" ({traj.n_states} states)" if traj.n_states else ""))
    return traj


def multiplicative_noise(scores: ArrayLike, eta: float, rng: RNGLike = None) -> np.ndarray:
    """``v = v_true + 0.5 * U * v_true`` with ``U ~ Uniform(-eta, eta)``.

    So ``|v - v_true| <= 0.5 * eta * |v_true|``; eta in {0, .25, .5, 1, 2} in
    the paper's figures (docs/design.md, "Scores and noise").

    Parameters
    ----------
    scores : (r,) array
        True scores.
    eta : float >= 0
    rng : Generator, int or None

    Returns
    -------
    (r,) ndarray (a new array)

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> v = dmirl.multiplicative_noise(np.array([10.0, -4.0]), eta=0.5, rng=0)
    >>> bool(np.all(np.abs(v - [10.0, -4.0]) <= 0.25 * np.abs([10.0, -4.0])))
    True
    """
    v = as_float_array(scores, "scores", ndim=1)
    eta = _nonneg(eta, "eta")
    rng = check_rng(rng)
    U = rng.uniform(-eta, eta, size=v.shape) if eta > 0 else np.zeros_like(v)
    return v + 0.5 * U * v


def gaussian_noise(scores: ArrayLike, sigma: float, rng: RNGLike = None) -> np.ndarray:
    """Additive Gaussian noise ``v = v_true + N(0, sigma^2)`` (an extra judge).

    Returns a new (r,) array.
    """
    v = as_float_array(scores, "scores", ndim=1)
    sigma = _nonneg(sigma, "sigma")
    rng = check_rng(rng)
    return v + (rng.normal(0.0, sigma, size=v.shape) if sigma > 0 else 0.0)


def quantise(scores: ArrayLike, bins: int, low: float | None = None,
             high: float | None = None) -> np.ndarray:
    """Round scores into ``bins`` evenly spaced bins on ``[low, high]``.

    Each value is replaced by the centre of its bin; values outside the range
    are clipped into the first or last bin. The error is at most half a bin
    width ``(high - low) / (2 * bins)`` for values inside the range
    (docs/design.md, "Scores and noise").

    Parameters
    ----------
    scores : (r,) array
    bins : int >= 1
    low, high : float, optional
        The bin range; by default the smallest and largest of ``scores`` (a
        judge who knows the range of the scores it gives). Experiments pass
        the range of all possible scores instead (docs/experiments.md).

    Returns
    -------
    (r,) ndarray of bin centres

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> dmirl.quantise([0.1, 2.4, 5.0, 9.9], bins=5, low=0, high=10)   # bin centres
    array([1., 3., 5., 9.])
    """
    v = as_float_array(scores, "scores", ndim=1)
    bins = check_positive_int(bins, "bins")
    lo = float(v.min()) if low is None else float(low)
    hi = float(v.max()) if high is None else float(high)
    if not (np.isfinite(lo) and np.isfinite(hi)) or hi < lo:
        raise ValueError(f"low, high: need a finite range with low <= high, got "
                         f"[{lo}, {hi}]")
    if hi == lo:
        return np.full_like(v, lo)
    width = (hi - lo) / bins
    idx = np.clip(np.floor((v - lo) / width), 0, bins - 1)
    return lo + (idx + 0.5) * width


def _nonneg(x, name):
    x = float(x)
    if not np.isfinite(x) or x < 0:
        raise ValueError(f"{name}: must be a finite number >= 0, got {x!r}")
    return x


@dataclass(frozen=True, eq=False)
class SyntheticJudge:
    """A synthetic expert that scores trajectories with a hidden reward.

    The paper's synthetic judge (docs/design.md, "Scores and noise").

    Parameters
    ----------
    reward : (S,) array
        The true state reward ``R_true``.
    gamma : float
        Discount of the scores.
    eta : float
        Multiplicative uniform noise level (0 = noise-free).
    sigma : float
        Additive Gaussian noise standard deviation (0 = none).
    bins : int >= 1 or None
        Quantise into this many bins on ``[low, high]`` when given.
    low, high : float or None
        Bin range (default: the range of the scores being quantised); finite,
        with ``low <= high`` when both are given.

    Noise is applied before quantisation, as a judge who rounds its noisy
    impression. Judges compare by identity (``eq=False``, as
    :class:`~dmirl.TrajectorySet`): the reward is an array.

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> R = np.array([1.0, 0.0, 2.0])
    >>> trajs = dmirl.TrajectorySet.from_sequences([[0, 1, 2], [2, 2]])
    >>> judge = dmirl.SyntheticJudge(R, gamma=0.5, eta=0.0)     # noiseless
    >>> judge.score(trajs, rng=0)                       # 1 + 0.5 * 0 + 0.25 * 2, 2 + 0.5 * 2
    array([1.5, 3. ])
    >>> noisy = dmirl.SyntheticJudge(R, gamma=0.5, eta=0.5).score(trajs, rng=0)
    >>> bool(np.all(np.abs(noisy - [1.5, 3.0]) <= 0.25 * np.array([1.5, 3.0])))
    True
    """

    reward: np.ndarray
    gamma: float
    eta: float = 0.0
    sigma: float = 0.0
    bins: int | None = None
    low: float | None = None
    high: float | None = None

    def __post_init__(self):
        R = as_float_array(self.reward, "reward", ndim=1).copy()
        R.setflags(write=False)
        object.__setattr__(self, "reward", R)
        object.__setattr__(self, "gamma", check_gamma(self.gamma, allow_one=True))
        object.__setattr__(self, "eta", _nonneg(self.eta, "eta"))
        object.__setattr__(self, "sigma", _nonneg(self.sigma, "sigma"))
        if self.bins is not None:
            object.__setattr__(self, "bins", check_positive_int(self.bins, "bins"))
        for name in ("low", "high"):
            val = getattr(self, name)
            if val is not None:
                if isinstance(val, bool) or not isinstance(val, numbers.Real) \
                        or not np.isfinite(float(val)):
                    raise ValueError(f"{name}: must be a finite number or None, got {val!r}")
                object.__setattr__(self, name, float(val))
        if self.low is not None and self.high is not None and self.low > self.high:
            raise ValueError(f"low, high: need low <= high, got low = {self.low}, "
                             f"high = {self.high}")

    def true_scores(self, trajectories: TrajectoriesLike) -> np.ndarray:
        """(r,) noise-free discounted scores."""
        return true_scores(trajectories, self.reward, self.gamma)

    def score(self, trajectories: TrajectoriesLike, rng: RNGLike = None) -> np.ndarray:
        """(r,) scores as this judge gives them (noisy, possibly quantised)."""
        rng = check_rng(rng)
        v = self.true_scores(trajectories)
        if self.eta > 0:
            v = multiplicative_noise(v, self.eta, rng)
        if self.sigma > 0:
            v = gaussian_noise(v, self.sigma, rng)
        if self.bins is not None:
            v = quantise(v, self.bins, self.low, self.high)
        return v
