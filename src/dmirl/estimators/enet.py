"""Ridge and elastic net for few rows and many columns, solved in the dual.

DM-IRL's wide problems (``n`` about 30 scored trajectories, ``p`` about 63,000
features, docs/design.md, "Terrain") are cheap in the ``n``-dimensional dual space.

Objective (scikit-learn's ``ElasticNet`` scaling, no intercept)::

    P(w) = 1 / (2 n) ||y - X w||^2 + lam1 ||w||_1 + lam2 / 2 ||w||^2,
    lam1 = alpha * l1_ratio,   lam2 = alpha * (1 - l1_ratio) > 0.

Ridge (``l1_ratio = 0``) has the closed form ``w = X^T (X X^T + n lam2 I)^{-1} y``
(O(n^2 p) for the Gram matrix, then an n x n solve).

Elastic net: by Fenchel duality with ``f(z) = ||y - z||^2 / (2 n)`` and
``g(w) = lam1 ||w||_1 + lam2 ||w||^2 / 2`` the dual is the smooth, strongly
concave, piecewise-quadratic function of ``u`` in R^n::

    D(u) = y^T u - n / 2 ||u||^2 - 1 / (2 lam2) sum_j (|x_j^T u| - lam1)_+^2,

maximised at ``u* = (y - X w*) / n`` with ``w* = soft(X^T u*, lam1) / lam2``.
:func:`elastic_net` maximises it by a semismooth Newton method: the gradient
is ``y - n u - X w(u)``, the generalised Hessian ``-(n I + X_A X_A^T / lam2)``
over the active columns ``A = {j : |x_j^T u| > lam1}``; each step solves one
``n x n`` system and a backtracking (Armijo) line search keeps ``D`` rising,
which makes the method globally convergent (``D`` is strongly concave) and
locally quadratic. An iteration costs one ``X^T d`` over all ``p`` columns
and ``O(n^2 |A|)`` for the Gram block. Convergence is certified by the
relative duality gap ``(P(w(u)) - D(u)) / P(w(u)) <= tol``, as for the
LASSO of :mod:`dmirl.estimators.lasso`.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .._typing import ArrayLike
from ..linalg import single_threaded_blas, transposed_product
from .lasso import LassoConvergenceWarning

__all__ = ["ElasticNetResult", "elastic_net", "enet_duality_gap", "ridge_dual"]


@dataclass(frozen=True)
class ElasticNetResult:
    """Solution of :func:`elastic_net`.

    Attributes
    ----------
    coef : (p,) ndarray
    dual : (n,) ndarray
        The dual point ``u`` (``coef = soft(X^T u, lam1) / lam2``).
    relative_gap : float
        ``(P(coef) - D(dual)) / P(coef)``.
    n_iter : int
        Newton steps taken.
    converged : bool
    """

    coef: np.ndarray
    dual: np.ndarray
    relative_gap: float
    n_iter: int
    converged: bool


def _penalties(alpha: float, l1_ratio: float) -> tuple[float, float]:
    lam1 = float(alpha) * float(l1_ratio)
    lam2 = float(alpha) * (1.0 - float(l1_ratio))
    if not lam2 > 0:
        raise ValueError("alpha, l1_ratio: the elastic net needs alpha > 0 and "
                         f"l1_ratio < 1 (got alpha={alpha!r}, l1_ratio={l1_ratio!r}); "
                         "use the LASSO for l1_ratio = 1")
    return lam1, lam2


def ridge_dual(X: np.ndarray, y: np.ndarray, alpha: float, *,
               gram: np.ndarray | None = None) -> np.ndarray:
    """``argmin_w ||y - X w||^2 / (2 n) + alpha / 2 ||w||^2`` in the dual form.

    Parameters
    ----------
    X : (n, p) ndarray
    y : (n,) ndarray
    alpha : float > 0
    gram : (n, n) ndarray, optional
        ``X X^T`` when already made (not modified).

    Returns
    -------
    coef : (p,) ndarray
        ``X^T (X X^T + n alpha I)^{-1} y``.
    """
    n = X.shape[0]
    with single_threaded_blas():
        K = X @ X.T if gram is None else np.array(gram, dtype=np.float64)
        K[np.diag_indices(n)] += n * float(alpha)
        u = scipy.linalg.solve(K, y, assume_a="pos")
        coef: np.ndarray = X.T @ u
        return coef


def _dual_value(y: np.ndarray, u: np.ndarray, c: np.ndarray, lam1: float, lam2: float,
                n: int) -> float:
    excess = np.maximum(np.abs(c) - lam1, 0.0)
    return float(y @ u - 0.5 * n * (u @ u) - (excess @ excess) / (2.0 * lam2))


def _primal_value(X: np.ndarray, y: np.ndarray, w: np.ndarray, lam1: float, lam2: float,
                  n: int) -> float:
    r = y - X @ w
    return float((r @ r) / (2.0 * n) + lam1 * np.abs(w).sum() + 0.5 * lam2 * (w @ w))


def enet_duality_gap(X: np.ndarray, y: np.ndarray, coef: np.ndarray, alpha: float,
                     l1_ratio: float) -> float:
    """Relative duality gap of ``coef`` for the elastic net (dual point from its residual).

    Parameters
    ----------
    X : (n, p) ndarray
    y : (n,) ndarray
    coef : (p,) ndarray
    alpha, l1_ratio : float

    Returns
    -------
    float
        ``(P(coef) - D(u)) / P(coef)`` with ``u = (y - X coef) / n``: zero
        exactly at the optimum, an upper bound on the relative suboptimality
        otherwise.
    """
    lam1, lam2 = _penalties(alpha, l1_ratio)
    n = X.shape[0]
    u = (y - X @ coef) / n
    P = _primal_value(X, y, coef, lam1, lam2, n)
    D = _dual_value(y, u, X.T @ u, lam1, lam2, n)
    return (P - D) / P if P > 0 else 0.0


def _newton(X: np.ndarray, y: np.ndarray, u: np.ndarray, lam1: float, lam2: float, tol: float,
            max_iter: int) -> tuple[np.ndarray, int]:
    """Semismooth Newton ascent of the dual restricted to the columns of ``X``.

    Returns ``(u, steps)``; stops when the restricted relative gap is below
    ``tol`` or no step raises ``D`` any more.
    """
    n = X.shape[0]
    c = transposed_product(X, u)
    D = _dual_value(y, u, c, lam1, lam2, n)
    steps = 0
    while steps < int(max_iter):
        steps += 1
        active = np.flatnonzero(np.abs(c) > lam1)
        wA = (c[active] - lam1 * np.sign(c[active])) / lam2
        XA = X[:, active]
        Xw = XA @ wA
        P = _primal_value_fast(y, Xw, wA, lam1, lam2, n)
        if P <= 0 or (P - D) <= tol * P:
            break
        g = y - n * u - Xw
        H = (XA @ XA.T) / lam2
        H[np.diag_indices(n)] += n
        d = scipy.linalg.solve(H, g, assume_a="pos")
        cd = transposed_product(X, d)
        slope = float(g @ d)
        t = 1.0
        while True:
            u_new, c_new = u + t * d, c + t * cd
            D_new = _dual_value(y, u_new, c_new, lam1, lam2, n)
            if D_new >= D + 1e-4 * t * slope or t < 1e-12:
                break
            t *= 0.5
        if not D_new > D:  # no progress left at this precision
            break
        u, c, D = u_new, c_new, D_new
    return u, steps


def elastic_net(X: ArrayLike, y: ArrayLike, alpha: float, l1_ratio: float = 0.5, *,
                tol: float = 1e-6, max_iter: int = 500, warn: bool = True) -> ElasticNetResult:
    """Elastic net by semismooth Newton on the dual, certified by the duality gap.

    A working set of columns keeps the Newton steps small: the dual is
    maximised over the ``10 n`` columns most correlated with ``y`` first; a
    product ``X^T u`` over all columns then gives the full problem's gap (``u``
    is feasible for the full dual, which has no constraints) and the columns
    that would be active at ``u`` but are outside the set, which join it; this
    repeats until the full gap is below ``tol``.

    Parameters
    ----------
    X : (n, p) ndarray
    y : (n,) ndarray
    alpha : float > 0
    l1_ratio : float in [0, 1)
    tol : float
        Relative duality gap to reach (on the full problem).
    max_iter : int
        Newton steps at most, over all working-set rounds.
    warn : bool
        Warn (:class:`dmirl.LassoConvergenceWarning`) when ``tol`` was
        not reached.

    Returns
    -------
    ElasticNetResult
    """
    lam1, lam2 = _penalties(alpha, l1_ratio)
    X = np.asarray(X, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    n, p = X.shape
    with single_threaded_blas():
        c = transposed_product(X, y)
        size = min(p, 10 * n)
        work = np.sort(np.argpartition(-np.abs(c), size - 1)[:size]) if size < p \
            else np.arange(p)
        # the residual of w = 0 scaled so that no column is active yet
        # (Newton then adds columns as the dual rises, like a homotopy)
        c_inf = float(np.abs(c).max()) / n
        u = y / n * (min(1.0, 0.99 * lam1 / c_inf) if c_inf > 0 and lam1 > 0 else 1.0)
        steps, gap = 0, np.inf
        while True:
            u, s = _newton(X[:, work], y, u, lam1, lam2, 0.1 * tol, int(max_iter) - steps)
            steps += s
            c = transposed_product(X, u)
            active = np.flatnonzero(np.abs(c) > lam1)
            w = np.zeros(p)
            w[active] = (c[active] - lam1 * np.sign(c[active])) / lam2
            P = _primal_value_fast(y, X[:, active] @ w[active], w[active], lam1, lam2, n)
            D = _dual_value(y, u, c, lam1, lam2, n)
            gap = max((P - D) / P, 0.0) if P > 0 else 0.0
            outside = np.setdiff1d(active, work, assume_unique=True)
            if gap <= tol or steps >= max_iter or (outside.size == 0 and s <= 1):
                break
            if outside.size:
                add = max(10 * n, work.size)
                if outside.size > add:
                    outside = outside[np.argpartition(-np.abs(c[outside]), add - 1)[:add]]
                work = np.union1d(work, outside)
    converged = bool(gap <= tol)
    if warn and not converged:
        warnings.warn(f"elastic net: relative duality gap {gap:.2e} > tol {tol:g} after "
                      f"{steps} Newton steps (alpha={alpha:g}, l1_ratio={l1_ratio:g})",
                      LassoConvergenceWarning, stacklevel=2)
    return ElasticNetResult(w, u, float(gap), int(steps), converged)


def _primal_value_fast(y: np.ndarray, Xw: np.ndarray, w_nz: np.ndarray, lam1: float,
                       lam2: float, n: int) -> float:
    r = y - Xw
    return float((r @ r) / (2.0 * n) + lam1 * np.abs(w_nz).sum() + 0.5 * lam2 * (w_nz @ w_nz))
