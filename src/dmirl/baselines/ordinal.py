"""Ordinal (rating-based) reward learning: scores binned into ordered classes.

Rating-based RL (White et al. 2024) asks the judge for one of n ordered
ratings per trajectory instead of a number. The matching statistical model is
the cumulative-link (proportional-odds) logistic model on the discounted
feature sums (McCullagh 1980)::

    Pr(y_i <= j) = sigma(theta_j - w . psi_i),    j = 0 .. J - 2,
    theta_0 < theta_1 < ... < theta_{J-2}

so ``Pr(y_i = j) = sigma(theta_j - eta_i) - sigma(theta_{j-1} - eta_i)`` with
``eta_i = w . psi_i``, ``theta_{-1} = -inf`` and ``theta_{J-1} = +inf``. The
thresholds stay ordered through the parametrisation ``theta_0 = c_0``,
``theta_j = theta_{j-1} + exp(c_j)``. ``(w, c)`` minimise the mean negative
log-likelihood plus ``(alpha / 2) ||w||^2`` (on columns of M divided by
``feature_scale``, by default their largest absolute value, as DM-IRL's lasso
does), by L-BFGS with the analytic
gradient (scipy). Like comparisons, ratings fix the reward's direction only;
its scale is set from the scores' range
(:func:`dmirl.baselines._common.range_scale`).

Classes: the distinct values of ``y`` (the bin centres of a quantising judge,
Fig. 1b), or ``n_classes`` equal-width bins over the observed range of ``y``.
Classes nobody received are dropped (an empty class between two others would
only shrink its threshold gap to zero).
"""

from __future__ import annotations

import numbers
import warnings

import numpy as np
from scipy.optimize import minimize
from scipy.special import expit, log_expit
from sklearn.base import BaseEstimator

from .._validation import InstanceOf, Interval, Options
from ..estimators.base import (
    ParameterConstraintsMixin,
    ScoreRegressorMixin,
    column_divisor,
    fit_context,
    validate_scored,
)
from ..scaling import FeatureScaler
from ._common import range_scale

__all__ = ["OrdinalConvergenceWarning", "OrdinalRegression", "rating_classes"]


class OrdinalConvergenceWarning(UserWarning):
    """The ordinal model's optimiser stopped before its tolerance."""


def rating_classes(scores, n_classes=None):
    """Ordered class labels ``0 .. J-1`` of scores.

    Parameters
    ----------
    scores : (r,) array
    n_classes : int or None
        None: one class per distinct score value. An int: that many
        equal-width bins over ``[min, max]`` of the scores; then the empty
        bins are dropped and the rest renumbered in order.

    Returns
    -------
    labels : (r,) int ndarray
    n : int
        Number of classes J actually present.
    """
    v = np.asarray(scores, dtype=np.float64)
    if n_classes is None:
        _, labels = np.unique(v, return_inverse=True)
    else:
        lo, hi = float(v.min()), float(v.max())
        if hi == lo:
            raw = np.zeros(v.size, dtype=np.int64)
        else:
            raw = np.clip(np.floor((v - lo) / (hi - lo) * n_classes), 0, n_classes - 1)
        _, labels = np.unique(raw, return_inverse=True)
    labels = labels.astype(np.int64).ravel()
    return labels, int(labels.max()) + 1


def _log_prob_and_grads(a, b):
    """``log(sigma(a) - sigma(b))`` for ``a > b`` (either may be +-inf) and its
    partial derivatives in a and b, computed stably."""
    # sigma(a) - sigma(b) = sigma(-b) - sigma(-a); use the side with small values.
    flip = (b > 0) & np.isfinite(b)
    hi = np.where(flip, -b, a)
    lo = np.where(flip, -a, b)
    with np.errstate(over="ignore", invalid="ignore"):
        # log(sigma(hi) - sigma(lo)) = log sigma(hi) + log(1 - exp(log sigma(lo) - log sigma(hi)))
        lhi = log_expit(hi)
        llo = log_expit(lo)
        diff = np.clip(llo - lhi, -np.inf, -1e-300)
        logp = lhi + np.log(-np.expm1(diff))
    p = np.exp(logp)
    p = np.maximum(p, 1e-300)
    da = np.where(np.isfinite(a), expit(a) * expit(-a), 0.0) / p
    db = -np.where(np.isfinite(b), expit(b) * expit(-b), 0.0) / p
    return logp, da, db


def _unpack(x, k):
    w, c = x[:k], x[k:]
    theta = c[0] + np.concatenate([[0.0], np.cumsum(np.exp(c[1:]))])
    return w, c, theta


def _objective(x, Ms, labels, J, alpha):
    """Mean negative log-likelihood + ``(alpha / 2) ||w||^2`` and its gradient in
    ``x = (w (k,), c (J - 1,))``."""
    r, k = Ms.shape
    upper_ok = labels < J - 1
    lower_ok = labels > 0
    w, c, theta = _unpack(x, k)
    eta = Ms @ w
    a = np.where(upper_ok, theta[np.minimum(labels, J - 2)] - eta, np.inf)
    b = np.where(lower_ok, theta[np.maximum(labels - 1, 0)] - eta, -np.inf)
    logp, da, db = _log_prob_and_grads(a, b)
    f = -logp.mean() + 0.5 * alpha * (w @ w)
    g_eta = (da + db) / r  # d(-mean log p) / d eta_i
    g_w = Ms.T @ g_eta + alpha * w
    g_theta = -(np.bincount(labels[upper_ok], weights=da[upper_ok], minlength=J - 1)
                + np.bincount(labels[lower_ok] - 1, weights=db[lower_ok],
                              minlength=J - 1)) / r
    g_theta = g_theta[:J - 1]
    tail = np.cumsum(g_theta[::-1])[::-1]  # sum over m >= l of g_theta[m]
    g_c = np.concatenate([[tail[0]], np.exp(c[1:]) * tail[1:]])
    return f, np.concatenate([g_w, g_c])


class OrdinalRegression(ParameterConstraintsMixin, ScoreRegressorMixin, BaseEstimator):
    """Cumulative-link logistic model of ratings on discounted feature sums.

    Parameters
    ----------
    n_classes : int or None
        See :func:`rating_classes` (None: the distinct score values).
    alpha : float >= 0
        L2 weight on ``w`` (scaled columns), against the mean log-likelihood.
    tol : float
        Gradient tolerance of L-BFGS.
    max_iter : int
    warm_start : bool
        Start from the previous fit's weights and thresholds when it had the
        same number of features and classes (as along a growing set).
    feature_scale : "max", "none", (k,) array or FeatureScaler
        The per-feature divisor of the columns of ``M`` the penalty sees, as in
        :class:`dmirl.DMIRL` (``"max"``: each column's largest absolute value).

    Attributes
    ----------
    coef_ : (k,) ndarray
        ``w`` scaled so that ``M @ coef_`` spans the scores' range.
    direction_ : (k,) ndarray
        ``w`` of the fitted model (original units of M).
    thresholds_ : (J - 1,) ndarray
        Ordered cut points ``theta_j`` on the scale of ``M @ direction_``.
    classes_ : (r,) int ndarray
        The class of every training trajectory.
    n_classes_ : int
    score_offset_ : float
    log_likelihood_ : float
        Mean log-likelihood at the optimum (penalty excluded).
    converged_ : bool
    scale_ : (k,) ndarray
        The divisor of every column of ``M`` used.
    n_features_in_ : int
    """

    _parameter_constraints = {
        "n_classes": [None, Interval(numbers.Integral, 2, None)],
        "alpha": [Interval(numbers.Real, 0, None, closed="left")],
        "tol": [Interval(numbers.Real, 0, None, closed="neither")],
        "max_iter": [Interval(numbers.Integral, 1, None)],
        "warm_start": ["boolean"],
        "feature_scale": [Options("max", "none"), "array-like",
                          InstanceOf(FeatureScaler, "a fitted FeatureScaler")],
    }

    def __init__(self, n_classes=None, alpha=1e-3, tol=1e-8, max_iter=1000,
                 warm_start=False, feature_scale="max"):
        self.n_classes = n_classes
        self.alpha = alpha
        self.tol = tol
        self.max_iter = max_iter
        self.warm_start = warm_start
        self.feature_scale = feature_scale

    @fit_context
    def fit(self, X, y):
        """Fit ``(w, thresholds)`` to the ratings implied by the scores ``y``.

        Parameters
        ----------
        X : (r, k) array
            ``M``.
        y : (r,) array
            Scores (already quantised, or binned into ``n_classes``).

        Returns
        -------
        self
        """
        M, v = validate_scored(self, X, y)
        r, k = M.shape
        labels, J = rating_classes(v, self.n_classes)
        self.classes_ = labels
        self.n_classes_ = J
        scale = column_divisor(self.feature_scale, M)
        self.scale_ = scale
        Ms = M / scale
        if J < 2:
            w = np.zeros(k)
            self.thresholds_ = np.zeros(0)
            self.log_likelihood_ = 0.0
            self.converged_ = True
        else:
            w, theta, ll, ok = self._solve(Ms, labels, J)
            w = w / scale
            self.thresholds_ = theta
            self.log_likelihood_ = ll
            self.converged_ = ok
        self.direction_ = w
        a, b = range_scale(M, v, w)
        self.coef_ = a * w
        self.score_offset_ = b
        return self

    def _solve(self, Ms, labels, J):
        r, k = Ms.shape
        alpha = float(self.alpha)
        counts = np.bincount(labels, minlength=J)
        cum = np.cumsum(counts)[:-1] / r
        theta0 = np.log(cum) - np.log1p(-cum)
        c0 = np.concatenate([[theta0[0]], np.log(np.maximum(np.diff(theta0), 1e-3))])
        x0 = np.concatenate([np.zeros(k), c0])
        prev = getattr(self, "_x", None)
        if self.warm_start and prev is not None and prev.shape == x0.shape:
            x0 = prev.copy()

        def fun(x):
            return _objective(x, Ms, labels, J, alpha)

        res = minimize(fun, x0, jac=True, method="L-BFGS-B",
                       options=dict(gtol=float(self.tol), maxiter=int(self.max_iter)))
        w, _, theta = _unpack(res.x, k)
        f, g = fun(res.x)
        ok = bool(res.success or np.abs(g).max() <= 10 * float(self.tol))
        if not ok:
            warnings.warn(f"OrdinalRegression: L-BFGS stopped ({res.message}); gradient "
                          f"norm {np.abs(g).max():.3g}", OrdinalConvergenceWarning,
                          stacklevel=3)
        self.n_iter_ = int(res.nit)
        self._x = res.x.copy()
        ll = -(f - 0.5 * alpha * (w @ w))
        return w, theta, float(ll), ok
