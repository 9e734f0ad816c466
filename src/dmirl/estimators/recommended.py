"""The estimator the measurements recommend for a data set's shape.

``DMIRL()``'s own defaults are the paper's (least squares, or the LASSO at
``alpha = 1e-3``, unscaled or scaled by ``M``'s column maxima). The doors --
``dmirl learn`` and the judge app's refit -- use the choice below instead, made
on the yell-road and yell-meadow companion comparisons (docs/experiments.md,
"Defaults of dmirl learn and the judge's refit"):

* a **large pool** (more features than scores, ``k > r``: the scores do not
  determine the weights and the estimator's choice among the fits decides the
  reward) gets ridge with ``alpha`` by exact leave-one-out on the scores, on
  features divided by their standard deviation over the states (Phi-std); with
  fewer than :data:`MIN_CV_SCORES` scores, minimum-norm least squares on the
  same features;
* a **small pool** (``k <= r``) gets least squares (the fit's predictions do
  not depend on the scaling when ``M`` has full column rank);
* a method named explicitly gets the feature scaling the comparisons rank best
  for it (:data:`DEFAULT_FEATURE_SCALE`: Phi-max for the LASSO, Phi-std
  otherwise).

The feature scale is always measured over the states of ``Phi``
(:mod:`dmirl.scaling`), never from ``M``.
"""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np

from .._typing import ArrayLike, FeaturesLike
from ..scaling import SCALING_METHODS
from ..scaling import feature_scale as _feature_scale
from .dmirl import DMIRL, DMIRLCV

__all__ = ["DEFAULT_FEATURE_SCALE", "MIN_CV_SCORES", "Recommendation", "is_large_pool",
           "recommend", "recommended_estimator"]

#: The feature scaling of each method when none is named (docs/experiments.md).
DEFAULT_FEATURE_SCALE = {"l2": "std", "linf": "std", "lasso": "max", "ridge": "std",
                         "enet": "std"}

#: Fewest scores for which the large-pool default cross-validates alpha.
MIN_CV_SCORES = 3

_METHODS = ("auto", *DEFAULT_FEATURE_SCALE)
_PENALISED = ("ridge", "lasso", "enet")


def is_large_pool(n_features: int, n_scores: int) -> bool:
    """Whether ``k`` features outnumber the ``r`` scores (the weights are not identified)."""
    return int(n_features) > int(n_scores)


class Recommendation:
    """The resolved choice: ``method``, ``feature_scale``, ``cv`` and why.

    Attributes
    ----------
    method : {"l2", "linf", "lasso", "ridge", "enet"}
    feature_scale : {"none", "max", "std"}
    cv : bool
        Whether ``alpha`` is chosen by cross-validation (:class:`DMIRLCV`).
    reason : str
        One line saying which rule chose it (for reports).
    """

    __slots__ = ("method", "feature_scale", "cv", "reason")

    def __init__(self, method: str, feature_scale: str, cv: bool, reason: str):
        self.method, self.feature_scale, self.cv, self.reason = method, feature_scale, cv, reason

    def __repr__(self) -> str:
        return (f"Recommendation(method={self.method!r}, feature_scale="
                f"{self.feature_scale!r}, cv={self.cv!r})")


def recommend(n_features: int, n_scores: int, method: str = "auto",
              feature_scale: str = "auto", cv: bool | None = None) -> Recommendation:
    """Resolve ``"auto"`` / None choices for ``k`` features and ``r`` scores.

    Parameters
    ----------
    n_features : int
        ``k``, the columns of ``Phi``.
    n_scores : int
        ``r``, the rows of ``M`` (scores).
    method : {"auto", "l2", "linf", "lasso", "ridge", "enet"}
    feature_scale : {"auto", "none", "max", "std"}
    cv : bool or None
        None: cross-validate only where the rule says so (the large-pool
        default). True needs a penalised method.

    Returns
    -------
    Recommendation
    """
    if method not in _METHODS:
        raise ValueError(f"method: must be one of {_METHODS}, got {method!r}")
    if feature_scale != "auto" and feature_scale not in SCALING_METHODS:
        raise ValueError(f"feature_scale: must be 'auto' or one of {SCALING_METHODS}, got "
                         f"{feature_scale!r}")
    k, r = int(n_features), int(n_scores)
    if method == "auto":
        if cv is False:
            raise ValueError("cv: False needs a named method (the default method of a "
                             "large pool chooses alpha by cross-validation)")
        if is_large_pool(k, r) and r >= MIN_CV_SCORES:
            method, use_cv = "ridge", True
            reason = (f"large pool (k = {k} features > r = {r} scores): ridge with alpha "
                      "by leave-one-out on Phi-std features")
        elif is_large_pool(k, r):
            method, use_cv = "l2", False
            reason = (f"large pool (k = {k} > r = {r}) but fewer than {MIN_CV_SCORES} "
                      "scores to cross-validate: minimum-norm least squares")
        else:
            method, use_cv = "l2", False
            reason = f"small pool (k = {k} features <= r = {r} scores): least squares"
        if cv is True and not use_cv:
            raise ValueError(f"cv: the default method for these data is {method!r}, which "
                             "has no penalty to cross-validate; name a method")
    else:
        if cv and method not in _PENALISED:
            raise ValueError(f"cv: chooses the penalty alpha of ridge, lasso or enet; "
                             f"method={method!r} has none")
        use_cv = bool(cv)
        reason = f"method {method} as given"
    if feature_scale == "auto":
        feature_scale = DEFAULT_FEATURE_SCALE[method]
    return Recommendation(method, feature_scale, use_cv, reason)


def recommended_estimator(features: FeaturesLike, n_scores: int, method: str = "auto", *,
                          feature_scale: str = "auto", states: ArrayLike | None = None,
                          cv: bool | None = None, alpha: float | None = None,
                          alphas: Any = None, folds: Any = None, l1_ratio: float = 0.5,
                          scale_cache: dict[tuple[str, int], np.ndarray] | None = None
                          ) -> DMIRL | DMIRLCV:
    """An unfitted estimator with the recommended defaults for these features.

    Parameters
    ----------
    features : (S, k) array or sparse
        ``Phi`` of the learner's MDP; the feature scale is measured over its
        states (:func:`dmirl.scaling.feature_scale`).
    n_scores : int
        ``r``, the number of scores it will be fitted to.
    method, feature_scale, cv
        As for :func:`recommend`.
    states : (m,) int array or (S,) bool mask, optional
        Measure the scale over these states only.
    alpha : float, optional
        The penalty of a named penalised method without ``cv`` (``DMIRL``'s
        default 1e-3 when omitted).
    alphas : (q,) array, optional
        Candidate penalties for ``cv`` (default: :class:`DMIRLCV`'s grid of 16).
    folds : int, optional
        K of the K-fold cross-validation; default: exact leave-one-out for
        ridge, 5 folds for the LASSO and the elastic net.
    l1_ratio : float
        The elastic net's L1 share.
    scale_cache : dict, optional
        A memo of measured divisors, read and filled here, keyed by the scaling's
        name and ``id(features)``: a caller refitting on the same ``Phi`` (the judge
        app, once per study) measures the scale once. Not used with ``states``.

    Returns
    -------
    est : DMIRL or DMIRLCV
        With ``feature_scale`` set to the measured ``(k,)`` divisor (or
        ``"none"``). ``recommend(k, n_scores, method, feature_scale, cv)``
        says what was chosen and why.
    """
    k = int(features.shape[1])
    rec = recommend(k, n_scores, method, feature_scale, cv)
    if alpha is not None and (rec.cv or rec.method not in _PENALISED):
        raise ValueError("alpha: only for a named ridge, lasso or enet without cv "
                         f"(here method={rec.method!r}, cv={rec.cv})")
    if (alphas is not None or folds is not None) and not rec.cv:
        raise ValueError("alphas, folds: only with cross-validation (cv=True)")
    if folds is not None and not (isinstance(folds, numbers.Integral) and int(folds) >= 2):
        raise ValueError(f"folds: must be an integer >= 2, got {folds!r}")
    scale: str | np.ndarray
    if rec.feature_scale == "none":
        scale = "none"
    elif scale_cache is not None and states is None:
        key = (rec.feature_scale, id(features))
        if key not in scale_cache:
            scale_cache[key] = _feature_scale(features, rec.feature_scale)
        scale = scale_cache[key]
    else:
        scale = _feature_scale(features, rec.feature_scale, states)
    if rec.cv:
        return DMIRLCV(method=rec.method, alphas=16 if alphas is None else
                       np.asarray(alphas, dtype=np.float64), cv=folds, l1_ratio=l1_ratio,
                       feature_scale=scale)
    return DMIRL(method=rec.method, alpha=1e-3 if alpha is None else float(alpha),
                 l1_ratio=l1_ratio, feature_scale=scale)
