"""DM-IRL estimators: regress judges' scores on discounted feature sums (SPEC §1).

``DMIRL`` is a scikit-learn regressor whose samples are trajectories: ``X``
is the ``(r, k)`` matrix ``M`` of discounted accrued features ``psi(tau_i)``
and ``y`` the scores ``v``. Fitting finds ``w_hat = argmin_w ||M w - v||``
in one of the paper's three norms (``l2``, ``linf``, ``lasso``) or with a
ridge / elastic-net penalty for wide ``M``; the learned state reward is
``Phi @ coef_``. ``DMIRLCV`` chooses the penalty by cross-validation on the
scores. Features are scaled by a per-feature divisor computed from ``Phi``
(:mod:`dmirl.scaling`), passed as ``feature_scale``.
"""

from __future__ import annotations

import numbers
import warnings

import numpy as np
import scipy.linalg
from scipy.optimize import linprog
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.utils.validation import check_is_fitted, validate_data

from ._validation import as_features, check_finite, check_positive_int, describe_indices
from .linalg import numerical_rank as _numerical_rank  # the one rank, shared with bounds

__all__ = ["DMIRL", "DMIRLCV", "RankDeficiencyWarning", "ZeroWeightsWarning"]


class RankDeficiencyWarning(UserWarning):
    """M has lower rank than the number of features: the reward is not identified."""


class ZeroWeightsWarning(UserWarning):
    """The penalty is so large that every weight is zero (a constant reward)."""


_METHODS = ("l2", "linf", "lasso", "ridge", "enet")
_PENALISED = ("lasso", "ridge", "enet")
_SCALINGS = ("auto", "max", "none")


def validate_scored(estimator, X, y=None, reset=True):
    """Validate ``M = X (r, k)`` and scores ``y (r,)`` for a DM-IRL estimator.

    scikit-learn's conversions and checks (``validate_data``, which records
    ``n_features_in_`` when ``reset``), then ours: strings, complex and 1-D
    input refused with a short message, non-finite values named. Errors name
    the argument as the user knows it: ``M`` for X (the discounted feature
    sums) and ``scores`` for y. A sparse M is refused (scikit-learn's sparse tag
    is False); an estimator that accepts one densifies it first.
    Shared by every estimator that regresses scores on M.
    """
    if reset and y is None:
        raise ValueError(f"scores: {type(estimator).__name__} requires y to be passed, but the "
                         "target y is None (pass one score per trajectory)")
    _check_array_kind(X, "M", 2, "(r trajectories, k features)")
    if y is not None:
        _check_array_kind(y, "scores", 1, "(r,)")
        try:
            y_float = np.asarray(y, dtype=np.float64)
        except (TypeError, ValueError):
            y_float = None  # let scikit-learn explain what is wrong
        if y_float is not None:
            check_finite(y_float, "scores")
    try:
        if reset:
            M, v = validate_data(estimator, X, y, dtype=np.float64, y_numeric=True,
                                 accept_sparse=False, ensure_all_finite=False,
                                 reset=True)
        else:
            M = validate_data(estimator, X, dtype=np.float64, accept_sparse=False,
                              ensure_all_finite=False, reset=False)
            v = None
    except TypeError as exc:
        raise TypeError(f"M: {exc}") from None
    except ValueError as exc:
        msg = str(exc)
        if "inconsistent numbers of samples" in msg:
            raise ValueError(f"scores: got {np.shape(y)[0]} scores for "
                             f"{np.shape(X)[0]} trajectories (rows of M)") from None
        raise ValueError(f"M: {msg}") from None
    check_finite(M, "M")
    if v is not None:
        check_finite(v, "scores")
    return M, v


class DMIRL(RegressorMixin, BaseEstimator):
    """Distance Minimization IRL: ``w_hat = argmin_w ||M w - v||`` (SPEC §1).

    Parameters
    ----------
    method : {"l2", "linf", "lasso"}
        ``"l2"``: least squares, the minimum-norm solution when ``M`` is rank
        deficient. ``"linf"``: Chebyshev (L-infinity) regression, solved as
        the linear program ``min t s.t. -t <= M w - v <= t`` (HiGHS); it makes
        the fit residual ``eps`` of Theorem 1 as small as possible.
        ``"lasso"``: ``min_w (1 / (2 r)) ||M w - v||_2^2 + alpha ||w||_1``
        (scikit-learn's scaling, r = number of trajectories), solved exactly,
        certified by its duality gap, for feature pools much larger than r.
        ``"ridge"``: ``min_w (1 / (2 r)) ||M w - v||_2^2 + (alpha / 2) ||w||_2^2``
        in the dual form ``w = M^T (M M^T + r alpha I)^{-1} v`` (O(r^2 k)).
        ``"enet"``: ``(1 / (2 r)) ||M w - v||^2 + alpha l1_ratio ||w||_1 +
        (alpha (1 - l1_ratio) / 2) ||w||^2`` (scikit-learn's ``ElasticNet``
        scaling), solved by semismooth Newton on its dual, certified by its
        duality gap (:mod:`dmirl._enet`).
    alpha : float
        Penalty of ``"lasso"`` (1e-3 as in the paper), ``"ridge"`` and
        ``"enet"``, > 0 for them; ignored by ``"l2"`` and ``"linf"``.
    column_scaling : {"auto", "max", "none"}
        Scaling computed from ``M`` itself (the older behaviour; prefer
        ``feature_scale``). ``"max"`` divides every column of ``M`` by its
        largest absolute value before fitting (``coef_`` is reported in the
        original units); ``"auto"`` means ``"max"`` for lasso and ``"none"``
        otherwise, unless ``feature_scale`` is given. Centring is never done:
        the scores' constant offset must stay representable (SPEC §7).
    tol : float
        Relative duality-gap tolerance of the lasso solver.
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
    feature_scale : (k,) array, FeatureScaler or None
        Per-feature divisor ``s`` computed from ``Phi``
        (:func:`dmirl.scaling.feature_scale`, or a fitted
        :class:`dmirl.scaling.FeatureScaler`): the fit runs on ``M / s`` and
        ``coef_`` is returned in the original units (``coef_ = u / s``), so
        ``M @ coef_`` and ``Phi @ coef_`` are the predictions on the scaled
        copies. Overrides ``column_scaling`` (which must then be ``"auto"``).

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
        then warns with :class:`dmirl._lasso.LassoConvergenceWarning`).
    """

    def __init__(self, method="l2", alpha=1e-3, column_scaling="auto", tol=1e-6,
                 max_iter=1000, warn_rank=True, warm_start=False, l1_ratio=0.5,
                 feature_scale=None):
        self.method = method
        self.alpha = alpha
        self.column_scaling = column_scaling
        self.tol = tol
        self.max_iter = max_iter
        self.warn_rank = warn_rank
        self.warm_start = warm_start
        self.l1_ratio = l1_ratio
        self.feature_scale = feature_scale

    # -- scikit-learn plumbing ----------------------------------------------
    def _check_params(self):
        if self.method not in _METHODS:
            raise ValueError(f"method: must be one of {_METHODS}, got {self.method!r}")
        if self.column_scaling not in _SCALINGS:
            raise ValueError(f"column_scaling: must be one of {_SCALINGS}, got "
                             f"{self.column_scaling!r}")
        if (isinstance(self.alpha, bool) or not isinstance(self.alpha, numbers.Real)
                or not np.isfinite(self.alpha) or self.alpha < 0):
            raise ValueError(f"alpha: must be a finite number >= 0, got {self.alpha!r}")
        if self.method in _PENALISED and self.alpha == 0:
            raise ValueError(f"alpha: must be > 0 for method={self.method!r} (alpha = 0 "
                             "is least squares: use method='l2')")
        if self.method == "enet" and (
                isinstance(self.l1_ratio, bool) or not isinstance(self.l1_ratio, numbers.Real)
                or not 0 <= self.l1_ratio < 1):
            raise ValueError(f"l1_ratio: must be a number in [0, 1) for method='enet' "
                             f"(1 is the lasso), got {self.l1_ratio!r}")
        if self.feature_scale is not None and self.column_scaling != "auto":
            raise ValueError("feature_scale, column_scaling: give one of them, not both "
                             f"(got column_scaling={self.column_scaling!r})")
        if not (isinstance(self.tol, numbers.Real) and self.tol > 0):
            raise ValueError(f"tol: must be a positive number, got {self.tol!r}")
        check_positive_int(self.max_iter, "max_iter")

    def _validate(self, X, y=None, reset=True):
        return validate_scored(self, X, y, reset)

    def fit(self, X, y) -> DMIRL:
        """Fit ``w_hat`` to scores.

        Parameters
        ----------
        X : (r, k) array
            ``M``: row i is ``psi(tau_i)`` (see
            :func:`dmirl.discounted_feature_sums`).
        y : (r,) array
            The judge's scores ``v``.

        Returns
        -------
        self
        """
        self._check_params()
        M, v = self._validate(X, y)
        from ._lasso import _single_threaded_blas
        with _single_threaded_blas():  # tiny BLAS calls: threads only contend
            return self._fit(M, v)

    def _fit(self, M, v):
        r, k = M.shape
        scale = self._scale(M)
        Ms = M / scale
        self.rank_ = _numerical_rank(Ms)
        self.duality_gap_ = None
        self.n_iter_ = 1
        self.converged_ = True
        if self.method == "l2":
            w = _min_norm_lstsq(Ms, v)
        elif self.method == "linf":
            w = _chebyshev_fit(Ms, v)
        elif self.method == "ridge":
            from ._enet import ridge_dual
            w = ridge_dual(Ms, v, float(self.alpha))
        elif self.method == "enet":
            w = self._fit_enet(Ms, v)
        else:
            w = self._fit_lasso(Ms, v, scale)
        self.coef_ = w / scale
        self.scale_ = scale
        self.residual_ = float(np.abs(M @ self.coef_ - v).max())
        if self.warn_rank and self.method in ("l2", "linf") and self.rank_ < k:
            need = k - self.rank_
            warnings.warn(
                f"M has rank {self.rank_} < {k} features: the reward is not identified "
                f"from these {r} trajectories (the minimum-norm / an arbitrary optimal "
                f"solution is returned). Score at least {need} more trajectories with "
                "linearly independent discounted feature sums, or use method='lasso'.",
                RankDeficiencyWarning, stacklevel=3)
        if self.method in ("lasso", "enet") and not np.any(w):
            l1 = 1.0 if self.method == "lasso" else float(self.l1_ratio)
            amax = _alpha_max(Ms, v) / l1 if l1 > 0 else np.inf
            if np.any(v) and amax <= self.alpha:
                warnings.warn(
                    f"alpha={self.alpha:g}: every weight is zero (a constant reward); "
                    f"the largest useful alpha is ||M^T v||_inf / r"
                    + ("" if l1 == 1 else " / l1_ratio")
                    + f" = {amax:.4g} for these scores (in the scaled units): choose "
                    "alpha below it", ZeroWeightsWarning, stacklevel=3)
        return self

    def _scale(self, M):
        """The per-feature divisor used for this fit (``feature_scale`` or from M)."""
        k = M.shape[1]
        if self.feature_scale is not None:
            s = getattr(self.feature_scale, "scale_", self.feature_scale)
            try:
                s = np.asarray(s, dtype=np.float64)
            except (TypeError, ValueError):
                raise TypeError("feature_scale: expected a (k,) array of positive numbers "
                                "or a fitted FeatureScaler") from None
            if s.shape != (k,):
                raise ValueError(f"feature_scale: expected shape ({k},) for {k} features, "
                                 f"got {s.shape}")
            if not np.all(np.isfinite(s) & (s > 0)):
                raise ValueError("feature_scale: every scale must be positive and finite "
                                 f"({describe_indices(~(np.isfinite(s) & (s > 0)))})")
            return s
        scaling = self.column_scaling
        if scaling == "auto":
            scaling = "max" if self.method == "lasso" else "none"
        if scaling == "max":
            scale = np.abs(M).max(axis=0)
            scale[scale == 0] = 1.0
            return scale
        return np.ones(k)

    def _fit_lasso(self, Ms, v, scale):
        from ._lasso import lasso
        r, k = Ms.shape
        # Columns that are zero in every trajectory have weight 0 at the
        # optimum; leaving them out of the solve changes nothing but time
        # (a third of the expanded terrain pool is zero on a few walks).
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

    def _fit_enet(self, Ms, v):
        from ._enet import elastic_net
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

    def predict(self, X) -> np.ndarray:
        """Predicted scores ``M @ coef_``: (r,) for ``X = M (r, k)``."""
        check_is_fitted(self, "coef_")
        M, _ = self._validate(X, reset=False)
        return M @ self.coef_

    def reward(self, features) -> np.ndarray:
        """The learned state reward ``R_hat = Phi @ coef_``.

        Parameters
        ----------
        features : (S, k) array or sparse
            ``Phi`` of the MDP the reward is used in (possibly another MDP than
            the one the trajectories came from: the reward transfers).

        Returns
        -------
        (S,) ndarray
        """
        check_is_fitted(self, "coef_")
        Phi = as_features(features, "features")
        if Phi.shape[1] != self.n_features_in_:
            raise ValueError(f"features: has {Phi.shape[1]} columns, but DMIRL was "
                             f"fitted with {self.n_features_in_} features")
        return np.asarray(Phi @ self.coef_).ravel()


class DMIRLCV(RegressorMixin, BaseEstimator):
    """DM-IRL with the penalty ``alpha`` chosen by cross-validation on the scores.

    The learner has the judge's scores, so choosing ``alpha`` by how well
    held-out scores are predicted needs no ground truth (SPEC §7: at eta = 2
    the expanded pool wants a much larger alpha than the paper's 1e-3).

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
    l1_ratio, feature_scale, column_scaling, tol, max_iter
        As in :class:`DMIRL`.

    Attributes
    ----------
    alpha_ : float
        The chosen penalty (smallest mean squared error of held-out scores;
        ties go to the larger alpha).
    alphas_ : (q,) ndarray
        The candidates, decreasing.
    cv_mse_ : (q,) ndarray
        Mean squared error of the held-out scores per candidate.
    best_estimator_ : DMIRL
        Refitted on all trajectories with ``alpha_``.
    coef_, scale_, residual_, rank_, duality_gap_, converged_
        Those of ``best_estimator_``.
    """

    def __init__(self, method="ridge", alphas=16, alpha_ratio=1e-6, cv=None,
                 l1_ratio=0.5, feature_scale=None, column_scaling="auto", tol=1e-6,
                 max_iter=1000):
        self.method = method
        self.alphas = alphas
        self.alpha_ratio = alpha_ratio
        self.cv = cv
        self.l1_ratio = l1_ratio
        self.feature_scale = feature_scale
        self.column_scaling = column_scaling
        self.tol = tol
        self.max_iter = max_iter

    def _base(self, alpha):
        return DMIRL(method=self.method, alpha=float(alpha), l1_ratio=self.l1_ratio,
                     feature_scale=self.feature_scale, column_scaling=self.column_scaling,
                     tol=self.tol, max_iter=self.max_iter, warn_rank=False)

    def _grid(self, Ms, v, K):
        if not isinstance(self.alphas, numbers.Integral):
            alphas = np.asarray(self.alphas, dtype=np.float64).ravel()
            if alphas.size == 0 or not np.all(np.isfinite(alphas) & (alphas > 0)):
                raise ValueError("alphas: expected positive finite penalties, got "
                                 f"{self.alphas!r}")
            return np.sort(alphas)[::-1]
        if isinstance(self.alphas, bool) or self.alphas < 1:
            raise ValueError(f"alphas: must be a positive count or an array, got "
                             f"{self.alphas!r}")
        if not (isinstance(self.alpha_ratio, numbers.Real) and 0 < self.alpha_ratio < 1):
            raise ValueError(f"alpha_ratio: must lie in (0, 1), got {self.alpha_ratio!r}")
        r = Ms.shape[0]
        if self.method == "ridge":
            hi = float(np.linalg.eigvalsh(K)[-1]) / r
        else:
            l1 = 1.0 if self.method == "lasso" else max(float(self.l1_ratio), 1e-3)
            hi = _alpha_max(Ms, v) / l1
        hi = hi if hi > 0 else 1.0
        return np.geomspace(hi, hi * float(self.alpha_ratio), int(self.alphas))

    def fit(self, X, y):
        """Choose ``alpha`` on the scores, then refit on all trajectories.

        Parameters
        ----------
        X : (r, k) array
            ``M``.
        y : (r,) array
            The scores ``v``.

        Returns
        -------
        self
        """
        if self.method not in _PENALISED:
            raise ValueError(f"method: must be one of {_PENALISED}, got {self.method!r}")
        probe = self._base(1.0)
        probe._check_params()
        M, v = probe._validate(X, y)
        self.n_features_in_ = probe.n_features_in_
        if hasattr(probe, "feature_names_in_"):
            self.feature_names_in_ = probe.feature_names_in_
        r = M.shape[0]
        scale = probe._scale(M)
        Ms = M / scale
        from ._lasso import _single_threaded_blas
        with _single_threaded_blas():  # tiny BLAS calls: threads only contend
            K = Ms @ Ms.T
            alphas = self._grid(Ms, v, K)
            if self.cv is None and self.method == "ridge":
                mse = _ridge_loo_mse(K, v, alphas)
            else:
                mse = self._kfold_mse(Ms, v, alphas, 5 if self.cv is None else self.cv)
        best = int(np.flatnonzero(mse <= mse.min() * (1 + 1e-12))[0])
        self.alphas_, self.cv_mse_, self.alpha_ = alphas, mse, float(alphas[best])
        est = self._base(self.alpha_)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ZeroWeightsWarning)
            est.fit(M if r else X, v)
        self.best_estimator_ = est
        for name in ("coef_", "scale_", "residual_", "rank_", "duality_gap_",
                     "converged_", "n_iter_"):
            setattr(self, name, getattr(est, name))
        return self

    def _kfold_mse(self, Ms, v, alphas, cv):
        from sklearn.model_selection import KFold
        r = Ms.shape[0]
        if isinstance(cv, bool) or not isinstance(cv, numbers.Integral) or cv < 2:
            raise ValueError(f"cv: must be an integer >= 2 or None, got {self.cv!r}")
        if r < 2:
            raise ValueError("M: cross-validation needs at least 2 trajectories (rows), got "
                             "1 sample")
        folds = KFold(min(int(cv), r)).split(Ms)
        err = np.zeros(alphas.size)
        from ._lasso import LassoConvergenceWarning
        for train, test in folds:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", LassoConvergenceWarning)
                warnings.simplefilter("ignore", ZeroWeightsWarning)
                W = self._fold_coefs(Ms[train], v[train], alphas)
            err += ((Ms[test] @ W - v[test][:, None]) ** 2).sum(axis=0)
        return err / r

    def _fold_coefs(self, Ms, v, alphas):
        """(k, q) weights on the scaled features for every alpha, one fold."""
        k = Ms.shape[1]
        used = np.flatnonzero(np.any(Ms != 0, axis=0))
        W = np.zeros((k, alphas.size))
        if used.size == 0:
            return W
        X = Ms[:, used]
        if self.method == "lasso":
            from ._lasso import lasso_path
            path = lasso_path(X, v, alphas, tol=float(self.tol), max_iter=int(self.max_iter))
            order = np.argsort(-np.asarray(path.alphas))
            W[used] = np.asarray(path.coefs)[:, order]
        elif self.method == "enet":
            from ._enet import elastic_net
            for q, a in enumerate(alphas):
                W[used, q] = elastic_net(X, v, a, float(self.l1_ratio), tol=float(self.tol),
                                         max_iter=max(int(self.max_iter), 500),
                                         warn=False).coef
        else:
            from ._enet import ridge_dual
            for q, a in enumerate(alphas):
                W[used, q] = ridge_dual(X, v, a)
        return W

    def predict(self, X):
        """Predicted scores ``M @ coef_``: (r,) for ``X = M (r, k)``."""
        check_is_fitted(self, "best_estimator_")
        return self.best_estimator_.predict(X)

    def reward(self, features) -> np.ndarray:
        """The learned state reward ``R_hat = Phi @ coef_`` (see :meth:`DMIRL.reward`)."""
        check_is_fitted(self, "best_estimator_")
        return self.best_estimator_.reward(features)


def _ridge_loo_mse(K, v, alphas) -> np.ndarray:
    """Exact leave-one-out MSE of the dual ridge for every alpha (one eigendecomposition).

    With the Gram matrix of the scaled ``M``, ``K = M M^T = U diag(d) U^T``, the hat matrix of alpha is
    ``H = U diag(d / (d + r alpha)) U^T`` and the left-out residual of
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
    return (loo ** 2).mean(axis=1)


def _min_norm_lstsq(M, v) -> np.ndarray:
    """Minimum-norm least squares ``pinv(M) @ v`` (numpy's ``lstsq`` cut-off).

    For a wide ``M (r, k)``, ``k > r``: with ``M^T = Q R`` (thin QR, ``Q (k, r)``),
    ``M = R^T Q^T``; the minimum-norm solution lies in the range of ``Q`` and is
    ``Q z`` with ``z`` the minimum-norm solution of the ``r x r`` system ``R^T z = v``
    (an SVD of ``R``). This costs O(k r^2) instead of an SVD of the wide matrix
    (0.05 s against 0.8-1.4 s for 30 x 63,000 on a loaded 2-core machine).
    """
    r, k = M.shape
    rcond = np.finfo(float).eps * max(r, k)
    if k <= r:
        return np.linalg.lstsq(M, v, rcond=rcond)[0]
    Q, R = scipy.linalg.qr(M.T, mode="economic", check_finite=False)
    return Q @ np.linalg.lstsq(R.T, v, rcond=rcond)[0]


def _alpha_max(M, v) -> float:
    """``||M^T v||_inf / r``: the smallest L1 penalty with all-zero weights."""
    return float(np.abs(M.T @ v).max() / M.shape[0]) if M.size else 0.0


def _check_array_kind(x, name, ndim, shape_word):
    """One rule for ``M`` and ``scores`` before scikit-learn converts them.

    Numbers only (bool, integer, real; objects that are numbers, as
    scikit-learn accepts); strings -- even numeric ones -- and complex values
    are refused, as :func:`dmirl.solve` and the rest of the core do; the
    dimensions are checked here so that messages give the shape, never the
    data.
    """
    import scipy.sparse as sp
    if sp.issparse(x):
        if x.ndim != ndim:
            raise ValueError(f"{name}: expected a {ndim}-D array {shape_word}, got a "
                             f"sparse matrix of shape {x.shape}")
        return
    if isinstance(x, (str, bytes)):
        raise TypeError(f"{name}: expected numeric values, got a string")
    try:
        arr = np.asarray(x)
    except Exception as exc:  # ragged lists and the like
        raise ValueError(f"{name}: cannot be read as a numeric array "
                         f"({type(exc).__name__})") from None
    if arr.dtype.kind in "USV":
        raise TypeError(f"{name}: expected numeric values, got dtype {arr.dtype} "
                        f"(shape {arr.shape})")
    if arr.dtype.kind == "c":
        # scikit-learn's wording (its estimator checks match it)
        raise ValueError(f"{name}: Complex data not supported (dtype {arr.dtype}, "
                         f"shape {arr.shape})")
    if arr.dtype == object and any(isinstance(e, (str, bytes, complex)) for e in arr.flat):
        raise TypeError(f"{name}: expected numeric values, found strings or complex "
                        f"numbers in an object array of shape {arr.shape}")
    if ndim == 2 and arr.ndim != 2:
        raise ValueError(f"{name}: expected a 2-D array {shape_word}, got shape "
                         f"{arr.shape}" + ("; Reshape your data with M.reshape(1, -1) for one "
                                           "trajectory or M.reshape(-1, 1) for one feature"
                                           if arr.ndim == 1 else ""))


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
    return res.x[:k]

from ._bayes import BayesianDMIRL  # noqa: E402,F401
