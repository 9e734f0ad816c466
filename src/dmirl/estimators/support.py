"""LASSO variants that choose a support and refit on it: relaxed, adaptive, stable.

The DM-IRL LASSO (docs/design.md, "The method") picks about ``r`` of ``k >> r``
features and shrinks their weights. When the features it picks do not mean the
same on the states a policy acts in (Fig. 2c: learn on the left half, act on
the right), both the choice and the shrinkage matter. The literature's remedies,
each a small estimator with the :class:`~dmirl.DMIRL` conventions (``M (r, k)``
in, ``coef_`` in the original units, ``feature_scale`` a divisor of ``M``'s
columns measured from ``Phi``):

* :class:`RelaxedLasso` -- the LASSO's support, then least squares on it
  (Meinshausen 2007, "Relaxed Lasso"; ``relax`` mixes the two fits);
* :class:`AdaptiveLasso` -- the LASSO with per-feature penalties
  ``alpha / |b_j|^gamma`` from an initial ridge fit ``b`` (Zou 2006), solved as
  the plain LASSO on columns multiplied by ``|b_j|^gamma``;
* :class:`StabilitySelection` -- the features the LASSO picks on at least a
  ``threshold`` share of random half-samples of the trajectories (Meinshausen
  and Buehlmann 2010; randomised column weights with ``weakness < 1``), then
  least squares on them;
* :class:`GroupLasso` -- a penalty ``alpha sum_g sqrt(p_g) ||w_g||_2`` over
  groups of features (e.g. the expanded pool's families and regions, Yuan and
  Lin 2006), which selects whole groups instead of single columns.
"""

from __future__ import annotations

import numbers
import warnings
from typing import Any

import numpy as np
from sklearn.base import BaseEstimator

from .._typing import ArrayLike
from .._validation import InstanceOf, Interval, Options, check_rng
from ..linalg import numerical_rank, single_threaded_blas
from ..scaling import FeatureScaler
from .base import (
    ParameterConstraintsMixin,
    ScoreRegressorMixin,
    column_divisor,
    fit_context,
    validate_scored,
)
from .dmirl import DMIRL, DMIRLCV, ZeroWeightsWarning, _min_norm_lstsq
from .enet import ridge_dual
from .lasso import LassoConvergenceWarning

__all__ = ["AdaptiveLasso", "GroupLasso", "RelaxedLasso", "StabilitySelection"]

_SCALE = [Options("max", "none"), "array-like",
          InstanceOf(FeatureScaler, "a fitted FeatureScaler")]


def _lasso_coef(Ms: np.ndarray, v: np.ndarray, alpha: float | str, tol: float,
                max_iter: int) -> tuple[np.ndarray, float]:
    """LASSO weights on already scaled columns (``feature_scale="none"``), quietly."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZeroWeightsWarning)
        warnings.simplefilter("ignore", LassoConvergenceWarning)
        if alpha == "cv":
            est = DMIRLCV(method="lasso", feature_scale="none", tol=tol, max_iter=max_iter)
        else:
            est = DMIRL(method="lasso", alpha=float(alpha), feature_scale="none", tol=tol,
                        max_iter=max_iter, warn_rank=False)
        est.fit(Ms, v)
    return est.coef_, (est.alpha_ if alpha == "cv" else float(alpha))


def _refit(Ms: np.ndarray, v: np.ndarray, support: np.ndarray) -> np.ndarray:
    """(k,) minimum-norm least-squares weights on the columns ``support`` of ``Ms``."""
    u = np.zeros(Ms.shape[1])
    if support.size:
        u[support] = _min_norm_lstsq(Ms[:, support], v)
    return u


class _SupportBase(ParameterConstraintsMixin, ScoreRegressorMixin, BaseEstimator):
    method = "lasso"

    def _finish(self, M: np.ndarray, v: np.ndarray, u: np.ndarray, scale: np.ndarray,
                support: ArrayLike) -> Any:
        self.coef_ = u / scale
        self.scale_ = scale
        self.support_ = np.asarray(support, dtype=np.int64)
        self.residual_ = float(np.abs(M @ self.coef_ - v).max())
        self.rank_ = numerical_rank(M / scale)
        return self


class RelaxedLasso(_SupportBase):
    """The LASSO's support, refitted by least squares (Meinshausen 2007).

    ``w = relax * w_LS(A) + (1 - relax) * w_lasso`` with ``A`` the LASSO's
    support and ``w_LS(A)`` the minimum-norm least-squares fit of the scores on
    the columns ``A`` (on the scaled features). ``relax = 1`` removes the
    LASSO's shrinkage entirely; ``relax = 0`` is the LASSO.

    Parameters
    ----------
    alpha : float or "cv"
        The LASSO's penalty (as in :class:`~dmirl.DMIRL`), or chosen by 5-fold
        cross-validation of the LASSO on the scores (:class:`~dmirl.DMIRLCV`).
    relax : float in [0, 1]
    feature_scale : "max", "none", (k,) array or FeatureScaler
        As in :class:`~dmirl.DMIRL` (an array from ``Phi`` is the better choice).
    tol, max_iter
        Of the LASSO solver.

    Attributes
    ----------
    coef_ : (k,) ndarray
    support_ : (m,) int ndarray
        The LASSO's non-zero features.
    alpha_ : float
        The penalty used.
    scale_, residual_, rank_
        As in :class:`~dmirl.DMIRL`.
    """

    _parameter_constraints = {
        "alpha": [Interval(numbers.Real, 0, None, closed="neither"), Options("cv")],
        "relax": [Interval(numbers.Real, 0, 1, closed="both")],
        "feature_scale": _SCALE,
        "tol": [Interval(numbers.Real, 0, None, closed="neither")],
        "max_iter": [Interval(numbers.Integral, 1, None)],
    }

    def __init__(self, alpha: float | str = 1e-3, relax: float = 1.0, feature_scale: Any = "max",
                 tol: float = 1e-6, max_iter: int = 1000):
        self.alpha = alpha
        self.relax = relax
        self.feature_scale = feature_scale
        self.tol = tol
        self.max_iter = max_iter

    @fit_context
    def fit(self, X: Any, y: ArrayLike) -> Any:
        """Fit to ``M = X (r, k)`` and scores ``y (r,)``; returns self."""
        M, v = validate_scored(self, X, y)
        scale = column_divisor(self.feature_scale, M)
        Ms = M / scale
        u_lasso, self.alpha_ = _lasso_coef(Ms, v, self.alpha, self.tol, self.max_iter)
        support = np.flatnonzero(u_lasso)
        relax = float(self.relax)
        u = relax * _refit(Ms, v, support) + (1.0 - relax) * u_lasso
        return self._finish(M, v, u, scale, support)


class AdaptiveLasso(_SupportBase):
    """The adaptive LASSO: penalty ``alpha sum_j |w_j| / |b_j|^gamma`` (Zou 2006).

    ``b`` is an initial ridge fit on the scaled features with alpha by exact
    leave-one-out (:class:`~dmirl.DMIRLCV`), normalised to ``max |b_j| = 1``, so
    features the dense fit relies on are penalised least. Solved as the plain
    LASSO on the columns ``(M / s)_j |b_j|^gamma``.

    Parameters
    ----------
    alpha : float or "cv"
        The LASSO's penalty on the reweighted columns, or 5-fold cross-validated.
    gamma : float > 0
        Power of the initial weights.
    refit : bool
        Refit least squares on the support (a relaxed adaptive LASSO).
    feature_scale, tol, max_iter
        As in :class:`RelaxedLasso`.

    Attributes
    ----------
    coef_, support_, alpha_, scale_, residual_, rank_
        As in :class:`RelaxedLasso`.
    penalty_weights_ : (k,) ndarray
        ``|b_j|^gamma``: the column multipliers (0: never selected).
    """

    _parameter_constraints = {
        "alpha": [Interval(numbers.Real, 0, None, closed="neither"), Options("cv")],
        "gamma": [Interval(numbers.Real, 0, None, closed="neither")],
        "refit": ["boolean"],
        "feature_scale": _SCALE,
        "tol": [Interval(numbers.Real, 0, None, closed="neither")],
        "max_iter": [Interval(numbers.Integral, 1, None)],
    }

    def __init__(self, alpha: float | str = 1e-3, gamma: float = 1.0, refit: bool = False,
                 feature_scale: Any = "max", tol: float = 1e-6, max_iter: int = 1000):
        self.alpha = alpha
        self.gamma = gamma
        self.refit = refit
        self.feature_scale = feature_scale
        self.tol = tol
        self.max_iter = max_iter

    @fit_context
    def fit(self, X: Any, y: ArrayLike) -> Any:
        """Fit to ``M = X (r, k)`` and scores ``y (r,)``; returns self."""
        M, v = validate_scored(self, X, y)
        scale = column_divisor(self.feature_scale, M)
        Ms = M / scale
        if M.shape[0] >= 2:
            b = DMIRLCV(method="ridge", feature_scale="none").fit(Ms, v).coef_
        else:
            b = ridge_dual(Ms, v, 1e-3)
        top = np.abs(b).max()
        a = (np.abs(b) / top) ** float(self.gamma) if top > 0 else np.ones_like(b)
        self.penalty_weights_ = a
        u_w, self.alpha_ = _lasso_coef(Ms * a, v, self.alpha, self.tol, self.max_iter)
        u = u_w * a
        support = np.flatnonzero(u)
        if self.refit:
            u = _refit(Ms, v, support)
        return self._finish(M, v, u, scale, support)


class StabilitySelection(_SupportBase):
    """Stability selection with the LASSO, then least squares on the stable features.

    For each of ``n_subsamples`` random subsets of ``fraction * r`` trajectories
    the LASSO at ``alpha`` is fitted on the scaled features, each column first
    multiplied by a random factor in ``[weakness, 1]`` (the randomised LASSO;
    ``weakness = 1``: none); a feature's selection frequency is the share of
    fits that give it a non-zero weight. The features with frequency >=
    ``threshold`` (at most ``max_features``, the most frequent first, default
    ``r - 1``) are refitted by minimum-norm least squares (Meinshausen and
    Buehlmann 2010).

    Parameters
    ----------
    alpha : float
    n_subsamples : int
    fraction : float in (0, 1)
    threshold : float in (0, 1]
    weakness : float in (0, 1]
    max_features : int or None
    feature_scale, tol, max_iter
        As in :class:`RelaxedLasso`.
    rng : int, Generator or None
        Draws the subsets and the random column factors.

    Attributes
    ----------
    coef_, support_, scale_, residual_, rank_
        As in :class:`RelaxedLasso` (``support_``: the stable features).
    frequency_ : (k,) ndarray
        Selection frequency of every feature.
    """

    _parameter_constraints = {
        "alpha": [Interval(numbers.Real, 0, None, closed="neither")],
        "n_subsamples": [Interval(numbers.Integral, 1, None)],
        "fraction": [Interval(numbers.Real, 0, 1, closed="neither")],
        "threshold": [Interval(numbers.Real, 0, 1, closed="right")],
        "weakness": [Interval(numbers.Real, 0, 1, closed="right")],
        "max_features": [Interval(numbers.Integral, 1, None), None],
        "feature_scale": _SCALE,
        "tol": [Interval(numbers.Real, 0, None, closed="neither")],
        "max_iter": [Interval(numbers.Integral, 1, None)],
        "rng": [InstanceOf(np.random.Generator, "a numpy.random.Generator"),
                Interval(numbers.Integral, 0, None), None],
    }

    def __init__(self, alpha: float | str = 1e-3, n_subsamples: int = 100,
                 fraction: float = 0.5, threshold: float = 0.6, weakness: float = 1.0,
                 max_features: int | None = None, feature_scale: Any = "max",
                 tol: float = 1e-6, max_iter: int = 1000, rng: Any = None):
        self.alpha = alpha
        self.n_subsamples = n_subsamples
        self.fraction = fraction
        self.threshold = threshold
        self.weakness = weakness
        self.max_features = max_features
        self.feature_scale = feature_scale
        self.tol = tol
        self.max_iter = max_iter
        self.rng = rng

    @fit_context
    def fit(self, X: Any, y: ArrayLike) -> Any:
        """Fit to ``M = X (r, k)`` and scores ``y (r,)``; returns self."""
        M, v = validate_scored(self, X, y)
        r, k = M.shape
        if r < 2:
            raise ValueError("M: stability selection needs at least 2 trajectories (rows)")
        scale = column_divisor(self.feature_scale, M)
        Ms = M / scale
        rng = check_rng(self.rng)
        m = min(r - 1, max(1, int(round(float(self.fraction) * r))))
        counts = np.zeros(k)
        weak = float(self.weakness)
        for _ in range(int(self.n_subsamples)):
            rows = np.sort(rng.choice(r, size=m, replace=False))
            a = rng.uniform(weak, 1.0, size=k) if weak < 1 else 1.0
            u, _ = _lasso_coef(Ms[rows] * a, v[rows], self.alpha, self.tol, self.max_iter)
            counts += u != 0
        freq = counts / int(self.n_subsamples)
        self.frequency_ = freq
        cap = r - 1 if self.max_features is None else int(self.max_features)
        stable = np.flatnonzero(freq >= float(self.threshold))
        if stable.size > cap:
            stable = np.sort(stable[np.argsort(-freq[stable], kind="stable")[:cap]])
        if stable.size == 0:
            warnings.warn(f"no feature reaches the selection frequency {self.threshold:g} "
                          f"(the largest is {freq.max():.3g}): every weight is zero",
                          ZeroWeightsWarning, stacklevel=3)
        return self._finish(M, v, _refit(Ms, v, stable), scale, stable)


class GroupLasso(_SupportBase):
    """``min_w (1 / 2r) ||M w - v||^2 + alpha sum_g sqrt(p_g) ||w_g||_2`` (Yuan and Lin 2006).

    Solved by accelerated proximal gradient (FISTA) on the scaled features: the
    proximal step shrinks every group's weight vector towards 0 by its norm
    (block soft-thresholding), so a group is in or out as a whole. Stops when
    the largest change of a weight is below ``tol`` times the largest weight.

    Parameters
    ----------
    groups : (k,) int array
        Group label of every feature (any integers).
    alpha : float > 0
    refit : bool
        Refit least squares on the selected features (at most ``r - 1``, those
        of the largest-norm groups first).
    feature_scale, tol, max_iter
        As in :class:`RelaxedLasso` (``max_iter``: proximal-gradient steps).

    Attributes
    ----------
    coef_, support_, scale_, residual_, rank_
        As in :class:`RelaxedLasso`.
    selected_groups_ : (m,) ndarray
        Labels of the groups with non-zero weights.
    n_iter_ : int
    """

    _parameter_constraints = {
        "groups": ["array-like"],
        "alpha": [Interval(numbers.Real, 0, None, closed="neither")],
        "refit": ["boolean"],
        "feature_scale": _SCALE,
        "tol": [Interval(numbers.Real, 0, None, closed="neither")],
        "max_iter": [Interval(numbers.Integral, 1, None)],
    }

    def __init__(self, groups: ArrayLike, alpha: float = 1e-3, refit: bool = False,
                 feature_scale: Any = "max", tol: float = 1e-6, max_iter: int = 5000):
        self.groups = groups
        self.alpha = alpha
        self.refit = refit
        self.feature_scale = feature_scale
        self.tol = tol
        self.max_iter = max_iter

    @fit_context
    def fit(self, X: Any, y: ArrayLike) -> Any:
        """Fit to ``M = X (r, k)`` and scores ``y (r,)``; returns self."""
        M, v = validate_scored(self, X, y)
        r, k = M.shape
        labels = np.asarray(self.groups).ravel()
        if labels.shape != (k,):
            raise ValueError(f"groups: expected one label per feature ({k}), got "
                             f"{labels.size}")
        _, g = np.unique(labels, return_inverse=True)
        n_groups = int(g.max()) + 1
        thresh = float(self.alpha) * np.sqrt(np.bincount(g, minlength=n_groups))
        scale = column_divisor(self.feature_scale, M)
        Ms = M / scale
        with single_threaded_blas():  # tiny BLAS calls: threads only contend
            step = r / max(np.linalg.norm(Ms, 2) ** 2, 1e-300)
            u = np.zeros(k)
            z, t = u.copy(), 1.0
            it = 0
            while it < int(self.max_iter):
                it += 1
                grad = Ms.T @ (Ms @ z - v) / r
                x = z - step * grad
                norms = np.sqrt(np.bincount(g, weights=x * x, minlength=n_groups))
                shrink = np.maximum(0.0, 1.0 - step * thresh / np.maximum(norms, 1e-300))
                u_new = x * shrink[g]
                t_new = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * t * t))
                z = u_new + ((t - 1.0) / t_new) * (u_new - u)
                change = np.abs(u_new - u).max()
                u, t = u_new, t_new
                if change <= float(self.tol) * max(np.abs(u).max(), 1e-300):
                    break
        self.n_iter_ = it
        gnorm = np.sqrt(np.bincount(g, weights=u * u, minlength=n_groups))
        self.selected_groups_ = np.unique(labels[u != 0])
        support = np.flatnonzero(u)
        if self.refit:
            order = np.lexsort((support, -gnorm[g[support]]))
            support = np.sort(support[order][:max(1, r - 1)])
            u = _refit(Ms, v, support)
        return self._finish(M, v, u, scale, support)
