"""What every reward estimator shares: one input rule, declared parameters, ``reward``.

* :func:`validate_scored` -- the one validator of ``M (r, k)`` and ``scores
  (r,)`` at the public boundary of every estimator that regresses scores on
  ``M`` (:class:`~dmirl.DMIRL`, :class:`~dmirl.DMIRLCV`,
  :class:`~dmirl.BayesianDMIRL` and the score-based baselines);
* :class:`ParameterConstraintsMixin` and :func:`fit_context` -- parameters
  declared in ``_parameter_constraints`` (scikit-learn's manner, this package's
  messages: :func:`dmirl._validation.validate_parameters`) and checked when
  ``fit`` starts;
* :class:`RewardMixin` -- ``reward(Phi) = Phi @ coef_``, the learned state
  reward (docs/design.md, "Conventions"); :class:`ScoreRegressorMixin` adds
  ``predict(M) = M @ coef_`` (plus ``score_offset_`` where a model has one);
* :func:`column_divisor` -- the per-feature divisor a ``feature_scale``
  parameter names; :func:`renamed_parameter` -- the deprecation alias of a
  renamed parameter, kept for one release.
"""

from __future__ import annotations

import functools
import numbers
import warnings
from collections.abc import Callable
from typing import Any, TypeVar, cast, overload

import numpy as np
import scipy.sparse as sp
from sklearn.base import RegressorMixin
from sklearn.utils.validation import check_is_fitted, check_X_y, validate_data

from .._typing import ArrayLike, FeaturesLike
from .._validation import as_features, check_finite, describe_indices, validate_parameters

__all__ = [
    "DEPRECATED",
    "ParameterConstraintsMixin",
    "RewardMixin",
    "ScoreRegressorMixin",
    "column_divisor",
    "fit_context",
    "renamed_parameter",
    "validate_scored",
]

#: Default of a renamed parameter's former name: "not given".
DEPRECATED = "deprecated"

_F = TypeVar("_F", bound=Callable[..., Any])


# -- M and the scores -------------------------------------------------------------------


@overload
def validate_scored(estimator: Any, X: Any, y: None = None, reset: bool = True, *,
                    accept_sparse: bool = False,
                    distinct: np.ndarray | None = None) -> tuple[np.ndarray, None]: ...
@overload
def validate_scored(estimator: Any, X: Any, y: ArrayLike, reset: bool = True, *,
                    accept_sparse: bool = False,
                    distinct: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]: ...
def validate_scored(estimator: Any, X: Any, y: ArrayLike | None = None, reset: bool = True,
                    *, accept_sparse: bool = False,
                    distinct: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """Validate ``M = X (r, k)`` and scores ``y (r,)`` for a score-based estimator.

    scikit-learn's conversions and checks (``validate_data``, which records
    ``n_features_in_`` and feature names when ``reset``; ``check_X_y`` when
    ``estimator`` is None), then ours: strings, complex and 1-D input refused
    with a short message, non-finite values named. Errors name the argument as
    the user knows it: ``M`` for X (the discounted feature sums, docs/design.md,
    "Conventions") and ``scores`` for y.

    Parameters
    ----------
    estimator : estimator or None
        The estimator being fitted (named in messages); None for a function.
    X : (r, k) array
    y : (r,) array or None
        Required when ``reset`` (fitting); None when predicting.
    reset : bool
        Fitting (record the input's features) or predicting (check them).
    accept_sparse : bool
        Densify a scipy.sparse ``M`` (an estimator that works on ``M M^T``) instead
        of refusing it.
    distinct : (q, k) array, optional
        The distinct rows of ``M`` (a :class:`dmirl.linalg.RowDesign`'s): every row
        of ``M`` is one of them, so only they are checked for finiteness.

    Returns
    -------
    M : (r, k) float64 ndarray
    v : (r,) float64 ndarray or None
    """
    if reset and y is None:
        if estimator is None:
            raise ValueError("scores: required, one score per trajectory (got None)")
        raise ValueError(f"scores: {type(estimator).__name__} requires y to be passed, but "
                         "the target y is None (pass one score per trajectory)")
    if accept_sparse and sp.issparse(X):
        X = X.toarray()  # M is r x k with r small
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
        if estimator is None:
            M, v = check_X_y(X, y, dtype=np.float64, y_numeric=True, accept_sparse=False,
                             ensure_all_finite=False)
        elif reset:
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
            raise ValueError(f"scores: got {np.shape(cast(Any, y))[0]} scores for "
                             f"{np.shape(X)[0]} trajectories (rows of M)") from None
        raise ValueError(f"M: {msg}") from None
    check_finite(M if distinct is None else distinct, "M")
    if v is not None:
        check_finite(v, "scores")
    return M, v


def _check_array_kind(x: Any, name: str, ndim: int, shape_word: str) -> None:
    """One rule for ``M`` and ``scores`` before scikit-learn converts them.

    Numbers only (bool, integer, real; objects that are numbers, as
    scikit-learn accepts); strings -- even numeric ones -- and complex values
    are refused, as :func:`dmirl.solve` and the rest of the core do; the
    dimensions are checked here so that messages give the shape, never the
    data.
    """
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


# -- parameters -------------------------------------------------------------------------


class ParameterConstraintsMixin:
    """Parameters declared in ``_parameter_constraints`` and checked by ``fit``.

    ``_parameter_constraints`` maps every ``__init__`` parameter to a list of
    constraints (:class:`dmirl._validation.Interval`, ``Options``,
    ``InstanceOf``, ``Hidden``, ``"array-like"``, ``"boolean"``, ``None``); a
    value passes when one of them accepts it. ``fit`` methods decorated with
    :func:`fit_context` call :meth:`_validate_params` first, as scikit-learn's
    estimators do, so that ``clone``, ``get_params`` and ``set_params`` stay
    free of checks.
    """

    _parameter_constraints: dict[str, Any] = {}
    #: scikit-learn's BaseEstimator.get_params (the estimators inherit both)
    get_params: Callable[..., dict[str, Any]]

    def _validate_params(self) -> None:
        """Raise :class:`dmirl._validation.InvalidParameterError` for a bad parameter."""
        validate_parameters(self.get_params(deep=False), self._parameter_constraints)


def fit_context(fit: _F) -> _F:
    """Decorate ``fit`` so that it validates the parameters before anything else."""

    @functools.wraps(fit)
    def wrapper(estimator: Any, *args: Any, **kwargs: Any) -> Any:
        estimator._validate_params()
        return fit(estimator, *args, **kwargs)

    return cast(_F, wrapper)


def renamed_parameter(estimator: Any, old: str, new: str, defaults: tuple[Any, ...],
                      old_unset: tuple[Any, ...] = (), stacklevel: int = 4) -> Any:
    """The value of parameter ``new``, or of its former name ``old`` when that was set.

    A renamed parameter keeps its former name for one release, defaulting to
    :data:`DEPRECATED` (scikit-learn's way: a keyword accepted in ``__init__`` must
    be a parameter for ``get_params`` and ``clone``). Setting it warns with a
    ``FutureWarning`` naming the new name, and its value is used.

    Parameters
    ----------
    estimator : estimator
    old, new : str
        Former and new parameter names.
    defaults : tuple
        Values of ``new`` that mean "not set" (its default, and synonyms).
    old_unset : tuple
        Values of ``old`` that meant "not set" (its former default): they warn, and
        ``new`` is used.
    stacklevel : int
        Of the warning: the frames from here up to the user's call of ``fit``.

    Returns
    -------
    value
        ``getattr(estimator, new)``, or ``getattr(estimator, old)`` when set.

    Raises
    ------
    ValueError
        Both names set.
    """
    old_value = getattr(estimator, old)
    new_value = getattr(estimator, new)
    if _is_one_of(old_value, (DEPRECATED,)):
        return new_value
    warnings.warn(f"{old}: renamed {new}; {type(estimator).__name__}({old}=...) is "
                  f"deprecated and stops working in the next release, pass {new}= instead",
                  FutureWarning, stacklevel=stacklevel)
    if _is_one_of(old_value, old_unset):
        return new_value
    if not _is_one_of(new_value, defaults):
        raise ValueError(f"{new}, {old}: give one of them, not both ({old} is the former "
                         f"name of {new}; got {old}={old_value!r})")
    return old_value


def _is_one_of(value: Any, values: tuple[Any, ...]) -> bool:
    """``value`` is one of ``values`` (None, strings, numbers; an array never is)."""
    def same(d: Any) -> bool:
        if value is d:
            return True
        if isinstance(value, str) and isinstance(d, str):
            return value == d
        numbers_ = [isinstance(x, numbers.Number) and not isinstance(x, bool) for x in (value, d)]
        return all(numbers_) and value == d

    return any(same(d) for d in values)


def column_divisor(feature_scale: Any, M: np.ndarray) -> np.ndarray:
    """The per-feature divisor ``s`` (k,) that ``feature_scale`` names for ``M (r, k)``.

    Parameters
    ----------
    feature_scale : "max", "none", (k,) array or fitted FeatureScaler
        ``"max"``: each column's largest absolute value in ``M`` (1 for a zero
        column); ``"none"``: ones; an array (or a scaler's ``scale_``): a
        divisor computed from ``Phi`` (:func:`dmirl.scaling.feature_scale`),
        checked to be positive and finite.
    M : (r, k) ndarray

    Returns
    -------
    s : (k,) ndarray
        The fit runs on ``M / s``; weights ``u`` found there are ``u / s`` in
        the original units (docs/design.md, "Conventions").
    """
    k = M.shape[1]
    if isinstance(feature_scale, str):
        if feature_scale == "max":
            scale: np.ndarray = np.abs(M).max(axis=0)
            scale[scale == 0] = 1.0
            return scale
        return np.ones(k)
    s = getattr(feature_scale, "scale_", feature_scale)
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


# -- the learned reward -----------------------------------------------------------------


class RewardMixin:
    """``reward(Phi)``: the learned state reward ``Phi @ coef_`` of a fitted estimator.

    The estimator sets ``coef_ (k,)`` and ``n_features_in_`` when fitted.
    """

    coef_: np.ndarray
    n_features_in_: int

    def reward(self, features: FeaturesLike) -> np.ndarray:
        """The learned state reward ``R_hat = Phi @ coef_``.

        Parameters
        ----------
        features : (S, k) array or sparse
            ``Phi`` of the MDP the reward is used in (possibly another MDP than
            the one the trajectories came from: the reward transfers). A float32
            pool is read as it is, never copied whole.

        Returns
        -------
        (S,) ndarray
        """
        Phi = self._reward_features(features)
        return np.asarray(Phi @ self.coef_).ravel()

    def _reward_features(self, features: FeaturesLike) -> np.ndarray | sp.csr_matrix:
        """``Phi`` checked against the fitted estimator (dense float32 kept as it is)."""
        check_is_fitted(self, "coef_")
        Phi = as_features(features, "features", keep_float32=True)
        if Phi.shape[1] != self.n_features_in_:
            raise ValueError(f"features: has {Phi.shape[1]} columns, but "
                             f"{type(self).__name__} was fitted with "
                             f"{self.n_features_in_} features")
        return Phi


class ScoreRegressorMixin(RewardMixin, RegressorMixin):
    """A regressor of scores on ``M`` with a linear reward: ``predict`` and ``reward``.

    ``predict(M) = M @ coef_``, plus ``score_offset_`` for a model that sets one
    (the comparison and rating baselines fix a score offset that is no state
    reward).
    """

    def predict(self, X: ArrayLike) -> np.ndarray:
        """Predicted scores of trajectories: (r,) for ``X = M (r, k)``."""
        check_is_fitted(self, "coef_")
        M, _ = validate_scored(self, X, reset=False)
        scores: np.ndarray = M @ self.coef_
        offset = getattr(self, "score_offset_", None)
        return scores if offset is None else scores + offset
