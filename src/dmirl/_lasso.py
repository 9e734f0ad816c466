"""Exact LASSO for few rows and many columns, certified by a duality gap.

The DM-IRL LASSO variant (SPEC §1, §7) fits ``r`` (about 30) scores with a pool of
``k`` (about 63,000) non-negative features at ``alpha = 1e-3``.  At an ``alpha`` this
small the solution interpolates the scores with about ``r`` features, and
coordinate descent stalls far from it (SPEC §7: scikit-learn's ``Lasso`` at default
settings stops at ``max_iter`` with ~2,000 non-zeros and a poor reward).  This
module solves the problem exactly instead.

Objective (scikit-learn's scaling, no intercept)::

    P(w) = 1 / (2 n) * ||y - X w||_2^2 + alpha * ||w||_1,        X : (n, p)

Method (measured in ``benchmarks/bench_lasso.py``): a working-set loop in the
``n``-dimensional space.

1. Start from a small working set ``W`` (the columns most correlated with ``y``,
   or the support of ``coef_init``).
2. Solve the LASSO restricted to ``W`` exactly by the LARS/homotopy path (Efron et
   al. 2004, lasso modification) from ``alpha_max(W)`` down to ``alpha``, on the
   small Gram matrix ``X_W^T X_W``; then polish the coefficients of the final
   active set ``A`` with signs ``s`` from a QR factorisation of ``X_A`` (the
   stationarity equations ``X_A^T (y - X_A w_A) = n alpha s``).
3. One product ``c = X^T r / n`` over all ``p`` columns gives the duality gap
   (below).  Stop when ``gap <= tol * P(w)``; otherwise add the columns violating
   ``|c_j| <= alpha`` most strongly to ``W`` and repeat.

Duality gap.  With ``r = y - X w`` and ``c = X^T r / n`` the dual point is the
residual scaled into the dual feasible set ``{theta : ||X^T theta||_inf <= n alpha}``::

    theta = r / s,        s = max(1, ||c||_inf / alpha),

with dual objective ``D(theta) = (1 / n) y^T theta - 1 / (2 n) ||theta||^2``.
Substituting ``y = X w + r`` gives the gap in a form free of cancellation
(both terms are non-negative)::

    gap = P(w) - D(theta) = ||r||^2 / (2 n) * (1 - 1 / s)^2
                            + (alpha * ||w||_1 - w^T c / s).

The relative gap reported and tested against ``tol`` is ``gap / P(w)``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.sparse
from sklearn.exceptions import ConvergenceWarning

__all__ = [
    "LassoConvergenceWarning",
    "LassoPathResult",
    "LassoResult",
    "alpha_max",
    "duality_gap",
    "lasso",
    "lasso_path",
]


class LassoConvergenceWarning(ConvergenceWarning):
    """The LASSO solver stopped before reaching the requested relative gap.

    A subclass of scikit-learn's ``ConvergenceWarning`` so that the usual
    ``warnings.filterwarnings`` calls for scikit-learn also catch it.
    """


@dataclass(frozen=True)
class LassoResult:
    """Solution of one LASSO problem with its optimality certificate.

    Attributes
    ----------
    coef : (p,) ndarray
        The weights ``w``.
    objective : float
        Primal objective ``P(w) = ||y - X w||^2 / (2 n) + alpha ||w||_1``.
    duality_gap : float
        ``P(w) - D(theta) >= 0`` for the scaled-residual dual point (module
        docstring); an upper bound on ``P(w) - min P``.
    relative_gap : float
        ``duality_gap / objective`` (0 when both are 0).
    n_iter : int
        Working-set iterations (each costs one ``X^T r`` product).
    active : (m,) int ndarray
        Sorted indices of the non-zero weights.
    converged : bool
        Whether ``relative_gap <= tol``.
    """

    coef: np.ndarray
    objective: float
    duality_gap: float
    relative_gap: float
    n_iter: int
    active: np.ndarray
    converged: bool


@dataclass(frozen=True)
class LassoPathResult:
    """Solutions for several penalties, from the largest to the smallest.

    Attributes
    ----------
    alphas : (q,) ndarray
        The penalties, sorted in decreasing order.
    coefs : (p, q) ndarray
        Column ``i`` holds the weights for ``alphas[i]`` (scikit-learn's layout).
    objectives, duality_gaps, relative_gaps : (q,) ndarray
        Certificates per penalty, as in :class:`LassoResult`.
    n_iter : (q,) int ndarray
        Working-set iterations per penalty.
    converged : (q,) bool ndarray
        Whether each solution reached ``relative_gap <= tol``.
    """

    alphas: np.ndarray
    coefs: np.ndarray
    objectives: np.ndarray
    duality_gaps: np.ndarray
    relative_gaps: np.ndarray
    n_iter: np.ndarray
    converged: np.ndarray


# --------------------------------------------------------------------------------------
# validation


def _check_X_y(X, y):
    if scipy.sparse.issparse(X):
        if X.ndim != 2:
            raise ValueError(f"X: expected a 2-D matrix, got {X.ndim} dimensions")
        X = scipy.sparse.csc_array(X, dtype=np.float64)
        data = X.data
    else:
        X = np.asarray(X)
        if X.ndim != 2:
            raise ValueError(f"X: expected a 2-D (n, p) array, got shape {X.shape}")
        if not (np.issubdtype(X.dtype, np.floating) or np.issubdtype(X.dtype, np.integer)
                or X.dtype == bool):
            raise TypeError(f"X: expected a numeric array, got dtype {X.dtype}")
        X = np.asarray(X, dtype=np.float64)
        data = X
    if X.shape[0] == 0 or X.shape[1] == 0:
        raise ValueError(f"X: expected at least one row and one column, got shape {X.shape}")
    bad = ~np.isfinite(data)
    if bad.any():
        raise ValueError(f"X: {int(bad.sum())} values are not finite")
    y = np.asarray(y)
    if not (np.issubdtype(y.dtype, np.floating) or np.issubdtype(y.dtype, np.integer)):
        raise TypeError(f"y: expected a numeric array, got dtype {y.dtype}")
    y = np.asarray(y, dtype=np.float64)
    if y.ndim != 1:
        raise ValueError(f"y: expected a 1-D (n,) array, got shape {y.shape}")
    if y.shape[0] != X.shape[0]:
        raise ValueError(
            f"y: has {y.shape[0]} values but X has {X.shape[0]} rows (shape mismatch)"
        )
    bad = np.flatnonzero(~np.isfinite(y))
    if bad.size:
        where = ", ".join(map(str, bad[:10])) + (", ..." if bad.size > 10 else "")
        raise ValueError(f"y: {bad.size} values are not finite (at {where})")
    return X, y


def _check_alpha(alpha, name="alpha"):
    try:
        alpha = float(alpha)
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected a real number, got {alpha!r}") from None
    if not np.isfinite(alpha):
        raise ValueError(f"{name}: must be finite, got {alpha}")
    if alpha <= 0:
        raise ValueError(
            f"{name}: must be positive, got {alpha} (alpha = 0 is least squares, "
            "whose solution is not unique when p > n)"
        )
    return alpha


def _check_tol(tol):
    tol = float(tol)
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol: must be a positive number, got {tol}")
    return tol


# --------------------------------------------------------------------------------------
# certificates


def _xt(X, v):
    """``X^T v`` for dense or sparse ``X``."""
    return X.T @ v


def _gap(r, w_nz, c, c_inf, alpha, n):
    """Objective, duality gap of the scaled-residual dual point (module docstring)."""
    rr = float(r @ r)
    l1 = float(np.abs(w_nz).sum())
    primal = rr / (2 * n) + alpha * l1
    s = max(1.0, c_inf / alpha)
    gap = rr / (2 * n) * (1.0 - 1.0 / s) ** 2 + (alpha * l1 - float(w_nz @ c) / s)
    # Each term is >= 0 in exact arithmetic; clip rounding noise.
    return primal, max(gap, 0.0)


def alpha_max(X, y):
    """Smallest penalty for which ``w = 0`` solves the LASSO.

    Parameters
    ----------
    X : (n, p) array or sparse matrix
    y : (n,) array

    Returns
    -------
    float
        ``||X^T y||_inf / n``.
    """
    X, y = _check_X_y(X, y)
    return float(np.max(np.abs(_xt(X, y)))) / X.shape[0]


def duality_gap(X, y, coef, alpha):
    """Certify any weights: primal objective, duality gap and relative gap.

    Parameters
    ----------
    X : (n, p) array or sparse matrix
    y : (n,) array
    coef : (p,) array
        Weights to certify.
    alpha : float
        Penalty, > 0.

    Returns
    -------
    objective, gap, relative_gap : float
        ``P(coef)``, ``P(coef) - D(theta)`` with the dual point
        ``theta = r / max(1, ||X^T r||_inf / (n alpha))`` (module docstring), and
        their ratio.
    """
    X, y = _check_X_y(X, y)
    alpha = _check_alpha(alpha)
    coef = np.asarray(coef, dtype=np.float64)
    if coef.shape != (X.shape[1],):
        raise ValueError(f"coef: expected shape ({X.shape[1]},), got {coef.shape}")
    n = X.shape[0]
    r = y - X @ coef
    c = _xt(X, r) / n
    primal, gap = _gap(r, coef, c, float(np.max(np.abs(c))), alpha, n)
    return primal, gap, (gap / primal if primal > 0 else 0.0)


# --------------------------------------------------------------------------------------
# the restricted problem: LARS/homotopy on a small Gram matrix


def _homotopy(G, b, n, alpha, max_steps):
    """LASSO path on a small working set, from ``alpha_max`` down to ``alpha``.

    Parameters
    ----------
    G : (m, m) ndarray
        Gram matrix ``X_W^T X_W``.
    b : (m,) ndarray
        ``X_W^T y``.
    n : int
        Number of rows (objective scaling).
    alpha : float
        Target penalty.
    max_steps : int

    Returns
    -------
    active : (a,) int ndarray
        Positions (into ``W``) of the final active set.
    w : (a,) ndarray
        Their weights.
    """
    m = b.shape[0]
    c = b / n
    j0 = int(np.argmax(np.abs(c)))
    lam = float(abs(c[j0]))
    if lam <= alpha:
        return np.zeros(0, dtype=np.intp), np.zeros(0)
    # The active set is at most n columns, so its Gram inverse is kept
    # explicitly and updated by blocks (O(a^2) per event; a fresh factorisation
    # would cost more in call overhead than in flops at this size).
    active = np.array([j0], dtype=np.intp)
    Ginv = np.array([[1.0 / G[j0, j0]]])
    w = np.zeros(1)
    signs = np.array([np.sign(c[j0])])
    excluded = np.zeros(m, dtype=bool)  # active, just dropped, or degenerate
    excluded[j0] = True
    tiny = np.finfo(float).eps * 16
    dropped = -1
    for _ in range(max_steps):
        # Equiangular direction: (G_AA / n) d = s_A keeps active |c_j| = lam.
        d = n * (Ginv @ signs)
        a = G[:, active] @ d / n  # rate of decrease of c; a_A = s_A
        # Step to penalty alpha, to the next join and to the next drop.
        gamma = lam - alpha
        event, idx = 0, -1
        with np.errstate(divide="ignore", invalid="ignore"):
            g1 = (lam - c) / (1.0 - a)
            g2 = (lam + c) / (1.0 + a)
        g = np.minimum(np.where(g1 > tiny * lam, g1, np.inf),
                       np.where(g2 > tiny * lam, g2, np.inf))
        g[excluded] = np.inf
        if dropped >= 0:
            # A column that just left has |c_j| = lam; it must not re-enter at
            # once through rounding (it left because its weight crossed zero).
            excluded[dropped] = False
            dropped = -1
        j = int(np.argmin(g))
        if g[j] < gamma:
            gamma, event, idx = float(g[j]), 1, j
        with np.errstate(divide="ignore", invalid="ignore"):
            gd = -w / d
        k = int(np.argmin(np.where(gd > 0, gd, np.inf)))
        if gd[k] > 0 and gd[k] < gamma:
            gamma, event, idx = float(gd[k]), 2, k
        w = w + gamma * d
        lam -= gamma
        if event == 0:
            break
        if event == 1:
            gA = G[active, idx]
            v = Ginv @ gA
            schur = G[idx, idx] - gA @ v
            if not schur > 1e-12 * G[idx, idx]:
                # Column dependent on the active set (not in general position):
                # skip it for this solve; the outer certificate still judges.
                excluded[idx] = True
                c = (b - G[:, active] @ w) / n
                continue
            a_ = len(active)
            new = np.empty((a_ + 1, a_ + 1))
            new[:a_, :a_] = Ginv + np.outer(v, v) / schur
            new[:a_, a_] = new[a_, :a_] = -v / schur
            new[a_, a_] = 1.0 / schur
            Ginv = new
            active = np.append(active, idx)
            excluded[idx] = True
            c = (b - G[:, active[:-1]] @ w) / n
            signs = np.append(signs, np.sign(c[idx]))
            w = np.append(w, 0.0)
        else:
            dropped = int(active[idx])
            keep = np.arange(len(active)) != idx
            e = Ginv[keep, idx]
            Ginv = Ginv[np.ix_(keep, keep)] - np.outer(e, e) / Ginv[idx, idx]
            active, signs, w = active[keep], signs[keep], w[keep]
            if active.size == 0:
                # Cannot happen for a drop at lam > alpha in exact arithmetic.
                break
            # excluded[dropped] stays True for exactly one step (see above).
            c = (b - G[:, active] @ w) / n
            continue
        # Refresh the correlations from scratch to stop rounding drift.
        c = (b - G[:, active] @ w) / n
    return active, w


def _polish(XA, y, signs, n, alpha):
    """Stationarity on a fixed active set, from a QR factorisation of ``X_A``.

    Solves ``X_A^T (y - X_A w) = n alpha s`` with ``X_A = Q R``:
    ``R^T z = s`` then ``R w = Q^T y - n alpha z``.  Returns None if ``X_A`` is
    rank deficient or the signs do not agree (the path weights are then kept).
    """
    if XA.shape[1] == 0 or XA.shape[1] > XA.shape[0]:
        return None
    Q, R = np.linalg.qr(XA)
    diag = np.abs(np.diag(R))
    if diag.min() <= 1e-13 * diag.max():
        return None
    z = scipy.linalg.solve_triangular(R, signs, trans="T", check_finite=False)
    w = scipy.linalg.solve_triangular(R, Q.T @ y - n * alpha * z, check_finite=False)
    if np.any(np.sign(w) != signs):
        return None
    return w


def _columns(X, idx):
    if scipy.sparse.issparse(X):
        return X[:, idx].toarray()
    return X[:, idx]


# --------------------------------------------------------------------------------------
# public solvers


def _solve(X, y, alpha, tol, max_iter, w0, c_y, n_init):
    """Working-set loop on validated inputs; returns a LassoResult."""
    n, p = X.shape
    if w0 is not None and np.any(w0):
        W = np.flatnonzero(w0)
    else:
        W = np.zeros(0, dtype=np.intp)
    # Seed with the columns most correlated with y (the first ones on the path).
    k = min(p, n_init)
    top = np.argpartition(-np.abs(c_y), k - 1)[:k] if k < p else np.arange(p)
    W = np.union1d(W, top)
    n_add = max(n, 10)
    coef = np.zeros(p)
    primal = gap = np.inf
    it = 0
    converged = False
    support = np.zeros(0, dtype=np.intp)
    w_sup = np.zeros(0)
    for it in range(1, max_iter + 1):
        XW = _columns(X, W)
        G = XW.T @ XW
        bW = XW.T @ y
        pos, w = _homotopy(G, bW, n, alpha, max_steps=20 * n + 10 * W.size)
        if pos.size:
            XA = XW[:, pos]
            wp = _polish(XA, y, np.sign(w), n, alpha)
            if wp is not None:
                w = wp
            r = y - XA @ w
        else:
            r = y.copy()
        keep = w != 0
        support, w_sup = W[pos[keep]], w[keep]
        c = _xt(X, r) / n
        absc = np.abs(c)
        c_inf = float(absc.max())
        primal, gap = _gap(r, w_sup, c[support], c_inf, alpha, n)
        if gap <= tol * primal:
            converged = True
            break
        # Add the strongest violators of |c_j| <= alpha outside W.
        absc[W] = 0.0
        viol = np.flatnonzero(absc > alpha)
        if viol.size == 0:
            # The restricted solution is not accurate enough to certify; nothing
            # else can be gained by growing W.
            break
        if viol.size > n_add:
            viol = viol[np.argpartition(-absc[viol], n_add - 1)[:n_add]]
        W = np.union1d(W, viol)
    order = np.argsort(support)
    support, w_sup = support[order], w_sup[order]
    coef[support] = w_sup
    rel = gap / primal if primal > 0 else 0.0
    return LassoResult(
        coef=coef,
        objective=float(primal),
        duality_gap=float(gap),
        relative_gap=float(rel),
        n_iter=it,
        active=support,
        converged=converged,
    )


def _warn(res, alpha, tol):
    warnings.warn(
        f"lasso: alpha={alpha:g} stopped after {res.n_iter} working-set iterations "
        f"at relative duality gap {res.relative_gap:.3g} > tol={tol:g}",
        LassoConvergenceWarning,
        stacklevel=3,
    )


def lasso(X, y, alpha, *, tol=1e-6, max_iter=50, coef_init=None):
    """Solve the LASSO exactly and certify the solution with a duality gap.

    Minimises ``||y - X w||^2 / (2 n) + alpha * ||w||_1`` (scikit-learn's
    ``Lasso`` scaling; no intercept: centre ``y`` and ``X`` yourself if you need
    one -- DM-IRL does not, SPEC §7) by a working-set loop around an exact
    homotopy on the working set (module docstring).  Built for ``n << p``.

    Parameters
    ----------
    X : (n, p) array or scipy.sparse matrix
        Design matrix (for DM-IRL: ``M``, rows ``psi(tau_i)``, SPEC §1).  Converted
        to float64 (float32 and integer input accepted); never modified.
    y : (n,) array
        Targets (the scores ``v``).
    alpha : float
        Penalty, > 0.  ``w = 0`` is optimal for ``alpha >= alpha_max(X, y)``.
    tol : float, default 1e-6
        Required relative duality gap ``gap / P(w)``.
    max_iter : int, default 50
        Maximum working-set iterations (each costs one ``X^T r`` product).
    coef_init : (p,) array, optional
        Warm start: its support seeds the working set.

    Returns
    -------
    LassoResult
        Weights, objective, duality gap, relative gap, iterations, support and
        whether ``relative_gap <= tol``.

    Warns
    -----
    LassoConvergenceWarning
        If the relative gap is still above ``tol`` when the loop stops.

    Notes
    -----
    The solution is unique when the columns are in general position (for
    instance, drawn from a continuous distribution); it then has at most ``n``
    non-zeros.
    """
    X, y = _check_X_y(X, y)
    alpha = _check_alpha(alpha)
    tol = _check_tol(tol)
    max_iter = int(max_iter)
    if max_iter < 1:
        raise ValueError(f"max_iter: must be >= 1, got {max_iter}")
    n, p = X.shape
    w0 = None
    if coef_init is not None:
        w0 = np.asarray(coef_init, dtype=np.float64)
        if w0.shape != (p,):
            raise ValueError(f"coef_init: expected shape ({p},), got {w0.shape}")
        if not np.all(np.isfinite(w0)):
            raise ValueError("coef_init: contains values that are not finite")
    c_y = np.asarray(_xt(X, y)).ravel()
    res = _solve(X, y, alpha, tol, max_iter, w0, c_y, n_init=2 * n)
    if not res.converged:
        _warn(res, alpha, tol)
    return res


def lasso_path(X, y, alphas, *, tol=1e-6, max_iter=50):
    """Solve the LASSO for several penalties with warm starts.

    Parameters
    ----------
    X : (n, p) array or scipy.sparse matrix
    y : (n,) array
    alphas : (q,) array_like
        Penalties, each > 0; solved from the largest to the smallest, each warm
        started from the previous solution's support.
    tol, max_iter
        As in :func:`lasso`, per penalty.

    Returns
    -------
    LassoPathResult
        ``alphas`` sorted in decreasing order and ``coefs`` of shape ``(p, q)``.
    """
    X, y = _check_X_y(X, y)
    tol = _check_tol(tol)
    alphas = np.asarray(alphas, dtype=np.float64).ravel()
    if alphas.size == 0:
        raise ValueError("alphas: expected at least one penalty")
    for a in alphas:
        _check_alpha(a, name="alphas")
    alphas = np.sort(alphas)[::-1]
    n, p = X.shape
    c_y = np.asarray(_xt(X, y)).ravel()
    coefs = np.zeros((p, alphas.size))
    stats = np.zeros((4, alphas.size))
    conv = np.zeros(alphas.size, dtype=bool)
    w0 = None
    for i, a in enumerate(alphas):
        res = _solve(X, y, a, tol, int(max_iter), w0, c_y, n_init=2 * n)
        if not res.converged:
            _warn(res, a, tol)
        coefs[:, i] = res.coef
        stats[:, i] = res.objective, res.duality_gap, res.relative_gap, res.n_iter
        conv[i] = res.converged
        w0 = res.coef
    return LassoPathResult(
        alphas=alphas,
        coefs=coefs,
        objectives=stats[0],
        duality_gaps=stats[1],
        relative_gaps=stats[2],
        n_iter=stats[3].astype(int),
        converged=conv,
    )
