"""Synthetic judges: true discounted scores, noise and quantisation (SPEC §2).

A judge sees a whole trajectory and gives it one number. The synthetic expert
of the paper scores ``v_true_i = sum_t gamma^t R_true(s_t)`` and then
corrupts it; :class:`SyntheticJudge` bundles the corruption settings so that
experiments can describe a judge as data.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._validation import as_float_array, check_gamma, check_rng
from .trajectories import as_trajectory_set, discounted_visitation

__all__ = [
    "SyntheticJudge",
    "gaussian_noise",
    "multiplicative_noise",
    "quantise",
    "true_scores",
]


def true_scores(trajectories, reward, gamma: float) -> np.ndarray:
    """Noise-free scores ``v_i = sum_t gamma^t R(s_t(tau_i))`` (SPEC §2).

    Parameters
    ----------
    trajectories : TrajectorySet, (r, T) int array or list of 1-D int arrays
    reward : (S,) array
        The judge's (true) state reward.
    gamma : float in [0, 1]

    Returns
    -------
    v : (r,) ndarray
    """
    R = as_float_array(reward, "reward", ndim=1)
    Z = discounted_visitation(trajectories, R.shape[0], gamma)
    return np.asarray(Z @ R).ravel()


def multiplicative_noise(scores, eta: float, rng=None) -> np.ndarray:
    """``v = v_true + 0.5 * U * v_true`` with ``U ~ Uniform(-eta, eta)`` (SPEC §2).

    So ``|v - v_true| <= 0.5 * eta * |v_true|``; eta in {0, .25, .5, 1, 2} in
    the paper's figures.

    Parameters
    ----------
    scores : (r,) array
        True scores.
    eta : float >= 0
    rng : Generator, int or None

    Returns
    -------
    (r,) ndarray (a new array)
    """
    v = as_float_array(scores, "scores", ndim=1)
    eta = _nonneg(eta, "eta")
    rng = check_rng(rng)
    U = rng.uniform(-eta, eta, size=v.shape) if eta > 0 else np.zeros_like(v)
    return v + 0.5 * U * v


def gaussian_noise(scores, sigma: float, rng=None) -> np.ndarray:
    """Additive Gaussian noise ``v = v_true + N(0, sigma^2)`` (an extra judge).

    Returns a new (r,) array.
    """
    v = as_float_array(scores, "scores", ndim=1)
    sigma = _nonneg(sigma, "sigma")
    rng = check_rng(rng)
    return v + (rng.normal(0.0, sigma, size=v.shape) if sigma > 0 else 0.0)


def quantise(scores, bins: int, low: float | None = None,
             high: float | None = None) -> np.ndarray:
    """Round scores into ``bins`` evenly spaced bins on ``[low, high]`` (SPEC §2).

    Each value is replaced by the centre of its bin; values outside the range
    are clipped into the first or last bin. The error is at most half a bin
    width ``(high - low) / (2 * bins)`` for values inside the range.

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
    """
    v = as_float_array(scores, "scores", ndim=1)
    if isinstance(bins, bool) or not isinstance(bins, (int, np.integer)) or bins < 1:
        raise ValueError(f"bins: must be a positive integer, got {bins!r}")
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


@dataclass(frozen=True)
class SyntheticJudge:
    """A synthetic expert that scores trajectories with a hidden reward (SPEC §2).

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
    bins : int or None
        Quantise into this many bins on ``[low, high]`` when given.
    low, high : float or None
        Bin range (default: the range of the scores being quantised).

    Noise is applied before quantisation, as a judge who rounds its noisy
    impression.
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
        _nonneg(self.eta, "eta")
        _nonneg(self.sigma, "sigma")

    def true_scores(self, trajectories) -> np.ndarray:
        """(r,) noise-free discounted scores."""
        return true_scores(trajectories, self.reward, self.gamma)

    def score(self, trajectories, rng=None) -> np.ndarray:
        """(r,) scores as this judge gives them (noisy, possibly quantised)."""
        rng = check_rng(rng)
        v = self.true_scores(as_trajectory_set(trajectories, n_states=self.reward.size))
        if self.eta > 0:
            v = multiplicative_noise(v, self.eta, rng)
        if self.sigma > 0:
            v = gaussian_noise(v, self.sigma, rng)
        if self.bins is not None:
            v = quantise(v, self.bins, self.low, self.high)
        return v
