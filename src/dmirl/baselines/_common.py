"""The score scale shared by the comparison and rating baselines."""

from __future__ import annotations

import numpy as np

__all__ = ["range_scale"]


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
