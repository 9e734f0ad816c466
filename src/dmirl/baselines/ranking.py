"""An R4-style ranking loss: ordinal ratings fitted through a differentiable sort.

R4 (ICML 2026) learns a reward from ordinal ratings with a ranking loss built on
differentiable sorting. This is a numpy/scipy version of that idea on
discounted feature sums, not a port of R4's code: the predicted returns
``R = M w`` are standardised (``z = (R - mean R) / std R``: the loss is then
invariant to the scale and origin of ``w``) and soft-ranked by the pairwise
sigmoid relaxation (Qin, Liu and Li 2010, "A general approximation framework
for direct optimization of information retrieval measures")::

    rank_i = 1/2 + sum_j sigma((z_i - z_j) / T)        (ascending, 1 .. r)

which tends to the ordinary rank as the temperature ``T -> 0``. Ratings say
where an item belongs in the sorted order: class ``c`` owns ranks
``[n_0 + ... + n_{c-1} + 1, n_0 + ... + n_c]``, and the loss is the mean squared
distance of every soft rank to its class's interval (zero inside), divided by
``r^2`` (rank units). ``w`` minimises it by L-BFGS with the analytic gradient;
the scale is set from the scores' range afterwards
(:func:`dmirl.baselines._common.range_scale`).
"""

from __future__ import annotations

import numbers

import numpy as np
from scipy.special import expit
from sklearn.base import BaseEstimator

from .._validation import InstanceOf, Interval, Options
from ..estimators.base import (
    ParameterConstraintsMixin,
    ScoreRegressorMixin,
    fit_context,
    validate_scored,
)
from ..scaling import FeatureScaler
from ._common import fit_class_direction
from .ordinal import OrdinalConvergenceWarning, rating_classes

__all__ = ["RankingLoss", "rank_intervals", "ranking_loss", "soft_rank"]


def soft_rank(z, temperature):
    """``(r,)`` soft ranks ``1/2 + sum_j sigma((z_i - z_j) / T)`` of ``z (r,)`` (ascending)."""
    z = np.asarray(z, dtype=np.float64)
    return 0.5 + expit((z[:, None] - z[None, :]) / temperature).sum(1)


def rank_intervals(labels, n_classes):
    """``lo, hi (r,)``: the ranks (1-based, ascending) a rating class owns, per item."""
    counts = np.bincount(labels, minlength=n_classes)
    top = np.cumsum(counts)
    return (top - counts + 1.0)[labels], top[labels].astype(np.float64)


def ranking_loss(w, M, lo, hi, temperature):
    """Mean squared distance of the soft ranks to their intervals / r^2, and its gradient.

    Parameters
    ----------
    w : (k,) array
    M : (r, k) array
    lo, hi : (r,) arrays
        :func:`rank_intervals`.
    temperature : float

    Returns
    -------
    loss : float
    grad : (k,) ndarray
    """
    R = M @ w
    r = R.size
    sd = R.std()
    if sd <= 0:
        return float(np.mean(np.maximum(lo - (r + 1) / 2, 0) ** 2
                             + np.maximum((r + 1) / 2 - hi, 0) ** 2) / r ** 2), np.zeros_like(w)
    z = (R - R.mean()) / sd
    S = expit((z[:, None] - z[None, :]) / temperature)
    rank = 0.5 + S.sum(1)
    below, above = np.maximum(lo - rank, 0.0), np.maximum(rank - hi, 0.0)
    loss = float(np.mean(below ** 2 + above ** 2)) / r ** 2
    g_rank = 2.0 * (above - below) / (r * r ** 2)
    # d rank_i / d z_m = sum_j S'_ij ([i = m] - [j = m]) / T
    D = S * (1.0 - S) / temperature
    g_z = g_rank * D.sum(1) - D.T @ g_rank
    # z = (R - mean) / sd: the Jacobian is (I - 1/r - z z^T / r) / sd
    g_R = (g_z - g_z.mean() - z * (g_z @ z) / r) / sd
    return loss, M.T @ g_R


class RankingLoss(ParameterConstraintsMixin, ScoreRegressorMixin, BaseEstimator):
    """Reward weights from ordinal ratings by a soft-sort ranking loss (R4-style).

    Parameters
    ----------
    n_classes : int or None
        See :func:`dmirl.baselines.rating_classes` (None: the distinct scores).
    temperature : float > 0
        Of the soft sort, on standardised returns.
    tol : float
    max_iter : int
    feature_scale : "max", "none", (k,) array or FeatureScaler
        Column divisor while optimising (conditioning only).

    Attributes
    ----------
    coef_ : (k,) ndarray
        ``w`` scaled so that ``M @ coef_`` spans the scores' range.
    direction_ : (k,) ndarray
    classes_ : (r,) int ndarray
    n_classes_ : int
    loss_ : float
    score_offset_ : float
    converged_ : bool
    n_features_in_ : int
    """

    _parameter_constraints = {
        "n_classes": [None, Interval(numbers.Integral, 2, None)],
        "temperature": [Interval(numbers.Real, 0, None, closed="neither")],
        "tol": [Interval(numbers.Real, 0, None, closed="neither")],
        "max_iter": [Interval(numbers.Integral, 1, None)],
        "feature_scale": [Options("max", "none"), "array-like",
                          InstanceOf(FeatureScaler, "a fitted FeatureScaler")],
    }

    def __init__(self, n_classes=None, temperature=0.1, tol=1e-9, max_iter=1000,
                 feature_scale="max"):
        self.n_classes = n_classes
        self.temperature = temperature
        self.tol = tol
        self.max_iter = max_iter
        self.feature_scale = feature_scale

    @fit_context
    def fit(self, X, y):
        """Fit ``w`` to the rank intervals of the ratings ``y``; ``X = M (r, k)``."""
        M, v = validate_scored(self, X, y)
        labels, J = rating_classes(v, self.n_classes)
        self.classes_, self.n_classes_ = labels, J
        lo, hi = rank_intervals(labels, J) if J >= 2 else (None, None)
        fit_class_direction(self, M, v, labels, J, ranking_loss,
                            (lo, hi, float(self.temperature)), OrdinalConvergenceWarning)
        return self
