"""What the comparison and rating baselines share: the score scale, and the fit of a
reward direction to rating classes by L-BFGS."""

from __future__ import annotations

import warnings
from collections.abc import Callable

import numpy as np
from scipy.optimize import minimize

from ..estimators.base import column_divisor

__all__ = ["fit_class_direction", "range_scale"]


def range_scale(M: np.ndarray, v: np.ndarray, w: np.ndarray):
    """Scale and offset that give ``M @ w`` the range and mean of the scores.

    The comparison and rating models identify the reward's direction only;
    its scale is fixed so that the predicted scores span the same range as the
    judge's, ``a = (max v - min v) / (max Mw - min Mw)``, and the offset
    ``b = mean(v) - a mean(Mw)`` is a score offset (not a state reward).

    Returns
    -------
    a : float
        0 when ``M @ w`` is constant.
    b : float
    """
    p = M @ w
    spread = float(p.max() - p.min())
    a = float(v.max() - v.min()) / spread if spread > 0 else 0.0
    return a, float(v.mean() - a * p.mean())


def fit_class_direction(est, M: np.ndarray, v: np.ndarray, labels: np.ndarray, n_classes: int,
                        loss: Callable, args: tuple, warning: type[Warning]) -> None:
    """Fit ``est``'s reward direction to the rating classes by minimising ``loss``.

    The body shared by :class:`~dmirl.baselines.RatingRL` and
    :class:`~dmirl.baselines.RankingLoss`: the columns of ``M`` are divided by the
    divisor of ``est.feature_scale`` while optimising (conditioning only: both losses
    are scale invariant); L-BFGS starts from least squares of the class index on
    ``[M, 1]`` (a direction, any scale); the direction is then scaled to the scores'
    range (:func:`range_scale`).

    Parameters
    ----------
    est : estimator with ``feature_scale``, ``tol`` and ``max_iter``
    M : (r, k) ndarray
    v : (r,) ndarray
        The scores.
    labels : (r,) int ndarray
        Their classes, 0 to ``n_classes - 1``.
    n_classes : int
        Below 2 there is nothing to order: the direction is 0.
    loss : callable
        ``loss(x, Ms, *args) -> (value, gradient)`` with ``Ms`` the scaled ``M``.
    args : tuple
    warning : Warning class
        Warned when L-BFGS stops short of its tolerance.

    Sets ``direction_``, ``coef_``, ``score_offset_``, ``loss_``, ``converged_`` and,
    when it optimised, ``n_iter_``.
    """
    scale = column_divisor(est.feature_scale, M)
    Ms = M / scale
    if n_classes < 2:
        w = np.zeros(M.shape[1])
        est.loss_, est.converged_ = 0.0, True
    else:
        x0 = np.linalg.lstsq(np.column_stack([Ms, np.ones(len(v))]), labels.astype(float),
                             rcond=None)[0][:-1]
        if not np.any(x0):
            x0 = np.ones(M.shape[1])
        res = minimize(loss, x0, jac=True, method="L-BFGS-B", args=(Ms, *args),
                       options=dict(gtol=float(est.tol), maxiter=int(est.max_iter)))
        est.converged_ = bool(res.success)
        if not res.success:
            warnings.warn(f"{type(est).__name__}: L-BFGS stopped ({res.message})",
                          warning, stacklevel=3)
        est.loss_ = float(res.fun)
        est.n_iter_ = int(res.nit)
        w = res.x / scale
    est.direction_ = w
    a, b = range_scale(M, v, w)
    est.coef_ = a * w
    est.score_offset_ = b
