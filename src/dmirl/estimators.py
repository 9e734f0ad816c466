"""DM-IRL estimators: regress judges' scores on discounted feature sums (SPEC §1).

``DMIRL`` is a scikit-learn regressor whose samples are trajectories: ``X``
is the ``(r, k)`` matrix ``M`` of discounted accrued features ``psi(tau_i)``
and ``y`` the scores ``v``. Fitting finds ``w_hat = argmin_w ||M w - v||``
in one of three norms; the learned state reward is ``Phi @ coef_``.
"""

from __future__ import annotations

import numbers
import warnings

import numpy as np
from scipy.optimize import linprog
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.utils.validation import check_is_fitted, validate_data

from ._validation import _finite_check, as_features

__all__ = ["DMIRL", "RankDeficiencyWarning"]


class RankDeficiencyWarning(UserWarning):
    """M has lower rank than the number of features: the reward is not identified."""


_METHODS = ("l2", "linf", "lasso")
_SCALINGS = ("auto", "max", "none")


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
    alpha : float
        L1 weight of ``"lasso"`` (1e-3 as in the paper); ignored otherwise.
    column_scaling : {"auto", "max", "none"}
        ``"max"`` divides every column of ``M`` by its largest absolute value
        before fitting (``coef_`` is reported in the original units);
        ``"auto"`` means ``"max"`` for lasso (the penalty then weighs all
        features alike) and ``"none"`` otherwise. Centring is never done: the
        scores' constant offset must stay representable (SPEC §7).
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
                 max_iter=1000, warn_rank=True, warm_start=False):
        self.method = method
        self.alpha = alpha
        self.column_scaling = column_scaling
        self.tol = tol
        self.max_iter = max_iter
        self.warn_rank = warn_rank
        self.warm_start = warm_start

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
        if not (isinstance(self.tol, numbers.Real) and self.tol > 0):
            raise ValueError(f"tol: must be a positive number, got {self.tol!r}")
        if not (isinstance(self.max_iter, numbers.Integral) and self.max_iter >= 1):
            raise ValueError(f"max_iter: must be a positive integer, got {self.max_iter!r}")

    def _validate(self, X, y=None, reset=True):
        """scikit-learn's conversions and checks, then ours for finiteness.

        Errors name the argument as the user knows it: ``M`` for X (the
        discounted feature sums) and ``scores`` for y.
        """
        if reset and y is None:
            raise ValueError("scores: DMIRL requires y to be passed, but the target y "
                             "is None (pass one score per trajectory)")
        if y is not None:
            try:
                y_float = np.asarray(y, dtype=np.float64)
            except (TypeError, ValueError):
                y_float = None  # let scikit-learn explain what is wrong
            if y_float is not None:
                _finite_check(y_float, "scores")
        try:
            if reset:
                M, v = validate_data(self, X, y, dtype=np.float64, y_numeric=True,
                                     accept_sparse=False, ensure_all_finite=False,
                                     reset=True)
            else:
                M = validate_data(self, X, dtype=np.float64, accept_sparse=False,
                                  ensure_all_finite=False, reset=False)
                v = None
        except TypeError as exc:
            if "sparse" in str(exc):  # densify: M is r x k with r small
                return self._validate(X.toarray(), y, reset)
            raise TypeError(f"M: {exc}") from None
        except ValueError as exc:
            msg = str(exc)
            if "inconsistent numbers of samples" in msg:
                raise ValueError(f"scores: got {np.shape(y)[0]} scores for "
                                 f"{np.shape(X)[0]} trajectories (rows of M)") from None
            raise ValueError(f"M: {msg}") from None
        _finite_check(M, "M")
        if v is not None:
            _finite_check(v, "scores")
        return M, v

    def fit(self, X, y):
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
        r, k = M.shape
        scaling = self.column_scaling
        if scaling == "auto":
            scaling = "max" if self.method == "lasso" else "none"
        if scaling == "max":
            scale = np.abs(M).max(axis=0)
            scale[scale == 0] = 1.0
        else:
            scale = np.ones(k)
        Ms = M / scale
        self.rank_ = _numerical_rank(Ms)
        self.duality_gap_ = None
        self.n_iter_ = 1
        self.converged_ = True
        if self.method == "l2":
            w = np.linalg.lstsq(Ms, v, rcond=None)[0]
        elif self.method == "linf":
            w = _chebyshev_fit(Ms, v)
        else:
            from ._lasso import lasso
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
        self.coef_ = w / scale
        self.scale_ = scale
        self.residual_ = float(np.abs(M @ self.coef_ - v).max())
        if self.warn_rank and self.method != "lasso" and self.rank_ < k:
            need = k - self.rank_
            warnings.warn(
                f"M has rank {self.rank_} < {k} features: the reward is not identified "
                f"from these {r} trajectories (the minimum-norm / an arbitrary optimal "
                f"solution is returned). Score at least {need} more trajectories with "
                "linearly independent discounted feature sums, or use method='lasso'.",
                RankDeficiencyWarning, stacklevel=2)
        return self

    def predict(self, X):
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


def _numerical_rank(M: np.ndarray) -> int:
    """Numerical rank of M: the number of singular values above ``sigma_max * tau``.

    ``tau = sqrt(max(r, k) * eps)``. The singular values come from the
    eigenvalues of the small Gram matrix (``M M^T`` or ``M^T M``, whichever is
    smaller), which costs O(r^2 k) with a single BLAS thread instead of an SVD
    of a wide M; squaring limits the resolvable relative singular values to
    about sqrt(eps), hence this tolerance (looser than numpy's ``matrix_rank``):
    directions weaker than ``tau`` times the strongest count as missing, which
    is what the rank-deficiency warning is for.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        G = M @ M.T if M.shape[0] <= M.shape[1] else M.T @ M
        lam = np.linalg.eigvalsh(G)
    if lam.size == 0 or lam[-1] <= 0:
        return 0
    tau2 = max(M.shape) * np.finfo(float).eps
    return int(np.sum(lam > lam[-1] * tau2))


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
