"""Helpers shared by the score-based baselines (validation, the score scale)."""

from __future__ import annotations

import numpy as np
from sklearn.utils.validation import check_is_fitted

from .._validation import _finite_check, as_features, as_float_array

__all__ = ["check_scored", "range_scale", "RewardMixin"]


def check_scored(X, y, who: str):
    """``M (r, k)`` and ``scores (r,)`` as float64, checked; errors name the argument."""
    if y is None:
        raise ValueError(f"scores: {who} needs y, one score per trajectory")
    M = as_float_array(X, "M", ndim=2)
    v = as_float_array(y, "scores", ndim=1)
    if v.size != M.shape[0]:
        raise ValueError(f"scores: got {v.size} scores for {M.shape[0]} trajectories "
                         "(rows of M)")
    if M.shape[1] == 0:
        raise ValueError("M: has no columns (features)")
    _finite_check(M, "M")
    return M, v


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


class RewardMixin:
    """``predict(M)`` and ``reward(Phi)`` of a fitted linear score model."""

    def predict(self, X):
        """Predicted scores ``M @ coef_ + score_offset_``: (r,) for ``X = M (r, k)``."""
        check_is_fitted(self, "coef_")
        M = as_float_array(X, "M", ndim=2)
        if M.shape[1] != self.n_features_in_:
            raise ValueError(f"M: has {M.shape[1]} columns, but the model was fitted with "
                             f"{self.n_features_in_} features")
        return M @ self.coef_ + self.score_offset_

    def reward(self, features) -> np.ndarray:
        """The learned state reward ``Phi @ coef_``: (S,) for ``features (S, k)``."""
        check_is_fitted(self, "coef_")
        Phi = as_features(features, "features")
        if Phi.shape[1] != self.n_features_in_:
            raise ValueError(f"features: has {Phi.shape[1]} columns, but the model was "
                             f"fitted with {self.n_features_in_} features")
        return np.asarray(Phi @ self.coef_).ravel()
