"""DM-IRL estimators: regress judges' scores on discounted feature sums.

``DMIRL`` is a scikit-learn regressor whose samples are trajectories: ``X``
is the ``(r, k)`` matrix ``M`` of discounted accrued features ``psi(tau_i)``
and ``y`` the scores ``v`` (docs/design.md, "The method"). Fitting finds
``w_hat = argmin_w ||M w - v||`` in one of the paper's three norms (``l2``,
``linf``, ``lasso``) or with a ridge / elastic-net penalty for wide ``M``; the
learned state reward is ``Phi @ coef_``. ``DMIRLCV`` chooses the penalty by
cross-validation on the scores. Features are scaled by a per-feature divisor,
``feature_scale``: computed from ``Phi`` (:mod:`dmirl.scaling`), or from ``M``.
"""

from __future__ import annotations

import numbers
import warnings
from typing import Any

import numpy as np
import scipy.linalg
from scipy.optimize import linprog
from sklearn.base import BaseEstimator

from .._validation import Hidden, InstanceOf, Interval, Options
from ..linalg import (
    RowDesign,
    numerical_rank,
    rank_tolerance,
    repeated_rows,
    single_threaded_blas,
)
from ..scaling import FeatureScaler
from .base import (
    DEPRECATED,
    ParameterConstraintsMixin,
    ScoreRegressorMixin,
    column_divisor,
    fit_context,
    renamed_parameter,
    validate_scored,
)
from .enet import elastic_net, ridge_dual
from .lasso import LassoConvergenceWarning, lasso, lasso_path

__all__ = ["DMIRL", "DMIRLCV", "RankDeficiencyWarning", "ZeroWeightsWarning"]


class RankDeficiencyWarning(UserWarning):
    """M has lower rank than the number of features: the reward is not identified."""


class ZeroWeightsWarning(UserWarning):
    """The penalty is so large that every weight is zero (a constant reward)."""


_METHODS = ("l2", "linf", "lasso", "ridge", "enet")
_PENALISED = ("lasso", "ridge", "enet")
_SCALINGS = ("auto", "max", "none")

# shared by DMIRL and DMIRLCV
_COMMON_CONSTRAINTS = {
    "l1_ratio": [Interval(numbers.Real, 0, 1, closed="left")],
    "feature_scale": [Options(*_SCALINGS), "array-like",
                      InstanceOf(FeatureScaler, "a fitted FeatureScaler"), None],
    "column_scaling": [Hidden(Options(DEPRECATED)), Options(*_SCALINGS)],
    "tol": [Interval(numbers.Real, 0, None, closed="neither")],
    "max_iter": [Interval(numbers.Integral, 1, None)],
}


def _feature_scale(estimator: Any) -> Any:
    """``feature_scale`` (or its former name ``column_scaling``) with "auto" resolved."""
    scaling = renamed_parameter(estimator, "column_scaling", "feature_scale",
                                defaults=("auto", None), old_unset=("auto",), stacklevel=5)
    if scaling is None or isinstance(scaling, str) and scaling == "auto":
        return "max" if estimator.method == "lasso" else "none"
    return scaling


class DMIRL(ParameterConstraintsMixin, ScoreRegressorMixin, BaseEstimator):
    """Distance Minimization IRL: ``w_hat = argmin_w ||M w - v||`` (the paper, Sec. "Method").

    Parameters
    ----------
    method : {"l2", "linf", "lasso", "ridge", "enet"}
        ``"l2"``: least squares, the minimum-norm solution when ``M`` is rank
        deficient. ``"linf"``: Chebyshev (L-infinity) regression, solved as
        the linear program ``min t s.t. -t <= M w - v <= t`` (HiGHS); it makes
        the fit residual ``eps`` of Theorem 1 as small as possible.
        ``"lasso"``: ``min_w (1 / (2 r)) ||M w - v||_2^2 + alpha ||w||_1``
        (scikit-learn's scaling, r = number of trajectories), solved exactly,
        certified by its duality gap, for feature pools much larger than r
        (:func:`dmirl.estimators.lasso`).
        ``"ridge"``: ``min_w (1 / (2 r)) ||M w - v||_2^2 + (alpha / 2) ||w||_2^2``
        in the dual form ``w = M^T (M M^T + r alpha I)^{-1} v`` (O(r^2 k)).
        ``"enet"``: ``(1 / (2 r)) ||M w - v||^2 + alpha l1_ratio ||w||_1 +
        (alpha (1 - l1_ratio) / 2) ||w||^2`` (scikit-learn's ``ElasticNet``
        scaling), solved by semismooth Newton on its dual, certified by its
        duality gap (:func:`dmirl.estimators.elastic_net`).
    alpha : float
        Penalty of ``"lasso"`` (1e-3 as in the paper), ``"ridge"`` and
        ``"enet"``, > 0 for them; ignored by ``"l2"`` and ``"linf"``.
    feature_scale : "auto", "max", "none", (k,) array or FeatureScaler
        The per-feature divisor ``s``: the fit runs on ``M / s`` and ``coef_`` is
        returned in the original units (``coef_ = u / s``), so ``M @ coef_`` and
        ``Phi @ coef_`` are the predictions on the scaled copies. An array (or a
        fitted :class:`dmirl.scaling.FeatureScaler`) is computed from ``Phi``
        (:func:`dmirl.scaling.feature_scale`: over the states, the better
        choice, docs/design.md, "Findings"); ``"max"`` divides every column of
        ``M`` by its own largest absolute value; ``"none"`` leaves ``M`` as it is;
        ``"auto"`` (or None) is ``"max"`` for lasso and ``"none"`` otherwise.
        Centring is never done: the scores' constant offset must stay
        representable (docs/design.md, "Findings").
    tol : float
        Relative duality-gap tolerance of the lasso and elastic-net solvers.
    max_iter : int
        Iteration cap of the lasso solver.
    warn_rank : bool
        Warn (:class:`RankDeficiencyWarning`) when ``rank(M) < k`` for the
        ``"l2"`` and ``"linf"`` methods, saying how many trajectories more are
        needed at least.
    warm_start : bool
        For ``"lasso"``: start from the previous fit's ``coef_`` (same number
        of features), as scikit-learn's linear models do; useful along a
        sequence of growing trajectory sets. The optimum does not depend on it.
    l1_ratio : float in [0, 1)
        Share of the L1 penalty for ``"enet"``; ignored otherwise.
    column_scaling : {"auto", "max", "none"}
        Deprecated former name of ``feature_scale`` for the same strings; it
        warns (``FutureWarning``) and is removed in the next release.

    Attributes
    ----------
    coef_ : (k,) ndarray
        ``w_hat``.
    n_features_in_ : int
    rank_ : int
        Numerical rank of ``M`` (singular values above ``sqrt(max(r, k) * eps)``
        times the largest).
    residual_ : float
        ``eps = ||M w_hat - v||_inf``, the fit residual of Theorem 1.
    scale_ : (k,) ndarray
        Column scales used (ones when unscaled).
    duality_gap_ : float or None
        Relative duality gap of the lasso solution (None for other methods).
    converged_ : bool
        False when the lasso solver stopped at ``max_iter`` above ``tol`` (it
        then warns with :class:`dmirl.LassoConvergenceWarning`).

    Notes
    -----
    The defaults are the paper's method, so that the figures reproduce it. What
    the measurements recommend instead (docs/experiments.md, "Defaults of dmirl
    learn and the judge's refit"): with more features than scores (``k > r``),
    ridge with alpha by leave-one-out on Phi-std scaled features,
    ``DMIRLCV("ridge", feature_scale=FeatureScaler("std").fit(Phi))``; for the
    LASSO, Phi-max scaling (``FeatureScaler("max").fit(Phi)``) rather than
    ``"auto"`` (M-max). :func:`dmirl.estimators.recommended_estimator` builds
    these, and ``dmirl learn`` and the judge app's refit use it.

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> rng = np.random.default_rng(0)
    >>> Phi = rng.random((20, 3))                      # phi(s) of a 4 x 5 grid
    >>> mdp = dmirl.grid_mdp(4, 5, Phi, gamma=0.9)
    >>> R_true = Phi @ np.array([1.0, 0.0, -1.0])
    >>> trajs = dmirl.rollout(mdp, "random", n=8, length=10, rng=1)
    >>> M = dmirl.discounted_feature_sums(trajs, Phi, gamma=0.9)     # (8, 3)
    >>> v = dmirl.SyntheticJudge(R_true, gamma=0.9, eta=0.5).score(trajs, rng=2)
    >>> est = dmirl.DMIRL(method="l2").fit(M, v)
    >>> est.coef_.round(1) + 0.0                       # (+ 0.0: no -0.)
    array([ 0.9,  0. , -0.9])
    >>> round(dmirl.learning_score(mdp, R_true, est.reward(Phi)), 3)
    1.0
    """

    _parameter_constraints = {
        "method": [Options(*_METHODS)],
        "alpha": [Interval(numbers.Real, 0, None, closed="left")],
        "warn_rank": ["boolean"],
        "warm_start": ["boolean"],
        **_COMMON_CONSTRAINTS,
    }

    def __init__(self, method: str = "l2", alpha: float = 1e-3, column_scaling: Any = DEPRECATED,
                 tol: float = 1e-6, max_iter: int = 1000, warn_rank: bool = True,
                 warm_start: bool = False, l1_ratio: float = 0.5, feature_scale: Any = "auto"):
        self.method = method
        self.alpha = alpha
        self.column_scaling = column_scaling
        self.tol = tol
        self.max_iter = max_iter
        self.warn_rank = warn_rank
        self.warm_start = warm_start
        self.l1_ratio = l1_ratio
        self.feature_scale = feature_scale

    @fit_context
    def fit(self, X: Any, y: Any, *, design: RowDesign | None = None) -> DMIRL:
        """Fit ``w_hat`` to scores.

        Parameters
        ----------
        X : (r, k) array
            ``M``: row i is ``psi(tau_i)`` (see
            :func:`dmirl.discounted_feature_sums`).
        y : (r,) array
            The judge's scores ``v``.
        design : dmirl.linalg.RowDesign, optional
            ``RowDesign(M)`` of this very ``X``, shared with other consumers of the
            same ``M`` (the bound report, a cross-validation): its groups of repeated
            rows and its Gram matrices are used instead of being made again. The
            result is the same as without it, to rounding.

        Returns
        -------
        self
        """
        scaling = _feature_scale(self)
        if self.method in _PENALISED and self.alpha == 0:
            raise ValueError(f"alpha: must be > 0 for method={self.method!r} (alpha = 0 "
                             "is least squares: use method='l2')")
        M, v = validate_scored(self, X, y, distinct=_design_rows(design, X))
        _check_design(design, M)
        with single_threaded_blas():  # tiny BLAS calls: threads only contend
            return self._fit(M, v, column_divisor(scaling, M), design)

    def _fit(self, M: np.ndarray, v: np.ndarray, scale: np.ndarray,
             design: RowDesign | None = None) -> DMIRL:
        r, k = M.shape
        self.duality_gap_: float | None = None
        self.n_iter_ = 1
        self.converged_ = True
        # A trajectory scored by several judges is a row repeated in M. For the
        # closed-form fits the repeats collapse exactly (same minimisers), so the
        # dense work scales with the distinct trajectories, not with the scores.
        closed = self.method in ("l2", "linf", "ridge")
        Ms = None
        if closed and design is not None:
            q = design.distinct.shape[0]
            if self.method != "linf" and q <= k:  # wide: everything from X X^T (q, q)
                w = self._fit_shared(design, v, scale)
            else:  # only the distinct rows are scaled
                w = self._fit_closed(M, design.distinct / scale, v, design.repeats,
                                     design.gram(scale) if q <= k else None, True)
        elif closed:
            Ms = M / scale
            w = self._fit_closed(M, Ms, v, repeated_rows(Ms), None, False)
        else:
            Ms = M / scale
            self.rank_ = numerical_rank(Ms)
            w = self._fit_enet(Ms, v) if self.method == "enet" else \
                self._fit_lasso(Ms, v, scale)
        self.coef_ = w / scale
        self.scale_ = scale
        if design is not None and design.repeats is not None:
            fitted = (design.distinct @ self.coef_)[design.repeats[1]]
        else:
            fitted = M @ self.coef_
        self.residual_ = float(np.abs(fitted - v).max())
        self._warn(M, v, w, Ms if self.method in ("lasso", "enet") else None)
        return self

    def _fit_shared(self, design: RowDesign, v: np.ndarray, scale: np.ndarray) -> np.ndarray:
        """l2 or ridge from a wide design's Gram matrix (q <= k), on the scaled units.

        The collapsed rows ``sqrt(c_i) x_i / s`` (:func:`_collapse_squares`) are never
        formed: their products are ``X^T (sqrt(c) z) / s`` and ``sqrt(c) (X (w / s))``
        with ``X = design.distinct`` (q, k), and their Gram matrix is the design's,
        weighted (:func:`_weighted_gram`).
        """
        X, rows = design.distinct, design.repeats
        q, k = X.shape
        G = design.gram(scale)
        root: np.ndarray | None = None
        Kc: np.ndarray = G
        vc = v
        if rows is not None:
            vc, root = _collapsed_scores(v, rows)
            Kc = G * root[:, None] * root[None, :]  # _weighted_gram
        self.rank_ = numerical_rank(X, gram=Kc)
        if self.method == "l2":
            if k * q * q > _QR_WORK:
                return _min_norm_by_gram(X, vc, Kc, row_weight=root, scale=scale)
            Mc = X / scale if root is None else (X / scale) * root[:, None]
            return _min_norm_lstsq(Mc, vc, gram=Kc)
        # ridge: as ridge_dual on the rows scaled by sqrt(q / r) (see _fit)
        f = 1.0 if rows is None else float(np.sqrt(q / v.size))
        K = Kc * (f * f)
        K[np.diag_indices(q)] += q * float(self.alpha)
        u = scipy.linalg.solve(K, vc * f, assume_a="pos")
        z = u * f if root is None else u * (f * root)
        return np.asarray((X.T @ z) / scale)

    def _fit_closed(self, M: np.ndarray, Ms: np.ndarray, v: np.ndarray, rows: Any,
                    G: np.ndarray | None, distinct: bool) -> np.ndarray:
        """l2, linf or ridge on ``Ms`` (the scaled rows, or the distinct ones when
        ``distinct``), collapsing the repeated ``rows``; ``G``: Ms's Gram, if shared."""
        r = M.shape[0]
        if rows is None:
            self.rank_ = numerical_rank(Ms, gram=G)
        if self.method == "l2":
            if rows is None:
                w = _min_norm_lstsq(Ms, v, gram=G)
            else:
                Mc, vc = _collapse_squares(Ms, v, rows, distinct)
                Kc = _weighted_gram(G, rows[2])
                self.rank_ = numerical_rank(Mc, gram=Kc)
                w = _min_norm_lstsq(Mc, vc, gram=Kc)
        elif self.method == "linf":
            if rows is None:
                w = _chebyshev_fit(Ms, v)
            else:
                Mc, vc = _collapse_extremes(Ms, v, rows, distinct)
                self.rank_ = numerical_rank(Mc[: len(rows[0])], gram=G)
                w = _chebyshev_fit(Mc, vc)
        elif self.method == "ridge":
            if rows is None:
                w = ridge_dual(Ms, v, float(self.alpha), gram=G)
            else:
                Mc, vc = _collapse_squares(Ms, v, rows, distinct)
                Kc = _weighted_gram(G, rows[2])
                self.rank_ = numerical_rank(Mc, gram=Kc)
                # sum_i c_i (m_i w - vbar_i)^2 / (2 r): the rows scaled by sqrt(c_i q / r)
                # keep ridge_dual's 1 / (2 q) normalisation equal to the original 1 / (2 r)
                q = Mc.shape[0]
                f = np.sqrt(q / r)
                w = ridge_dual(Mc * f, vc * f, float(self.alpha),
                               gram=None if Kc is None else Kc * (f * f))
        return w

    def _warn(self, M: np.ndarray, v: np.ndarray, w: np.ndarray,
              Ms: np.ndarray | None = None) -> None:
        """The rank-deficiency and all-zero-weights warnings of a fit (``w`` and ``Ms``,
        the penalised fits' scaled M, in the scaled units)."""
        r, k = M.shape
        if self.warn_rank and self.method in ("l2", "linf") and self.rank_ < k:
            need = k - self.rank_
            warnings.warn(
                f"M has rank {self.rank_} < {k} features: the reward is not identified "
                f"from these {r} trajectories (the minimum-norm / an arbitrary optimal "
                f"solution is returned). Score at least {need} more trajectories with "
                "linearly independent discounted feature sums, or use method='lasso'.",
                RankDeficiencyWarning, stacklevel=5)
        if self.method in ("lasso", "enet") and not np.any(w):
            l1 = 1.0 if self.method == "lasso" else float(self.l1_ratio)
            assert Ms is not None  # the penalised fits pass their scaled M
            amax = _alpha_max(Ms, v) / l1 if l1 > 0 else np.inf
            if np.any(v) and amax <= self.alpha:
                warnings.warn(
                    f"alpha={self.alpha:g}: every weight is zero (a constant reward); "
                    f"the largest useful alpha is ||M^T v||_inf / r"
                    + ("" if l1 == 1 else " / l1_ratio")
                    + f" = {amax:.4g} for these scores (in the scaled units): choose "
                    "alpha below it", ZeroWeightsWarning, stacklevel=5)

    def _fit_lasso(self, Ms: np.ndarray, v: np.ndarray, scale: np.ndarray) -> np.ndarray:
        r, k = Ms.shape
        # Columns that are zero in every trajectory have weight 0 at the
        # optimum; leaving them out of the solve changes nothing but time.
        used = np.flatnonzero(np.any(Ms != 0, axis=0))
        w = np.zeros(k)
        init = None
        if (self.warm_start and getattr(self, "coef_", None) is not None
                and self.coef_.shape == (k,)):
            init = (self.coef_ * scale)[used]
        if used.size:
            res = lasso(Ms[:, used], v, float(self.alpha), tol=float(self.tol),
                        max_iter=int(self.max_iter), coef_init=init)
            w[used] = res.coef
        else:
            res = lasso(np.zeros((r, 1)), v, float(self.alpha), tol=float(self.tol))
        self.duality_gap_ = float(res.relative_gap)
        self.n_iter_ = int(res.n_iter)
        self.converged_ = bool(res.converged)
        return w

    def _fit_enet(self, Ms: np.ndarray, v: np.ndarray) -> np.ndarray:
        k = Ms.shape[1]
        used = np.flatnonzero(np.any(Ms != 0, axis=0))
        w = np.zeros(k)
        if used.size:
            res = elastic_net(Ms[:, used], v, float(self.alpha), float(self.l1_ratio),
                              tol=float(self.tol), max_iter=max(int(self.max_iter), 500))
            w[used] = res.coef
            self.duality_gap_ = float(res.relative_gap)
            self.n_iter_ = int(res.n_iter)
            self.converged_ = bool(res.converged)
        else:
            self.duality_gap_ = 0.0
        return w


class DMIRLCV(ParameterConstraintsMixin, ScoreRegressorMixin, BaseEstimator):
    """DM-IRL with the penalty ``alpha`` chosen by cross-validation on the scores.

    The learner has the judge's scores, so choosing ``alpha`` by how well
    held-out scores are predicted needs no ground truth (docs/design.md,
    "Findings": at eta = 2 the expanded pool wants a much larger alpha than the
    paper's 1e-3).

    Parameters
    ----------
    method : {"ridge", "lasso", "enet"}
        As in :class:`DMIRL`.
    alphas : int or (q,) array
        Candidate penalties, or how many of them on the default grid: a
        geometric grid from ``alpha_hi`` down to ``alpha_hi * alpha_ratio``,
        where ``alpha_hi`` is ``||M^T v||_inf / (r l1_ratio)`` (every weight
        zero above it) for the lasso and the elastic net and
        ``lambda_max(M M^T) / r`` (the largest eigenvalue of the scaled Gram
        matrix: all weights shrunk by half or more) for ridge.
    alpha_ratio : float
        Smallest over largest alpha of the default grid.
    cv : int or None
        Folds of :class:`sklearn.model_selection.KFold` (in order, no
        shuffling: the trajectories are exchangeable). None: exact
        leave-one-out for ridge (closed form: residual ``e_i / (1 - H_ii)``
        of the hat matrix ``H = K (K + r alpha I)^{-1}``, ``K = M M^T``, for
        every alpha from one eigendecomposition) and 5 folds otherwise.
        Identical rows of ``M`` (a trajectory scored by several judges) are left
        out together: leave-one-trajectory-out, and folds of
        :class:`sklearn.model_selection.GroupKFold`; ``cv_mse_`` is still the
        mean squared error per score.
    l1_ratio, feature_scale, tol, max_iter
        As in :class:`DMIRL`.
    column_scaling : {"auto", "max", "none"}
        Deprecated former name of ``feature_scale`` (as in :class:`DMIRL`).

    Attributes
    ----------
    alpha_ : float
        The chosen penalty (smallest mean squared error of held-out scores;
        ties, to a relative 1e-12, go to the larger alpha: the simpler model).
    alphas_ : (q,) ndarray
        The candidates, decreasing.
    cv_mse_ : (q,) ndarray
        Mean squared error of the held-out scores per candidate.
    best_estimator_ : DMIRL
        Refitted on all trajectories with ``alpha_``.
    coef_, scale_, residual_, rank_, duality_gap_, converged_
        Those of ``best_estimator_``.

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> rng = np.random.default_rng(0)
    >>> M = rng.random((12, 4))                        # discounted feature sums
    >>> v = M @ np.array([2.0, 0.0, -1.0, 0.5]) + 0.01 * rng.standard_normal(12)
    >>> cv = dmirl.DMIRLCV(method="ridge", cv=4).fit(M, v)
    >>> cv.coef_.shape, bool(cv.alpha_ > 0)
    ((4,), True)
    >>> bool(np.allclose(cv.coef_, [2.0, 0.0, -1.0, 0.5], atol=0.1))
    True
    """

    _parameter_constraints = {
        "method": [Options(*_PENALISED)],
        "alphas": [Interval(numbers.Integral, 1, None), "array-like"],
        "alpha_ratio": [Interval(numbers.Real, 0, 1, closed="neither")],
        "cv": [Interval(numbers.Integral, 2, None), None],
        **_COMMON_CONSTRAINTS,
    }

    def __init__(self, method: str = "ridge", alphas: Any = 16, alpha_ratio: float = 1e-6,
                 cv: Any = None, l1_ratio: float = 0.5, feature_scale: Any = "auto",
                 column_scaling: Any = DEPRECATED, tol: float = 1e-6, max_iter: int = 1000):
        self.method = method
        self.alphas = alphas
        self.alpha_ratio = alpha_ratio
        self.cv = cv
        self.l1_ratio = l1_ratio
        self.feature_scale = feature_scale
        self.column_scaling = column_scaling
        self.tol = tol
        self.max_iter = max_iter

    def _base(self, alpha: float, scaling: Any) -> DMIRL:
        return DMIRL(method=self.method, alpha=float(alpha), l1_ratio=self.l1_ratio,
                     feature_scale=scaling, tol=self.tol, max_iter=self.max_iter,
                     warn_rank=False)

    def _grid(self, Ms: np.ndarray, v: np.ndarray, K: np.ndarray | None) -> np.ndarray:
        if not isinstance(self.alphas, numbers.Integral):
            alphas = np.asarray(self.alphas, dtype=np.float64).ravel()
            if alphas.size == 0 or not np.all(np.isfinite(alphas) & (alphas > 0)):
                raise ValueError("alphas: expected positive finite penalties, got "
                                 f"{self.alphas!r}")
            return np.sort(alphas)[::-1]
        r = Ms.shape[0]
        if self.method == "ridge":
            assert K is not None  # ridge's grid comes from the Gram matrix it is given
            hi = float(np.linalg.eigvalsh(K)[-1]) / r
        else:
            l1 = 1.0 if self.method == "lasso" else max(float(self.l1_ratio), 1e-3)
            hi = _alpha_max(Ms, v) / l1
        hi = hi if hi > 0 else 1.0
        return np.geomspace(hi, hi * float(self.alpha_ratio), int(self.alphas))

    @fit_context
    def fit(self, X: Any, y: Any, *, design: RowDesign | None = None) -> DMIRLCV:
        """Choose ``alpha`` on the scores, then refit on all trajectories.

        Parameters
        ----------
        X : (r, k) array
            ``M``.
        y : (r,) array
            The scores ``v``.
        design : dmirl.linalg.RowDesign, optional
            ``RowDesign(M)`` of this very ``X``: its repeated rows and Gram matrices
            are used by the leave-one-out and by the refit (see :meth:`DMIRL.fit`).

        Returns
        -------
        self
        """
        scaling = _feature_scale(self)
        M, v = validate_scored(self, X, y, distinct=_design_rows(design, X))
        _check_design(design, M)
        scale = column_divisor(scaling, M)
        r = M.shape[0]
        # A trajectory scored several times is left out whole: otherwise its other
        # scores stay in the training rows and the error left out looks too small.
        loo = self.cv is None and self.method == "ridge"
        if design is not None and loo:
            rows, Ms = design.repeats, None  # only the distinct rows are needed
        else:
            Ms = M / scale
            rows = repeated_rows(Ms) if design is None else design.repeats
        with single_threaded_blas():  # tiny BLAS calls: threads only contend
            if rows is not None and loo:
                # leave-one-trajectory-out = leave-one-out on the collapsed rows (the
                # count-weighted means, scaled by sqrt(q / r) to keep the 1 / (2 r)
                # normalisation), plus the scores' spread within trajectories
                f = np.sqrt(rows[0].size / r)
                if design is not None:  # the collapsed rows are not needed, their Gram is
                    vc = _collapsed_scores(v, rows)[0] * f
                    K = _weighted_gram(design.gram(scale), rows[2]) * (f * f)
                    Mc = design.distinct  # ridge's grid reads only its shape (q, k)
                else:
                    assert Ms is not None  # made above when there is no design
                    Mc, vc = _collapse_squares(Ms, v, rows)
                    Mc, vc = Mc * f, vc * f
                    K = Mc @ Mc.T
                alphas = self._grid(Mc, vc, K)
                within = v - (vc / f / np.sqrt(rows[2]))[rows[1]]
                mse = _ridge_loo_mse(K, vc, alphas) + float(within @ within) / r
            else:
                if Ms is None:  # design given, no repeated rows
                    assert design is not None
                    Ms = design.distinct / scale
                if self.method != "ridge":
                    K = None  # only ridge's grid uses it
                elif design is not None and rows is None:
                    K = design.gram(scale)
                else:
                    K = Ms @ Ms.T
                alphas = self._grid(Ms, v, K)
                if self.cv is None and self.method == "ridge":
                    mse = _ridge_loo_mse(K, v, alphas)
                else:
                    groups = None if rows is None else rows[1]
                    mse = self._kfold_mse(Ms, v, alphas, 5 if self.cv is None else self.cv,
                                          groups)
        best = int(np.flatnonzero(mse <= mse.min() * (1 + 1e-12))[0])
        self.alphas_, self.cv_mse_, self.alpha_ = alphas, mse, float(alphas[best])
        est = self._base(self.alpha_, scaling)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ZeroWeightsWarning)
            est.fit(M, v, design=design)
        self.best_estimator_ = est
        for name in ("coef_", "scale_", "residual_", "rank_", "duality_gap_",
                     "converged_", "n_iter_"):
            setattr(self, name, getattr(est, name))
        return self

    def _kfold_mse(self, Ms: np.ndarray, v: np.ndarray, alphas: np.ndarray, cv: int,
                   groups: np.ndarray | None = None) -> np.ndarray:
        from sklearn.model_selection import GroupKFold, KFold
        r = Ms.shape[0]
        if r < 2:
            raise ValueError("M: cross-validation needs at least 2 trajectories (rows), got "
                             "1 sample")
        if groups is None:
            folds = KFold(min(int(cv), r)).split(Ms)
        else:  # the scores of one trajectory stay in one fold
            n_groups = int(groups.max()) + 1
            if n_groups < 2:
                raise ValueError("M: cross-validation needs at least 2 distinct "
                                 "trajectories (rows); every row is the same")
            folds = GroupKFold(min(int(cv), n_groups)).split(Ms, groups=groups)
        err = np.zeros(alphas.size)
        for train, test in folds:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", LassoConvergenceWarning)
                warnings.simplefilter("ignore", ZeroWeightsWarning)
                W = self._fold_coefs(Ms[train], v[train], alphas)
            err += ((Ms[test] @ W - v[test][:, None]) ** 2).sum(axis=0)
        return np.asarray(err / r)

    def _fold_coefs(self, Ms: np.ndarray, v: np.ndarray, alphas: np.ndarray) -> np.ndarray:
        """(k, q) weights on the scaled features for every alpha, one fold."""
        k = Ms.shape[1]
        used = np.flatnonzero(np.any(Ms != 0, axis=0))
        W = np.zeros((k, alphas.size))
        if used.size == 0:
            return W
        X = Ms[:, used]
        if self.method == "lasso":
            path = lasso_path(X, v, alphas, tol=float(self.tol), max_iter=int(self.max_iter))
            order = np.argsort(-np.asarray(path.alphas))
            W[used] = np.asarray(path.coefs)[:, order]
        elif self.method == "enet":
            for q, a in enumerate(alphas):
                W[used, q] = elastic_net(X, v, a, float(self.l1_ratio), tol=float(self.tol),
                                         max_iter=max(int(self.max_iter), 500),
                                         warn=False).coef
        else:
            for q, a in enumerate(alphas):
                W[used, q] = ridge_dual(X, v, a)
        return W


def _ridge_loo_mse(K: np.ndarray, v: np.ndarray, alphas: np.ndarray) -> np.ndarray:
    """Exact leave-one-out MSE of the dual ridge for every alpha (one eigendecomposition).

    With the Gram matrix of the scaled ``M``, ``K = M M^T = U diag(d) U^T``, the hat
    matrix of alpha is ``H = U diag(d / (d + r alpha)) U^T`` and the left-out residual of
    trajectory i is ``(v_i - (H v)_i) / (1 - H_ii)`` (the ridge fitted
    without i predicts ``v_i`` with exactly this error).
    """
    r = K.shape[0]
    d, U = np.linalg.eigh(K)
    d = np.maximum(d, 0.0)
    Uv = U.T @ v
    G = d[None, :] / (d[None, :] + r * alphas[:, None])        # (q, r)
    fitted = (G * Uv[None, :]) @ U.T                            # (q, r)
    H_ii = G @ (U.T ** 2)                                       # (q, r)
    loo = (v[None, :] - fitted) / np.maximum(1.0 - H_ii, 1e-15)
    return np.asarray((loo ** 2).mean(axis=1))


def _design_rows(design: RowDesign | None, X: Any) -> np.ndarray | None:
    """The distinct rows of a plausible ``design`` of ``X`` (same shape), else None."""
    if isinstance(design, RowDesign) and design.shape == np.shape(X):
        return design.distinct
    return None


def _check_design(design: RowDesign | None, M: np.ndarray) -> None:
    """Refuse a ``design`` that is not a :class:`~dmirl.linalg.RowDesign` of ``M``'s shape."""
    if design is None:
        return
    if not isinstance(design, RowDesign):
        raise TypeError(f"design: expected a dmirl.linalg.RowDesign, got "
                        f"{type(design).__name__}")
    if design.shape != M.shape:
        raise ValueError(f"design: made for M of shape {design.shape}, but M has shape "
                         f"{M.shape}")


def _weighted_gram(G: np.ndarray | None, counts: np.ndarray) -> np.ndarray | None:
    """``diag(sqrt c) G diag(sqrt c)``: the Gram matrix of the collapsed rows
    ``sqrt(c_i) x_i`` (:func:`_collapse_squares`) from that of the ``x_i``; None stays None."""
    if G is None:
        return None
    root = np.sqrt(counts)
    return np.asarray(G * root[:, None] * root[None, :])


def _collapsed_scores(v: np.ndarray, rows: tuple[np.ndarray, np.ndarray, np.ndarray]
                      ) -> tuple[np.ndarray, np.ndarray]:
    """``sqrt(c_i) vbar_i`` (q,) and ``sqrt(c_i)`` (q,): :func:`_collapse_squares`'s
    scores and row weights, without the rows."""
    _, inverse, counts = rows
    vbar = np.bincount(inverse, weights=v, minlength=counts.size) / counts
    root = np.sqrt(counts)
    return vbar * root, root


def _collapse_squares(M: np.ndarray, v: np.ndarray, rows: Any, distinct: bool = False
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Distinct rows for a sum of squares: ``sqrt(c_i) m_i`` and ``sqrt(c_i) vbar_i``.

    ``sum_j (m_i w - v_ij)^2 = c_i (m_i w - vbar_i)^2 + const`` for the ``c_i`` repeats
    of row ``m_i`` with mean score ``vbar_i``: the same minimisers, hence the same
    minimum-norm solution, from q instead of r rows. ``distinct``: ``M`` is already
    the ``(q, k)`` distinct rows (``M[first]``).
    """
    vc, root = _collapsed_scores(v, rows)
    return (M if distinct else M[rows[0]]) * root[:, None], vc


def _collapse_extremes(M: np.ndarray, v: np.ndarray, rows: Any, distinct: bool = False
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Distinct rows for a maximum of ``|m_i w - v_ij|``: each with its lowest and highest
    score (``max_j |m w - v_j| = max(|m w - min_j v_j|, |m w - max_j v_j|)``).
    ``distinct``: ``M`` is already the distinct rows."""
    first, inverse, counts = rows
    lo = np.full(counts.size, np.inf)
    hi = np.full(counts.size, -np.inf)
    np.minimum.at(lo, inverse, v)
    np.maximum.at(hi, inverse, v)
    Mq = M if distinct else M[first]
    return np.vstack([Mq, Mq]), np.concatenate([lo, hi])


def _min_norm_lstsq(M: np.ndarray, v: np.ndarray, gram: np.ndarray | None = None
                    ) -> np.ndarray:
    """Minimum-norm least squares ``pinv(M) @ v`` (numpy's ``lstsq`` cut-off).

    For a wide ``M (r, k)``, ``k > r``: with ``M^T = Q R`` (thin QR, ``Q (k, r)``),
    ``M = R^T Q^T``; the minimum-norm solution lies in the range of ``Q`` and is
    ``Q z`` with ``z`` the minimum-norm solution of the ``r x r`` system ``R^T z = v``
    (an SVD of ``R``). This costs O(k r^2) instead of an SVD of the wide matrix.
    ``gram``, ``M M^T`` when already made, is used where the Gram path is taken.
    """
    r, k = M.shape
    rcond = np.finfo(float).eps * max(r, k)
    if k <= r:
        return np.asarray(np.linalg.lstsq(M, v, rcond=rcond)[0])
    if k * r * r > _QR_WORK:
        return _min_norm_by_gram(M, v, gram)
    Q, R = scipy.linalg.qr(M.T, mode="economic", check_finite=False)
    return np.asarray(Q @ np.linalg.lstsq(R.T, v, rcond=rcond)[0])


#: Above this ``k r^2``, the wide minimum-norm solve uses the Gram matrix (one BLAS-3
#: product) instead of the Householder QR, whose panels run at BLAS-2 speed: about
#: 10x faster at 63,056 x 200 (the judge's refit on the expanded pool).
_QR_WORK = 2e9


def _min_norm_by_gram(M: np.ndarray, v: np.ndarray, gram: np.ndarray | None = None,
                      row_weight: np.ndarray | None = None,
                      scale: np.ndarray | None = None) -> np.ndarray:
    """``pinv(M) @ v = M^T G^+ v`` for a large wide ``M (r, k)``, ``G = M M^T (r, r)``.

    ``G^+`` keeps the directions :func:`~dmirl.linalg.numerical_rank` counts (singular
    values above ``sqrt(max(r, k) eps)`` times the largest), so weaker directions,
    which the rank already calls missing, carry no weight (the QR path's cut-off is
    ``max(r, k) eps``). One step of iterative refinement (semi-normal equations)
    brings the residual to the QR's accuracy in the directions kept. ``gram`` is
    ``G`` when already made. ``row_weight (r,)`` and ``scale (k,)``: the matrix is
    ``diag(row_weight) M diag(1 / scale)``, applied without forming it (``gram`` is
    then required, and is that matrix's).
    """
    a, s = row_weight, scale

    def times(w: np.ndarray) -> np.ndarray:  # the matrix times w (k,)
        out = M @ (w if s is None else w / s)
        return np.asarray(out if a is None else a * out)

    def transposed(z: np.ndarray) -> np.ndarray:  # the matrix transposed times z (r,)
        out = M.T @ (z if a is None else a * z)
        return np.asarray(out if s is None else out / s)

    d, U = np.linalg.eigh(M @ M.T if gram is None else gram)
    keep = d > max(float(d[-1]), 0.0) * rank_tolerance(M.shape) ** 2
    if not keep.any():
        return np.zeros(M.shape[1])
    Uk = U[:, keep]
    Ud = Uk / d[keep]

    def solve(rhs: np.ndarray) -> np.ndarray:
        return transposed(Ud @ (Uk.T @ rhs))

    w = solve(v)
    return np.asarray(w + solve(v - times(w)))


def _alpha_max(M: np.ndarray, v: np.ndarray) -> float:
    """``||M^T v||_inf / r``: the smallest L1 penalty with all-zero weights."""
    return float(np.abs(M.T @ v).max() / M.shape[0]) if M.size else 0.0


def _chebyshev_fit(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``argmin_w ||M w - v||_inf`` as an LP over ``(w, t)``: min t, |M w - v| <= t."""
    r, k = M.shape
    c = np.zeros(k + 1)
    c[-1] = 1.0
    ones = np.ones((r, 1))
    A_ub = np.block([[M, -ones], [-M, -ones]])
    b_ub = np.concatenate([v, -v])
    bounds = [(None, None)] * k + [(0, None)]
    res = linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=bounds, method="highs")
    if res.status != 0:
        raise RuntimeError(f"linf fit: the LP solver failed ({res.message})")
    return np.asarray(res.x[:k])

