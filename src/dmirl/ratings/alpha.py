"""Krippendorff's alpha (interval and ordinal) and its bootstrap interval over items.

``alpha = 1 - D_o / D_e``, observed over expected disagreement among the
*pairable* scores (those of items scored by two or more judges), with a metric
``delta^2`` between two values (Krippendorff, *Content Analysis*, 3rd ed.,
ch. 12; "Computing Krippendorff's Alpha-Reliability", 2011). With ``m_u``
scores in item u and ``n = sum_u m_u`` pairable scores,

``D_o = (1/n) sum_u sum_{a != b in u} delta^2(v_a, v_b) / (m_u - 1)``,
``D_e = sum_{a != b over all pairable} delta^2(v_a, v_b) / (n (n - 1))``.

* **interval**: ``delta^2(a, b) = (a - b)^2``; since ``sum_{a != b} (v_a -
  v_b)^2 = 2 (m sum v^2 - (sum v)^2)``, alpha comes from per-item sums without
  forming pairs or the coincidence matrix.
* **ordinal**: ``delta^2(c, k) = (sum_{g=c}^{k} n_g - (n_c + n_k) / 2)^2``
  with ``n_g`` the number of pairable scores equal to value g. That is exactly
  ``(R_k - R_c)^2`` for the *mid-ranks* ``R_c = sum_{g<c} n_g + n_c / 2`` of
  the pairable scores, so ordinal alpha is interval alpha on mid-ranks (the
  ranks computed from the pairable scores only). It only uses the order of the
  values, which suits a discrete scale (a Likert scale, ``0:10:1``) whose
  steps need not be equal in the judges' minds.

Interval
--------
:func:`alpha_interval` resamples the pairable items with replacement (the
nonparametric bootstrap over units: B resamples of as many items as there are
pairable ones, each item with all its scores; Efron & Tibshirani, *An
Introduction to the Bootstrap*, 1993, ch. 13) and reports the percentile
interval of the resampled alphas. Items, not single scores, are resampled
because the scores of one item are not independent. For the ordinal level the
mid-ranks are recomputed in every resample. Krippendorff's own bootstrap
(Hayes & Krippendorff 2007) resamples pairs of values instead; this one is the
standard bootstrap for clustered data. Resamples in which every pairable score
is equal (alpha undefined) are left out and counted.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from ._matrix import MIN_ITEMS, FewItemsWarning, as_ratings

__all__ = ["AlphaInterval", "LEVELS", "alpha_interval", "krippendorff_alpha"]

LEVELS = ("interval", "ordinal")


def _check_level(level):
    if level not in LEVELS:
        raise ValueError(f"level: must be one of {LEVELS}, got {level!r}")


def _pairable(X):
    """Counts ``m (u,)``, the pairable scores as a value-filled ``V (n_judges, u)``
    with 0 elsewhere, and the mask, over items with 2+ scores."""
    have = np.isfinite(X)
    keep = have.sum(axis=0) >= 2
    H = have[:, keep]
    return H.sum(axis=0).astype(np.float64), np.where(H, X[:, keep], 0.0), H


def _alpha_from_sums(m, s1, s2, w=None):
    """Interval alpha from per-item counts and sums (rows of ``w`` weight items)."""
    within = 2.0 * (m * s2 - s1 * s1) / (m - 1.0)  # (..., u), already / (m_u - 1)
    if w is None:
        n, S1, S2, Wi = m.sum(-1), s1.sum(-1), s2.sum(-1), within.sum(-1)
    else:
        n, S1, S2 = w @ m, (w * s1).sum(-1), (w * s2).sum(-1)
        Wi = (w * within).sum(-1)
    D_o = Wi / n
    D_e = 2.0 * (n * S2 - S1 * S1) / (n * (n - 1.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        a = 1.0 - D_o / D_e
    return np.where(D_e > 1e-12 * np.maximum(1.0, S2 / n), a, np.nan)


def _codes(V, H):
    """The distinct pairable values and each pairable score's code (-1 elsewhere)."""
    values = np.unique(V[H])
    codes = np.where(H, np.searchsorted(values, V), -1)
    return values, codes


def _ordinal(m, codes, nv, w=None):
    """Ordinal alpha: interval alpha on the mid-ranks (module docstring).

    ``w`` (B, u) bootstrap weights of the items, or None for the data itself.
    """
    u = codes.shape[1]
    counts = np.zeros((u, nv))  # counts[u, c]: scores of item u with value c
    jj, ii = np.nonzero(codes >= 0)
    np.add.at(counts, (ii, codes[jj, ii]), 1.0)
    ng = counts.sum(axis=0) if w is None else w @ counts  # (nv,) or (B, nv)
    R = np.cumsum(ng, axis=-1) - ng / 2.0  # mid-ranks; any common shift cancels
    s1 = R @ counts.T if w is not None else counts @ R
    s2 = (R * R) @ counts.T if w is not None else counts @ (R * R)
    return _alpha_from_sums(m, s1, s2, w)


def krippendorff_alpha(ratings, level: str = "interval") -> float:
    """Krippendorff's alpha over all overlapping scores (module docstring).

    Parameters
    ----------
    ratings : (n_judges, n_items) array or Ratings
        NaN for missing scores.
    level : {"interval", "ordinal"}
        The metric: squared differences, or squared differences of mid-ranks.

    Returns
    -------
    alpha : float
        1 is perfect agreement, 0 chance level, negative systematic
        disagreement. NaN when no item is pairable or when all pairable scores
        are equal (``D_e = 0``).
    """
    _check_level(level)
    X = as_ratings(ratings)
    m, V, H = _pairable(X)
    if m.size < 1:
        return float("nan")
    if level == "ordinal":
        values, codes = _codes(V, H)
        return float(_ordinal(m, codes, values.size))
    return float(_alpha_from_sums(m, V.sum(axis=0), (V * V).sum(axis=0)))


@dataclass(frozen=True)
class AlphaInterval:
    """Krippendorff's alpha with its bootstrap percentile interval.

    Attributes
    ----------
    alpha : float
        On the data (:func:`krippendorff_alpha`).
    ci : (float, float)
        Percentile interval of the resampled alphas at ``confidence``.
    level : str
    confidence : float
    n_boot : int
        Resamples drawn.
    n_undefined : int
        Resamples with no spread (left out of the interval).
    n_pairable : int
        Items with 2+ scores (those resampled).
    """

    alpha: float
    ci: tuple
    level: str
    confidence: float
    n_boot: int
    n_undefined: int
    n_pairable: int


def alpha_interval(ratings, level: str = "interval", confidence: float = 0.95,
                   n_boot: int = 1000, rng=None) -> AlphaInterval:
    """Krippendorff's alpha with a bootstrap interval over items (module docstring).

    Parameters
    ----------
    ratings : (n_judges, n_items) array or Ratings
    level : {"interval", "ordinal"}
    confidence : float in (0, 1)
    n_boot : int >= 1
        Bootstrap resamples.
    rng : numpy.random.Generator, int or None
        Seed of the resampling (the same seed gives the same interval).

    Returns
    -------
    AlphaInterval
        ``ci`` is ``(nan, nan)`` when alpha is undefined on the data.

    Warns
    -----
    FewItemsWarning
        When alpha is defined but rests on fewer than 10 items with 2+ scores.
    """
    _check_level(level)
    if not (isinstance(confidence, float | int) and 0.0 < float(confidence) < 1.0):
        raise ValueError(f"confidence: must be a number in (0, 1), got {confidence!r}")
    if isinstance(n_boot, bool) or not isinstance(n_boot, int | np.integer) or n_boot < 1:
        raise ValueError(f"n_boot: must be an integer >= 1, got {n_boot!r}")
    rng = np.random.default_rng(rng)
    X = as_ratings(ratings)
    m, V, H = _pairable(X)
    u = m.size
    a = krippendorff_alpha(X, level)
    nan2 = (float("nan"), float("nan"))
    if not math.isfinite(a):
        return AlphaInterval(a, nan2, level, float(confidence), int(n_boot), 0, u)
    if u < MIN_ITEMS:
        warnings.warn(f"alpha: rests on {u} item{'s' * (u != 1)} with 2+ scores (fewer than "
                      f"{MIN_ITEMS}); treat it as a rough guess", FewItemsWarning,
                      stacklevel=2)
    if level == "ordinal":
        values, codes = _codes(V, H)
    else:
        s1, s2 = V.sum(axis=0), (V * V).sum(axis=0)
    boots = []
    chunk = max(1, min(int(n_boot), 2_000_000 // max(u, 1)))
    for start in range(0, int(n_boot), chunk):
        b = min(chunk, int(n_boot) - start)
        # resample b x u item indices; w[r, i] = how often item i is in resample r
        picks = rng.integers(0, u, size=(b, u))
        flat = (np.arange(b)[:, None] * u + picks).ravel()
        w = np.bincount(flat, minlength=b * u).reshape(b, u).astype(np.float64)
        if level == "ordinal":
            boots.append(_ordinal(m, codes, values.size, w))
        else:
            boots.append(_alpha_from_sums(m, s1, s2, w))
    draws = np.concatenate(boots)
    ok = draws[np.isfinite(draws)]
    tail = (1.0 - float(confidence)) / 2.0
    ci = nan2 if ok.size == 0 else tuple(float(x) for x in np.quantile(ok, [tail, 1.0 - tail]))
    return AlphaInterval(a, ci, level, float(confidence), int(n_boot),
                         int(draws.size - ok.size), u)
