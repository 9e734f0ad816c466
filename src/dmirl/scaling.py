"""Feature scaling computed from the feature map ``Phi``, never from ``M``.

(docs/design.md, "Conventions" and "Findings".) A penalised estimator (LASSO,
ridge, elastic net) weighs every feature alike, so the units of the features
decide which features it prefers. DM-IRL knows ``phi(s)`` for every state of the
MDPs it learns in and acts in, so a feature's scale can be measured over those
*states*, independently of which trajectories happened to be drawn. Scaling the columns of ``M`` by their own
maxima instead (``DMIRL(feature_scale="max")``) gives a feature that one
trajectory barely touched the same penalty as one that every trajectory crossed
all along.

The scale is a divisor per feature, never a shift: centring would remove the
constant offset that the scores need to stay representable.
Because ``M = Z @ Phi`` is linear in ``Phi``, dividing the columns of ``Phi``
by ``s`` divides the columns of ``M`` by the same ``s``; a weight ``u`` fitted
on the scaled features is ``w = u / s`` in the original units, and
``M_scaled @ u == M @ w`` and ``Phi_scaled @ u == Phi @ w`` exactly. One
object, :class:`FeatureScaler`, owns the scale so that ``M`` and ``Phi``
cannot be scaled differently by mistake.

Methods (``s_j`` for feature ``j``, over the chosen states):

``"none"``
    ``s_j = 1``.
``"max"``
    ``s_j = max_s |phi_j(s)|``.
``"std"``
    ``s_j = sqrt(mean_s phi_j(s)^2 - (mean_s phi_j(s))^2)``, the
    population standard deviation over states. The data are *not*
    centred; only the divisor uses the spread. A feature that is
    constant over the states (std 0) falls back to ``max |phi_j|``.

A feature that is zero on every state gets ``s_j = 1`` (its weight is
irrelevant to every reward on those states).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.sparse as sp

from ._typing import ArrayLike, FeaturesLike
from ._validation import as_features, as_float_array, as_int_array

__all__ = ["SCALING_METHODS", "FeatureScaler", "feature_scale"]

SCALING_METHODS = ("none", "max", "std")

# about 16 MB of float64 per block when reading a float32 pool column-wise
_BLOCK_BYTES = 1 << 24


def _selected(Phi: Any, states: ArrayLike | None, name: str) -> Any:
    if states is None:
        return Phi
    idx = np.asarray(states)
    if idx.dtype == bool:
        if idx.shape != (Phi.shape[0],):
            raise ValueError(f"states: a boolean mask must have shape ({Phi.shape[0]},), "
                             f"got {idx.shape}")
        idx = np.flatnonzero(idx)
    else:
        idx = as_int_array(idx, "states", ndim=1, low=0, high=Phi.shape[0])
    if idx.size == 0:
        raise ValueError(f"states: no state of {name} selected")
    return Phi[idx]


def _moments(Phi: Any) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """``(count, sum, sum of squares, max |.|)`` per column of one matrix, in float64."""
    S, k = Phi.shape
    if sp.issparse(Phi):
        Phi = sp.csc_matrix(Phi)
        s1 = np.asarray(Phi.sum(axis=0), dtype=np.float64).ravel()
        s2 = np.asarray(Phi.multiply(Phi).sum(axis=0), dtype=np.float64).ravel()
        mx = np.asarray(abs(Phi).max(axis=0).toarray(), dtype=np.float64).ravel()
        return S, s1, s2, mx
    s1, s2, mx = np.empty(k), np.empty(k), np.empty(k)
    step = max(1, _BLOCK_BYTES // (8 * max(1, S)))
    for j in range(0, k, step):
        block = np.asarray(Phi[:, j:j + step], dtype=np.float64)
        s1[j:j + step] = block.sum(axis=0)
        s2[j:j + step] = np.einsum("ij,ij->j", block, block)
        mx[j:j + step] = np.abs(block).max(axis=0)
    return S, s1, s2, mx


def feature_scale(features: FeaturesLike | Sequence[FeaturesLike], method: str = "std",
                  states: ArrayLike | None = None) -> np.ndarray:
    """The per-feature divisor ``s`` of a scaling method, measured over states.

    Parameters
    ----------
    features : (S, k) array or sparse, or a sequence of them
        ``Phi``. A sequence (e.g. ``[Phi_train, Phi_eval]`` of two MDPs that
        share the feature map) is treated as the union of its states.
    method : {"none", "max", "std"}
        See the module docstring.
    states : (m,) int array or (S,) bool mask, optional
        Use only these rows of ``features`` (a single matrix only).

    Returns
    -------
    s : (k,) ndarray
        Positive, finite; divide the columns of ``Phi`` and ``M`` by it.

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> Phi = np.array([[1.0, -4.0], [3.0, 2.0]])
    >>> dmirl.feature_scale(Phi, "max")            # max |phi_j| over the states
    array([3., 4.])
    """
    if method not in SCALING_METHODS:
        raise ValueError(f"method: must be one of {SCALING_METHODS}, got {method!r}")
    mats = list(features) if isinstance(features, (list, tuple)) else [features]
    if not mats:
        raise ValueError("features: an empty sequence of feature matrices")
    if states is not None and len(mats) > 1:
        raise ValueError("states: only with a single feature matrix")
    checked: list[Any] = []  # dense arrays or sparse matrices
    for i, Phi in enumerate(mats):
        name = "features" if len(mats) == 1 else f"features[{i}]"
        Phi = as_features(Phi, name, keep_float32=True)
        if checked and Phi.shape[1] != checked[0].shape[1]:
            raise ValueError(f"{name}: has {Phi.shape[1]} columns, features[0] has "
                             f"{checked[0].shape[1]}")
        checked.append(_selected(Phi, states, name))
    k = checked[0].shape[1]
    if method == "none":
        return np.ones(k)
    n, s1, s2, mx = 0, np.zeros(k), np.zeros(k), np.zeros(k)
    for Phi in checked:
        c, a, b, m = _moments(Phi)
        n, s1, s2, mx = n + c, s1 + a, s2 + b, np.maximum(mx, m)
    if method == "max":
        scale = mx
    else:
        mean = s1 / n
        var = np.maximum(s2 / n - mean * mean, 0.0)
        scale = np.sqrt(var)
        # a spread below rounding of the raw moments is no spread
        flat = scale <= 1e-7 * mx
        scale[flat] = mx[flat]
    scale = scale.astype(np.float64, copy=True)
    scale[~(scale > 0)] = 1.0
    return scale


class FeatureScaler:
    """One per-feature scale for ``Phi`` and ``M``, fitted on ``Phi``'s states.

    Parameters
    ----------
    method : {"none", "max", "std"}
        See :mod:`dmirl.scaling`. Never centres.

    Attributes
    ----------
    scale_ : (k,) ndarray
        The divisor ``s`` of every feature.
    n_features_in_ : int

    Examples
    --------
    >>> import numpy as np
    >>> from dmirl import DMIRL, FeatureScaler
    >>> rng = np.random.default_rng(0)
    >>> Phi = rng.random((50, 4)) * [1.0, 10.0, 100.0, 1000.0]   # (S, k), unequal ranges
    >>> M = rng.random((20, 50)) @ Phi                            # (r, k) feature sums
    >>> v = M @ [1.0, 0.1, 0.0, 0.0]
    >>> scaler = FeatureScaler("std").fit(Phi)
    >>> scaler.scale_.shape
    (4,)
    >>> est = DMIRL("lasso", alpha=1e-6, feature_scale=scaler).fit(M, v)
    >>> # or by hand: fit on scaled copies, map the weights back
    >>> u = DMIRL("lasso", alpha=1e-6, feature_scale="none").fit(scaler.transform(M), v).coef_
    >>> w = scaler.coef_to_original(u)
    >>> bool(np.allclose(w, est.coef_))
    True
    """

    def __init__(self, method: str = "std") -> None:
        self.method = method

    def fit(self, features: FeaturesLike | Sequence[FeaturesLike],
            states: ArrayLike | None = None) -> FeatureScaler:
        """Measure the scale over the states of ``features``.

        Parameters
        ----------
        features : (S, k) array or sparse, or a sequence of them
            ``Phi`` of the MDP(s) the learner learns in and acts in; a
            sequence is the union of their states (e.g. ``[Phi_train,
            Phi_eval]`` for transfer).
        states : (m,) int array or (S,) bool mask, optional
            Only these states of a single ``features``.

        Returns
        -------
        self
        """
        self.scale_ = feature_scale(features, self.method, states)
        self.n_features_in_ = int(self.scale_.size)
        return self

    def _check(self, k: int, name: str) -> None:
        if not hasattr(self, "scale_"):
            raise RuntimeError("FeatureScaler: call fit(Phi) first")
        if k != self.n_features_in_:
            raise ValueError(f"{name}: has {k} features (columns), the scaler was "
                             f"fitted on {self.n_features_in_}")

    def transform(self, X: FeaturesLike) -> np.ndarray | sp.csr_matrix:
        """Scaled copy ``X / s`` of ``M (r, k)`` or ``Phi (S, k)`` (columns divided).

        Sparse input gives a CSR matrix; the input is never modified.
        """
        if sp.issparse(X):
            self._check(X.shape[1], "X")
            return sp.csr_matrix(X, dtype=np.float64) @ sp.diags(1.0 / self.scale_)
        arr = as_float_array(X, "X", ndim=2)
        self._check(arr.shape[1], "X")
        return arr / self.scale_

    def fit_transform(self, features: FeaturesLike, states: ArrayLike | None = None) -> np.ndarray | sp.csr_matrix:
        """``fit(features, states).transform(features)`` for a single matrix."""
        return self.fit(features, states).transform(features)

    def coef_to_original(self, coef: ArrayLike) -> np.ndarray:
        """Weights ``u`` fitted on scaled features as ``w = u / s`` (original units)."""
        u = as_float_array(coef, "coef", ndim=(1, 2))
        self._check(u.shape[0], "coef")
        w: np.ndarray = u / (self.scale_ if u.ndim == 1 else self.scale_[:, None])
        return w

    def coef_to_scaled(self, coef: ArrayLike) -> np.ndarray:
        """The inverse of :meth:`coef_to_original`: ``u = w * s``."""
        w = as_float_array(coef, "coef", ndim=(1, 2))
        self._check(w.shape[0], "coef")
        u: np.ndarray = w * (self.scale_ if w.ndim == 1 else self.scale_[:, None])
        return u

    def __repr__(self) -> str:
        return f"FeatureScaler(method={self.method!r})"
