"""Bradley-Terry preferences from scored trajectories: the RLHF-style baseline.

Every pair of scored trajectories ``(i, j)`` with ``v_i != v_j`` becomes one
comparison "i is better than j" (ties are dropped), modelled as

    Pr(i > j) = sigma(w . (psi_i - psi_j))

(Bradley & Terry 1952; the reward-model loss of preference-based RL,
Christiano et al. 2017). ``w`` is the L2-regularised maximum-likelihood
estimate, a logistic regression without intercept on the differences of
discounted feature sums (scikit-learn). Comparisons carry no scale, so the
reward's scale is fixed afterwards by the scores' range
(:func:`dmirl.baselines._common.range_scale`); the optimal policy does not
depend on it.
"""

from __future__ import annotations

import numbers

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.linear_model import LogisticRegression

from .._validation import Hidden, Interval, Options
from ..estimators.base import (
    DEPRECATED,
    ParameterConstraintsMixin,
    ScoreRegressorMixin,
    fit_context,
    renamed_parameter,
    validate_scored,
)
from ._common import range_scale

__all__ = ["BradleyTerry", "pairwise_comparisons"]


def pairwise_comparisons(M, scores):
    """All strict comparisons between scored trajectories.

    Parameters
    ----------
    M : (r, k) array
        Discounted feature sums ``psi(tau_i)``.
    scores : (r,) array

    Returns
    -------
    D : (p, k) ndarray
        ``psi_winner - psi_loser`` for each of the p pairs with different
        scores (``i < j`` order).
    pairs : (p, 2) int ndarray
        ``(winner, loser)`` indices.
    """
    M, v = validate_scored(None, M, scores)
    i, j = np.triu_indices(v.size, k=1)
    keep = v[i] != v[j]
    i, j = i[keep], j[keep]
    first_wins = v[i] > v[j]
    win = np.where(first_wins, i, j)
    lose = np.where(first_wins, j, i)
    return M[win] - M[lose], np.column_stack([win, lose])


class BradleyTerry(ParameterConstraintsMixin, ScoreRegressorMixin, BaseEstimator):
    """Reward weights from all pairwise comparisons implied by the scores.

    Parameters
    ----------
    alpha : float > 0
        Weight of the L2 penalty ``(alpha / 2) ||w||^2`` against the summed
        log-loss of the comparisons (each comparison entered once in each
        orientation, so the sum counts it twice): ``1 / alpha`` is the ``C`` of
        scikit-learn's logistic regression.
    tol : float
        Tolerance of scikit-learn's lbfgs solver.
    max_iter : int
    C : float > 0
        Deprecated: the former parameter, ``1 / alpha``; it warns
        (``FutureWarning``), is used as scikit-learn's ``C``, and is removed in the
        next release.

    Attributes
    ----------
    coef_ : (k,) ndarray
        ``w`` scaled so that ``M @ coef_`` spans the scores' range.
    direction_ : (k,) ndarray
        The logistic-regression weights before scaling.
    score_offset_ : float
        Offset of ``predict`` (scores = ``M @ coef_ + score_offset_``).
    n_comparisons_ : int
        Comparisons used (pairs with different scores).
    n_features_in_ : int
    """

    _parameter_constraints = {
        "alpha": [Interval(numbers.Real, 0, None, closed="neither")],
        "tol": [Interval(numbers.Real, 0, None, closed="neither")],
        "max_iter": [Interval(numbers.Integral, 1, None)],
        "C": [Hidden(Options(DEPRECATED)), Interval(numbers.Real, 0, None, closed="neither")],
    }

    def __init__(self, alpha=1.0, tol=1e-8, max_iter=1000, C=DEPRECATED):
        self.alpha = alpha
        self.tol = tol
        self.max_iter = max_iter
        self.C = C

    @fit_context
    def fit(self, X, y):
        """Fit ``w`` to the comparisons implied by ``y``.

        Parameters
        ----------
        X : (r, k) array
            ``M``.
        y : (r,) array
            Scores; only their order is used (and their range, for the scale).

        Returns
        -------
        self
        """
        if isinstance(self.C, str):
            C = 1.0 / float(self.alpha)
        else:
            C = float(renamed_parameter(self, "C", "alpha", defaults=(1.0,)))
        M, v = validate_scored(self, X, y)
        k = M.shape[1]
        D, _ = pairwise_comparisons(M, v)
        self.n_comparisons_ = int(D.shape[0])
        if D.shape[0] == 0:
            # All scores tie: no comparison, no information about w.
            w = np.zeros(k)
        else:
            Xp = np.vstack([D, -D])
            yp = np.concatenate([np.ones(len(D)), np.zeros(len(D))])
            lr = LogisticRegression(C=C, fit_intercept=False, tol=float(self.tol),
                                    max_iter=int(self.max_iter))
            lr.fit(Xp, yp)
            w = lr.coef_.ravel().copy()
            self.n_iter_ = int(np.max(lr.n_iter_))
        self.direction_ = w
        a, b = range_scale(M, v, w)
        self.coef_ = a * w
        self.score_offset_ = b
        return self
