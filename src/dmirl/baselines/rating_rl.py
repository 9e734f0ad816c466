"""Rating-based RL's multi-class loss (White et al. 2024) on discounted feature sums.

White, Wu, Novoseller, Lawhern, Waytowich and Cao, "Rating-based reinforcement
learning", AAAI 2024. A rater puts each segment in one of ``n`` ordered classes.
The reward model's returns ``R_i = psi_i . w`` are normalised over the batch,
``R~_i = (R_i - min R) / (max R - min R)`` in [0, 1], and class ``c`` owns the
interval ``[B_c, B_{c+1}]`` of ``[0, 1]``, with the boundaries set from the class
counts ``B_c = (n_0 + ... + n_{c-1}) / r`` (so a class holds the share of
``[0, 1]`` that it holds of the ratings). The probability of class ``c`` is a
softmax over the classes of ``-k (R~ - B_c)(R~ - B_{c+1})``, which is positive
inside the class's interval and negative outside, and ``w`` minimises the
mean cross-entropy against the given classes (L-BFGS, analytic gradient).

The loss is invariant to the scale and origin of ``w`` (the normalisation), so
there is no penalty; the reward's scale is set from the scores' range
afterwards (:func:`dmirl.baselines._common.range_scale`) as for the other
rating and comparison baselines. Classes: :func:`dmirl.baselines.rating_classes`.
"""

from __future__ import annotations

import numbers

import numpy as np
from scipy.special import log_softmax, softmax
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

__all__ = ["RatingRL", "class_boundaries", "rating_rl_loss"]


def class_boundaries(labels, n_classes: int) -> np.ndarray:
    """``B (n_classes + 1,)``: ``B_0 = 0``, ``B_c = (n_0 + ... + n_{c-1}) / r``, ``B_n = 1``."""
    counts = np.bincount(labels, minlength=n_classes)
    return np.concatenate([[0.0], np.cumsum(counts) / counts.sum()])


def rating_rl_loss(w, M, labels, bounds, k_sharp):
    """Mean cross-entropy of the classes and its gradient in ``w``.

    Parameters
    ----------
    w : (k,) array
    M : (r, k) array
    labels : (r,) int array in ``0 .. n-1``
    bounds : (n + 1,) array
        :func:`class_boundaries`.
    k_sharp : float
        The ``k`` of the softmax.

    Returns
    -------
    loss : float
    grad : (k,) ndarray
    """
    R = M @ w
    i_lo, i_hi = int(np.argmin(R)), int(np.argmax(R))
    span = R[i_hi] - R[i_lo]
    if span <= 0:
        return float(np.log(bounds.size - 1)), np.zeros_like(w)
    Rt = (R - R[i_lo]) / span
    lo, hi = bounds[:-1], bounds[1:]
    logits = -k_sharp * (Rt[:, None] - lo[None, :]) * (Rt[:, None] - hi[None, :])  # (r, n)
    logq = log_softmax(logits, axis=1)
    r = R.size
    loss = -float(logq[np.arange(r), labels].mean())
    # d loss / d logits = (softmax - onehot) / r; d logits / d Rt
    G = softmax(logits, axis=1)
    G[np.arange(r), labels] -= 1.0
    G /= r
    dlogit = -k_sharp * (2 * Rt[:, None] - lo[None, :] - hi[None, :])
    gRt = (G * dlogit).sum(1)  # (r,)
    # Rt = (R - R_lo) / span: chain through R_lo and R_hi
    gR = gRt / span
    gR[i_lo] += -gRt.sum() / span + (gRt * Rt).sum() / span
    gR[i_hi] += -(gRt * Rt).sum() / span
    return loss, M.T @ gR


class RatingRL(ParameterConstraintsMixin, ScoreRegressorMixin, BaseEstimator):
    """Reward weights from n-class ratings by Rating-based RL's loss.

    Parameters
    ----------
    n_classes : int or None
        See :func:`dmirl.baselines.rating_classes` (None: the distinct scores).
    k_sharp : float > 0
        Sharpness ``k`` of the class probabilities (White et al. use large
        values; 20 here, on normalised returns).
    tol : float
    max_iter : int
    feature_scale : "max", "none", (k,) array or FeatureScaler
        Columns of ``M`` are divided by it while optimising (conditioning only:
        the loss is scale invariant).

    Attributes
    ----------
    coef_ : (k,) ndarray
        ``w`` scaled so that ``M @ coef_`` spans the scores' range.
    direction_ : (k,) ndarray
    boundaries_ : (n + 1,) ndarray
    classes_ : (r,) int ndarray
    n_classes_ : int
    loss_ : float
    score_offset_ : float
    converged_ : bool
    n_features_in_ : int
    """

    _parameter_constraints = {
        "n_classes": [None, Interval(numbers.Integral, 2, None)],
        "k_sharp": [Interval(numbers.Real, 0, None, closed="neither")],
        "tol": [Interval(numbers.Real, 0, None, closed="neither")],
        "max_iter": [Interval(numbers.Integral, 1, None)],
        "feature_scale": [Options("max", "none"), "array-like",
                          InstanceOf(FeatureScaler, "a fitted FeatureScaler")],
    }

    def __init__(self, n_classes=None, k_sharp=20.0, tol=1e-8, max_iter=1000,
                 feature_scale="max"):
        self.n_classes = n_classes
        self.k_sharp = k_sharp
        self.tol = tol
        self.max_iter = max_iter
        self.feature_scale = feature_scale

    @fit_context
    def fit(self, X, y):
        """Fit ``w`` to the classes of the scores ``y``; ``X = M (r, k)``. Returns self."""
        M, v = validate_scored(self, X, y)
        labels, J = rating_classes(v, self.n_classes)
        self.classes_, self.n_classes_ = labels, J
        self.boundaries_ = class_boundaries(labels, J)
        fit_class_direction(self, M, v, labels, J, rating_rl_loss,
                            (labels, self.boundaries_, float(self.k_sharp)),
                            OrdinalConvergenceWarning)
        return self
