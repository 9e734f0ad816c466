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
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.linear_model import LogisticRegression

from ._common import RewardMixin, check_scored, range_scale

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
    M, v = check_scored(M, scores, "pairwise_comparisons")
    i, j = np.triu_indices(v.size, k=1)
    keep = v[i] != v[j]
    i, j = i[keep], j[keep]
    first_wins = v[i] > v[j]
    win = np.where(first_wins, i, j)
    lose = np.where(first_wins, j, i)
    return M[win] - M[lose], np.column_stack([win, lose])


class BradleyTerry(RewardMixin, RegressorMixin, BaseEstimator):
    """Reward weights from all pairwise comparisons implied by the scores.

    Parameters
    ----------
    C : float > 0
        Inverse L2 strength of the logistic regression, scikit-learn's
        convention: the penalty ``||w||^2 / 2`` against ``C`` times the summed
        log-loss of the comparisons (each comparison entered once in each
        orientation, so the sum counts it twice).
    tol : float
        Tolerance of scikit-learn's lbfgs solver.
    max_iter : int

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

    def __init__(self, C=1.0, tol=1e-8, max_iter=1000):
        self.C = C
        self.tol = tol
        self.max_iter = max_iter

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
        if (isinstance(self.C, bool) or not isinstance(self.C, numbers.Real)
                or not np.isfinite(self.C) or self.C <= 0):
            raise ValueError(f"C: must be a finite number > 0, got {self.C!r}")
        M, v = check_scored(X, y, "BradleyTerry")
        k = M.shape[1]
        D, _ = pairwise_comparisons(M, v)
        self.n_features_in_ = k
        self.n_comparisons_ = int(D.shape[0])
        if D.shape[0] == 0:
            # All scores tie: no comparison, no information about w.
            w = np.zeros(k)
        else:
            Xp = np.vstack([D, -D])
            yp = np.concatenate([np.ones(len(D)), np.zeros(len(D))])
            lr = LogisticRegression(C=float(self.C), fit_intercept=False, tol=float(self.tol),
                                    max_iter=int(self.max_iter))
            lr.fit(Xp, yp)
            w = lr.coef_.ravel().copy()
            self.n_iter_ = int(np.max(lr.n_iter_))
        self.direction_ = w
        a, b = range_scale(M, v, w)
        self.coef_ = a * w
        self.score_offset_ = b
        return self
