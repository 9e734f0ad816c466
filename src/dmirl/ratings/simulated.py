"""Simulated raters with human failure modes: "B-Pref for scores".

B-Pref (Lee et al. 2021, "B-Pref: Benchmarking preference-based reinforcement
learning", NeurIPS Datasets and Benchmarks) simulates *preference* teachers that
are myopic, skip queries, make mistakes and are noisy; :class:`SimulatedRater`
carries those modes over to *scores* of whole trajectories, on top of the
paper's judge (docs/design.md, "Scores and noise"). A rater's score of
trajectory ``tau`` is built in this order:

1. its own return ``u = sum_t g^t R(s_t)`` with the rater's discount ``g``
   (``rater_gamma``; ``g`` below the task's gamma is a *myopic* rater who
   looks at the start; with ``recency=True`` the weights are ``g^(T-1-t)``,
   B-Pref's myopic teacher, who remembers the end best);
2. an affine bias: ``offset + scale * u`` (a person's own origin and stretch
   of the scale; the model of :class:`dmirl.RaterDMIRL`);
3. Gaussian noise of sd ``noise_sd`` (B-Pref's "stochastic" teacher, on a score);
4. a *mistake* with probability ``mistake_prob``: the score is replaced by one
   drawn uniformly on the rater's range of scores (B-Pref's "mistake" teacher
   flips a preference; a score has no flip, so it is a random score);
5. quantisation into ``bins`` (as :func:`dmirl.ratings.quantise`), or the ECDF
   rating of Metz et al. (2025) (:func:`ecdf_rating`) with ``ecdf_levels``;
6. a *skip* (NaN: no score): with probability ``skip_prob``, or always when the
   true score is below ``skip_below`` (B-Pref's skip teacher passes on
   uninformative queries, whose returns are all below a threshold).

:func:`rate_panel` gives each item to ``k`` raters of a panel;
:func:`affine_panel` draws a panel with offsets ``N(0, offset_sd^2)`` and scales
log-uniform on a range.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

from .._typing import ArrayLike, RNGLike
from .._validation import as_float_array, check_gamma, check_positive_int, check_rng
from ..trajectories import TrajectoriesLike
from .synthetic import _covered_by_reward, quantise

__all__ = ["SimulatedRater", "affine_panel", "ecdf_rating", "rate_panel"]


def ecdf_rating(scores: ArrayLike, reference: ArrayLike, levels: int) -> np.ndarray:
    """Ratings ``1 .. levels`` from the empirical CDF of reference scores.

    Metz et al. (2025), "Reward learning from multiple feedback types" (ICLR):
    a rating is the bin of the ECDF of the optimality gaps over a reference set
    of segments. A gap is the optimal return minus the return, a decreasing map,
    so binning the ECDF of the returns gives the same ratings with the order
    reversed back: ``rating = clip(ceil(levels * F(score)), 1, levels)`` with
    ``F(x) = #{reference <= x} / n``. On the reference itself the ratings are
    (up to ties) uniform over the levels.

    Parameters
    ----------
    scores : (r,) array
    reference : (n,) array
        Scores of the reference set (the rater's experience).
    levels : int >= 1

    Returns
    -------
    (r,) float ndarray of integers in ``[1, levels]``
    """
    v = as_float_array(scores, "scores", ndim=1)
    ref = np.sort(as_float_array(reference, "reference", ndim=1))
    if ref.size == 0:
        raise ValueError("reference: needs at least one score")
    levels = check_positive_int(levels, "levels")
    F = np.searchsorted(ref, v, side="right") / ref.size
    return np.clip(np.ceil(levels * F), 1, levels).astype(np.float64)


def _prob(x, name):
    if isinstance(x, bool) or not isinstance(x, numbers.Real) or not 0 <= float(x) <= 1:
        raise ValueError(f"{name}: must be a probability in [0, 1], got {x!r}")
    return float(x)


def _finite(x, name, positive=False, allow_none=False):
    if x is None and allow_none:
        return None
    if isinstance(x, bool) or not isinstance(x, numbers.Real) or not np.isfinite(float(x)) \
            or (positive and float(x) <= 0) \
            or (not positive and name.endswith("_sd") and float(x) < 0):
        need = "> 0" if positive else (">= 0" if name.endswith("_sd") else "finite")
        raise ValueError(f"{name}: must be a number {need}, got {x!r}")
    return float(x)


@dataclass(frozen=True, eq=False)
class SimulatedRater:
    """A simulated person who scores trajectories (see the module docstring).

    Parameters
    ----------
    reward : (S,) array
        The true state reward.
    gamma : float
        The task's discount (the true score is ``sum_t gamma^t R(s_t)``).
    offset, scale : float
        Affine bias ``offset + scale * u`` (``scale > 0``).
    rater_gamma : float or None
        The rater's own discount (None: ``gamma``).
    recency : bool
        Weights ``rater_gamma^(T-1-t)`` (remembers the end) instead of ``^t``.
    noise_sd : float >= 0
    mistake_prob : float in [0, 1]
    skip_prob : float in [0, 1]
    skip_below : float or None
        Skip every trajectory whose *true* score is below this.
    bins : int or None
        Quantise into this many bins on ``[low, high]``.
    ecdf_levels : int or None
        Rate ``1 .. ecdf_levels`` by :func:`ecdf_rating` against ``reference``
        (exclusive with ``bins``).
    low, high : float or None
        The rater's score range (for mistakes and bins); default: the range of
        the scores of the call.
    reference : (n,) array or None
        True scores of the rater's reference set for ``ecdf_levels`` (default:
        the true scores of the call, mapped like the rater's own).
    """

    reward: np.ndarray
    gamma: float
    offset: float = 0.0
    scale: float = 1.0
    rater_gamma: float | None = None
    recency: bool = False
    noise_sd: float = 0.0
    mistake_prob: float = 0.0
    skip_prob: float = 0.0
    skip_below: float | None = None
    bins: int | None = None
    ecdf_levels: int | None = None
    low: float | None = None
    high: float | None = None
    reference: np.ndarray | None = None

    def __post_init__(self):
        R = as_float_array(self.reward, "reward", ndim=1).copy()
        R.setflags(write=False)
        set_ = object.__setattr__
        set_(self, "reward", R)
        set_(self, "gamma", check_gamma(self.gamma, allow_one=True))
        if self.rater_gamma is not None:
            set_(self, "rater_gamma", check_gamma(self.rater_gamma, "rater_gamma",
                                                  allow_one=True))
        set_(self, "offset", _finite(self.offset, "offset"))
        set_(self, "scale", _finite(self.scale, "scale", positive=True))
        set_(self, "noise_sd", _finite(self.noise_sd, "noise_sd"))
        set_(self, "mistake_prob", _prob(self.mistake_prob, "mistake_prob"))
        set_(self, "skip_prob", _prob(self.skip_prob, "skip_prob"))
        set_(self, "skip_below", _finite(self.skip_below, "skip_below", allow_none=True))
        set_(self, "low", _finite(self.low, "low", allow_none=True))
        set_(self, "high", _finite(self.high, "high", allow_none=True))
        if self.bins is not None:
            set_(self, "bins", check_positive_int(self.bins, "bins"))
        if self.ecdf_levels is not None:
            set_(self, "ecdf_levels", check_positive_int(self.ecdf_levels, "ecdf_levels"))
            if self.bins is not None:
                raise ValueError("bins, ecdf_levels: give one of them (a rater either "
                                 "rounds its score or rates it by its ECDF)")
        if self.reference is not None:
            ref = as_float_array(self.reference, "reference", ndim=1).copy()
            ref.setflags(write=False)
            set_(self, "reference", ref)
        if self.low is not None and self.high is not None and self.low > self.high:
            raise ValueError(f"low, high: need low <= high, got {self.low} > {self.high}")

    def true_scores(self, trajectories: TrajectoriesLike) -> np.ndarray:
        """(r,) the task's noise-free discounted scores ``sum_t gamma^t R(s_t)``."""
        return self._returns(trajectories, self.gamma, False)

    def _returns(self, trajectories, g, recency):
        traj = _covered_by_reward(trajectories, self.reward.shape[0])
        t = traj.time_index().astype(np.float64)
        idx = traj.trajectory_index()
        if recency:
            t = np.diff(traj.offsets)[idx] - 1.0 - t
        weights = g ** t
        return np.bincount(idx, weights * self.reward[traj.states], minlength=len(traj))

    def score(self, trajectories: TrajectoriesLike, rng: RNGLike = None) -> np.ndarray:
        """(r,) the rater's scores, NaN where it skipped.

        Every random choice comes from ``rng`` (a Generator, an int seed or None),
        drawn in a fixed order, so a seed gives the same scores.
        """
        rng = check_rng(rng)
        true = self.true_scores(trajectories)
        g = self.gamma if self.rater_gamma is None else self.rater_gamma
        own = true if (g == self.gamma and not self.recency) else \
            self._returns(trajectories, g, self.recency)
        v = self.offset + self.scale * own
        r = v.size
        noise = rng.normal(0.0, 1.0, r)
        mistake = rng.random(r) < self.mistake_prob
        skip = rng.random(r) < self.skip_prob
        random_score = rng.random(r)
        v = v + self.noise_sd * noise
        lo = float(v.min()) if self.low is None else self.low
        hi = float(v.max()) if self.high is None else self.high
        v = np.where(mistake, lo + (hi - lo) * random_score, v)
        if self.bins is not None:
            v = quantise(v, self.bins, lo, hi)
        elif self.ecdf_levels is not None:
            ref = own if self.reference is None else self.reference
            v = ecdf_rating(v, self.offset + self.scale * ref, self.ecdf_levels)
        if self.skip_below is not None:
            skip = skip | (true < self.skip_below)
        return np.where(skip, np.nan, v)


def affine_panel(reward: ArrayLike, gamma: float, n: int, offset_sd: float = 1.0,
                 scale_range: tuple = (0.5, 2.0), rng: RNGLike = None,
                 **kwargs) -> list:
    """``n`` raters with offsets ``N(0, offset_sd^2)`` and scales log-uniform on a range.

    Parameters
    ----------
    reward : (S,) array
    gamma : float
    n : int >= 1
    offset_sd : float >= 0
    scale_range : (lo, hi) with 0 < lo <= hi
    rng : Generator, int or None
    **kwargs
        Every other :class:`SimulatedRater` field, shared by the panel.

    Returns
    -------
    list of SimulatedRater
    """
    n = check_positive_int(n, "n")
    rng = check_rng(rng)
    offset_sd = _finite(offset_sd, "offset_sd")
    lo, hi = (float(x) for x in scale_range)
    if not (0 < lo <= hi and np.isfinite(hi)):
        raise ValueError(f"scale_range: need 0 < lo <= hi, got {scale_range!r}")
    offsets = rng.normal(0.0, offset_sd, n)
    scales = np.exp(rng.uniform(np.log(lo), np.log(hi), n))
    return [SimulatedRater(np.asarray(reward), gamma, offset=float(a), scale=float(b), **kwargs)
            for a, b in zip(offsets, scales)]


def rate_panel(trajectories: TrajectoriesLike, raters, k: int = 1, rng: RNGLike = None):
    """Each trajectory scored by ``k`` distinct raters drawn from ``raters``.

    Parameters
    ----------
    trajectories : TrajectorySet, (r, T) int array or list of 1-D int arrays
    raters : sequence of SimulatedRater (or anything with ``score(traj, rng)``)
    k : int, 1 <= k <= len(raters)
    rng : Generator, int or None

    Returns
    -------
    items : (N,) int ndarray
        Index of the trajectory of every score.
    judges : (N,) int ndarray
        Index into ``raters`` of who gave it.
    scores : (N,) ndarray
        The scores; skipped ones are left out (so ``N <= k r``). Feed
        ``M[items], scores, judges=judges`` to :class:`dmirl.RaterDMIRL`.
    """
    raters = list(raters)
    if not raters:
        raise ValueError("raters: need at least one rater")
    k = check_positive_int(k, "k")
    if k > len(raters):
        raise ValueError(f"k: {k} raters per item, but the panel has {len(raters)}")
    rng = check_rng(rng)
    n_items = len(_covered_by_reward(trajectories, raters[0].reward.shape[0]))
    # who rates what: k distinct raters per item, by a random permutation per item
    choice = np.argsort(rng.random((n_items, len(raters))), axis=1)[:, :k]
    seeds = rng.integers(0, 2 ** 63, len(raters))
    all_scores = np.stack([rater.score(trajectories, np.random.default_rng(s))
                           for rater, s in zip(raters, seeds)])  # (n_raters, r)
    items = np.repeat(np.arange(n_items), k)
    judges = choice.ravel()
    scores = all_scores[judges, items]
    keep = np.isfinite(scores)
    return items[keep], judges[keep], scores[keep]
