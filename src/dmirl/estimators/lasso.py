"""Exact LASSO for few rows and many columns, certified by a duality gap.

The DM-IRL LASSO variant (docs/design.md, "The method") fits ``r`` (about 30)
scores with a pool of ``k`` (about 63,000) non-negative features at ``alpha =
1e-3``.  At an ``alpha`` this small the solution interpolates the scores with
about ``r`` features, and coordinate descent stalls far from it (docs/design.md,
"Findings": scikit-learn's ``Lasso`` at default settings stops at ``max_iter``
with ~2,000 non-zeros and a poor reward).  This module solves the problem
exactly instead.

Objective (scikit-learn's scaling, no intercept)::

    P(w) = 1 / (2 n) * ||y - X w||_2^2 + alpha * ||w||_1,        X : (n, p)

Method (measured in ``benchmarks/bench_lasso.py``): a working-set loop in the
``n``-dimensional space.

1. Start from a working set ``W`` of the ``10 n`` columns most correlated with
   ``y`` (plus the support of ``coef_init``).
2. Follow the LARS/homotopy path (Efron et al. 2004, lasso modification) of the
   LASSO restricted to ``W``, from ``alpha_max(W)`` down to ``alpha``, on the small
   Gram matrix ``X_W^T X_W`` (:mod:`dmirl.estimators._homotopy`); the active set
   has at most ``n`` columns, so the inverse of its Gram block is updated by
   blocks at each join or drop.  Every segment of the path is recorded.  The
   weights of the final active set ``A`` with signs ``s`` are then polished from a
   QR factorisation of ``X_A`` (the stationarity equations ``X_A^T (y - X_A w_A) =
   n alpha s``).
3. One product ``c = X^T r / n`` over all ``p`` columns gives the duality gap
   (below).  Stop when ``gap <= tol * P(w)``.  Otherwise add the ``3 n`` columns
   violating ``|c_j| <= alpha`` most strongly to ``W`` and resume the recorded
   path at the first point where one of them would have joined (exact: the path
   on the larger set coincides with the old one up to that point), then repeat.
   The same check is made, without the gap, at 8 penalties spaced geometrically
   between ``alpha_max`` and ``alpha`` on the way down, so that columns enter
   ``W`` roughly in path order and resumes happen near the end of the path.

Every step is vectorised over the working set; the only loops are over path
events and working-set iterations, each far cheaper than the ``X^T u`` product
over all ``p`` columns that every step of a full-problem LARS path costs.

Degenerate inputs.  The DM-IRL matrices themselves are degenerate: on the
paper's Fig. 1d / 2c data (the expanded terrain pool summed over 5-30
trajectories, max-scaled) groups of up to ~400 columns are exactly identical, and
at small n thousands of columns tie at a single vertex of the path (all columns
whose largest entry is in the same row).  Four rules keep the path exact and
short there (``benchmarks/bench_lasso.py --real`` exercises them):

- exact copies of a column never enter ``W`` (equal hashes of the column's
  bits, confirmed by comparing the columns); the weight found for a column is
  finally split equally among all its copies in ``X`` -- any split is optimal,
  the equal one is the least-norm one and does not depend on the column order;
- once ``|A| = n`` (``X_A`` spans ``R^n``) no column can join, so none is tested;
  columns in the span of the active set are skipped without taking a step;
- a column found beyond the boundary ``|c_j| > lam`` (left there by a tie at a
  degenerate vertex, or by rounding) and moving outwards joins at once;
- the explicit inverse of the active Gram block is recomputed from scratch after
  joins and drops of nearly dependent columns (squared sine < 1e-6), and a
  column is tested with a fresh inverse when its squared sine is < 1e-5, so that
  the dependence test stays trustworthy; a join that would leave any active
  column with squared sine < 1e-9 against the others is refused, and after a
  join beyond the boundary the weights are re-solved from the stationarity
  equations (otherwise the excess stays as an offset in ``c``).

Without these rules the working-set loop stalls at its iteration cap with
relative gaps near 1 on such data.  Should the path still go wrong, it is re-run
once from ``alpha_max`` and, if that fails too, the certificate reports it
(``converged=False`` and a :class:`LassoConvergenceWarning`): it never
overstates convergence.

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
from typing import Any

import numpy as np
import scipy.sparse
from sklearn.exceptions import ConvergenceWarning

from .._typing import ArrayLike
from ..linalg import single_threaded_blas, transposed_product
from ._homotopy import HomotopyPath, polish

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


@dataclass(frozen=True, eq=False)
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


@dataclass(frozen=True, eq=False)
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


#: ``X (n, p)``: a float64 ndarray or a scipy.sparse csc_array
Matrix = Any


def _check_X_y(X: Any, y: ArrayLike) -> tuple[Matrix, np.ndarray]:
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


def _check_alpha(alpha: float, name: str = "alpha") -> float:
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


def _check_tol(tol: float) -> float:
    tol = float(tol)
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol: must be a positive number, got {tol}")
    return tol


# --------------------------------------------------------------------------------------
# certificates


def _gap(r: np.ndarray, w_nz: np.ndarray, c: np.ndarray, c_inf: float, alpha: float,
         n: int) -> tuple[float, float]:
    """Objective, duality gap of the scaled-residual dual point (module docstring)."""
    rr = float(r @ r)
    l1 = float(np.abs(w_nz).sum())
    primal = rr / (2 * n) + alpha * l1
    s = max(1.0, c_inf / alpha)
    gap = rr / (2 * n) * (1.0 - 1.0 / s) ** 2 + (alpha * l1 - float(w_nz @ c) / s)
    # Each term is >= 0 in exact arithmetic; clip rounding noise.
    return primal, max(gap, 0.0)


def alpha_max(X: Any, y: ArrayLike) -> float:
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
    return float(np.max(np.abs(transposed_product(X, y)))) / int(X.shape[0])


def duality_gap(X: Any, y: ArrayLike, coef: ArrayLike,
                alpha: float) -> tuple[float, float, float]:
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
    c = transposed_product(X, r) / n
    primal, gap = _gap(r, coef, c, float(np.max(np.abs(c))), alpha, n)
    return primal, gap, (gap / primal if primal > 0 else 0.0)


def _columns(X: Matrix, idx: np.ndarray) -> np.ndarray:
    cols: np.ndarray = X[:, idx].toarray() if scipy.sparse.issparse(X) else X[:, idx]
    return cols


# --------------------------------------------------------------------------------------
# public solvers


_N_INIT = 10  # initial working set: _N_INIT * n columns (benchmarks/bench_lasso.py)
_N_CHECK = 8  # intermediate penalties checked on the way to alpha
_N_ADD = 3  # columns added per working-set iteration: _N_ADD * n


class _WorkingSet:
    """Columns ``W`` of ``X`` (append-only), their Gram matrix and the path on them.

    Exact duplicate columns never enter ``W`` twice: histogram-like data (the
    expanded terrain pool summed over few trajectories) has groups of hundreds
    of identical max-scaled columns, which would otherwise fill the columns
    added per iteration with copies (each copy only ties with its twin).
    Leaving copies out is exact: a copy has the same ``c_j`` as its twin, so the
    certificate over all ``p`` columns is unchanged, and the twin carries the
    group's weight (any split of it among copies is equally optimal).
    Duplicates are proposed by an exact hash of the candidate columns' bits
    (only candidates and members are hashed: no product over all ``p``
    columns) and confirmed by comparing the columns; for the final split,
    copies of the support are found by equal ``c_j`` (the certificate's
    product), again confirmed by comparison.
    """

    def __init__(self, X: Matrix, y: np.ndarray, c_y: np.ndarray, w0: np.ndarray | None,
                 n_init: int):
        self.X, self.y, self.n = X, y, X.shape[0]
        # Odd multipliers of an exact, position-independent hash of a column's
        # bits (uint64 arithmetic wraps): copies have equal keys.
        rng = np.random.default_rng(0x5EED)
        self._mult = rng.integers(1, 2**62, size=self.n, dtype=np.uint64) * 2 + 1
        self.idx = np.zeros(0, dtype=np.intp)
        self.XW = np.zeros((self.n, 0))
        self.wkey = np.zeros(0, dtype=np.uint64)
        self.member = np.zeros(X.shape[1], dtype=bool)
        self.idx = self._initial(c_y, w0, n_init)
        self.XW = _columns(X, self.idx)
        self.wkey = self._key(self.XW)
        self.path = HomotopyPath(self.XW.T @ self.XW, self.XW.T @ y, self.n)
        self.member[self.idx] = True

    def _key(self, cols: np.ndarray) -> np.ndarray:
        """(m,) uint64 hash of the bits of each column of ``cols`` (n, m)."""
        bits = np.ascontiguousarray(cols, dtype=np.float64).view(np.uint64)
        key: np.ndarray = (bits * self._mult[:, None]).sum(axis=0, dtype=np.uint64)
        return key

    def _initial(self, c_y: np.ndarray, w0: np.ndarray | None, n_init: int) -> np.ndarray:
        """Seed: the columns most correlated with ``y`` (first on the path), one
        per group of duplicates, and the support of a warm start."""
        p = c_y.shape[0]
        absc = np.abs(c_y)
        k = min(p, 4 * n_init)
        top = np.sort(np.argpartition(-absc, k - 1)[:k]) if k < p else np.arange(p)
        top = top[np.argsort(-absc[top], kind="stable")]  # ties: lowest index first
        warm = np.flatnonzero(w0) if w0 is not None else np.zeros(0, dtype=np.intp)
        warm = self._unique(warm)
        top = self._unique(np.concatenate([warm, top]))
        return np.sort(top[: warm.size + n_init])

    def _unique(self, cand: np.ndarray) -> np.ndarray:
        """``cand`` (in priority order) without copies of ``W`` members or of an
        earlier candidate (equal hash keys, confirmed by comparing columns)."""
        if cand.size == 0:
            return cand
        cols = _columns(self.X, cand)
        keys = self._key(cols)
        drop = np.zeros(cand.size, dtype=bool)
        if self.idx.size:
            order = np.argsort(self.wkey, kind="stable")
            wk = self.wkey[order]
            pos = np.minimum(np.searchsorted(wk, keys), wk.size - 1)
            hit = np.flatnonzero(wk[pos] == keys)
            if hit.size:
                same = np.all(cols[:, hit] == self.XW[:, order[pos[hit]]], axis=0)
                drop[hit[same]] = True
        _, first, inv = np.unique(keys, return_index=True, return_inverse=True)
        rep = first[inv.ravel()]
        dup = np.flatnonzero(rep != np.arange(cand.size))
        if dup.size:
            same = np.all(cols[:, dup] == cols[:, rep[dup]], axis=0)
            drop[dup[same]] = True
        return cand[~drop]

    def add(self, new: np.ndarray) -> None:
        XV = _columns(self.X, new)
        cross = self.XW.T @ XV
        G = np.block([[self.path.G, cross], [cross.T, XV.T @ XV]])
        b = np.concatenate([self.path.b, XV.T @ self.y])
        self.idx = np.concatenate([self.idx, new])
        self.XW = np.hstack([self.XW, XV])
        self.wkey = np.concatenate([self.wkey, self._key(XV)])
        self.member[new] = True
        self.path.extend(G, b)

    def correlations(self, alpha: float) -> np.ndarray:
        """``X^T r / n`` on all columns for the path's (unpolished) solution."""
        pos, w = self.path.at(alpha)
        r = self.y - self.XW[:, pos] @ w
        c: np.ndarray = np.asarray(transposed_product(self.X, r)).ravel() / self.n
        return c

    def certify(self, alpha: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
        """Solution at ``alpha`` read off the path, polished, with its certificate.

        Returns ``(support, w, c, primal, gap)`` with ``c = X^T r / n`` on all
        columns.
        """
        X, y, n = self.X, self.y, self.n
        pos, w = self.path.at(alpha)
        if pos.size:
            XA = self.XW[:, pos]
            wp = polish(XA, y, np.sign(w), n, alpha)
            if wp is not None:
                w = wp
            r = y - XA @ w
        else:
            r = y.copy()
        keep = w != 0
        support, w = self.idx[pos[keep]], w[keep]
        c = np.asarray(transposed_product(X, r)).ravel() / n
        primal, gap = _gap(r, w, c[support], float(np.max(np.abs(c))), alpha, n)
        return support, w, c, primal, gap

    def violators(self, c: np.ndarray, alpha: float, n_add: int) -> np.ndarray:
        """Up to ``n_add`` columns outside ``W`` with the largest ``|c_j| > alpha``,
        one per group of duplicates (none duplicating a member of ``W``)."""
        absc = np.abs(c)
        absc[self.member] = 0.0
        viol = np.flatnonzero(absc > alpha)
        # The strongest 4 n_add violators (ties: lowest index first), then 16
        # n_add, ... until n_add distinct ones are found (copies come in groups
        # of up to a few hundred); a partial selection costs O(|viol|), a full
        # sort of the tens of thousands of violators at a checkpoint would not.
        block = 4 * n_add
        while True:
            if block < viol.size:
                top = np.sort(viol[np.argpartition(-absc[viol], block - 1)[:block]])
            else:
                top = viol
            top = top[np.argsort(-absc[top], kind="stable")]
            out = self._unique(top)
            if out.size >= n_add or top.size == viol.size:
                return out[:n_add]
            block *= 4

    def spread(self, support: np.ndarray, w: np.ndarray,
               c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Share each weight equally among the exact copies of its column.

        Any split of a weight among identical columns is optimal (same ``X w``,
        same ``||w||_1``, same certificate); the equal split is the one of least
        Euclidean norm, and it does not depend on the order of the columns.
        Returns ``(support, w)`` sorted by column.
        """
        if support.size:
            hit = np.flatnonzero(np.isin(c, c[support]))
            if hit.size > support.size:
                cols = _columns(self.X, support)
                sup, ws = [], []
                for i, j in enumerate(support):
                    cand = hit[c[hit] == c[j]]
                    same = cand[np.all(_columns(self.X, cand) == cols[:, i:i + 1], axis=0)]
                    sup.append(same)
                    ws.append(np.full(same.size, w[i] / same.size))
                support, w = np.concatenate(sup), np.concatenate(ws)
        order = np.argsort(support)
        return support[order], w[order]



def _solve_on(ws: _WorkingSet, alpha: float, tol: float, max_iter: int, n_add: int,
              n_checkpoints: int = 0) -> LassoResult:
    """Working-set loop for one penalty; returns a LassoResult.

    With ``n_checkpoints`` > 0 the path first stops at that many penalties
    spaced geometrically between the current end of the path and ``alpha``, and
    adds the violators found there (one ``X^T r`` product each): columns then
    enter the working set roughly in path order, so the path is resumed near
    its end rather than near its start.
    """
    n, p = ws.X.shape
    max_steps = 50 * n + 10 * ws.idx.size
    if n_checkpoints and ws.path.lam > alpha:
        for a in np.geomspace(ws.path.lam, alpha, n_checkpoints + 2)[1:-1]:
            ws.path.run(a, max_steps)
            viol = ws.violators(ws.correlations(a), a, n_add)
            if viol.size:
                ws.add(viol)
    it = 0
    converged = restarted = False
    for it in range(1, max_iter + 1):  # noqa: B007  (read after the loop)
        ws.path.run(alpha, max_steps)
        support, w, c, primal, gap = ws.certify(alpha)
        if gap <= tol * primal:
            converged = True
            break
        viol = ws.violators(c, alpha, n_add)
        if viol.size == 0:
            # Nothing outside W violates: the restricted path went wrong
            # (rounding at ties, or a resume next to a degenerate point).
            # Follow the path on W once more from alpha_max, without resumes.
            if restarted:
                break
            restarted = True
            ws.path.restart()
            continue
        ws.add(viol)
    support, w = ws.spread(support, w, c)
    coef = np.zeros(p)
    coef[support] = w
    return LassoResult(
        coef=coef,
        objective=float(primal),
        duality_gap=float(gap),
        relative_gap=float(gap / primal) if primal > 0 else 0.0,
        n_iter=it,
        active=support,
        converged=converged,
    )


def _warn(res: LassoResult, alpha: float, tol: float, stacklevel: int = 3) -> None:
    warnings.warn(
        f"lasso: alpha={alpha:g} stopped after {res.n_iter} working-set iterations "
        f"at relative duality gap {res.relative_gap:.3g} > tol={tol:g}",
        LassoConvergenceWarning,
        stacklevel=stacklevel,
    )


def lasso(X: Any, y: ArrayLike, alpha: float, *, tol: float = 1e-6, max_iter: int = 50,
          coef_init: ArrayLike | None = None) -> LassoResult:
    """Solve the LASSO exactly and certify the solution with a duality gap.

    Minimises ``||y - X w||^2 / (2 n) + alpha * ||w||_1`` (scikit-learn's
    ``Lasso`` scaling; no intercept: centre ``y`` and ``X`` yourself if you need
    one -- DM-IRL does not: docs/design.md, "Findings") by a working-set loop around an exact
    homotopy on the working set (module docstring).  Built for ``n << p``.

    Parameters
    ----------
    X : (n, p) array or scipy.sparse matrix
        Design matrix (for DM-IRL: ``M``, rows ``psi(tau_i)``: docs/design.md,
        "Conventions").  Converted to float64 (float32 and integer input
        accepted); never modified.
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

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> res = dmirl.lasso(np.eye(3), np.array([1.0, 0.0, -2.0]), alpha=0.1)
    >>> res.coef, res.converged                    # soft-thresholded by r * alpha = 0.3
    (array([ 0.7,  0. , -1.7]), True)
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
    with single_threaded_blas():
        c_y = np.asarray(transposed_product(X, y)).ravel()
        ws = _WorkingSet(X, y, c_y, w0, _N_INIT * n)
        res = _solve_on(ws, alpha, tol, max_iter, _N_ADD * n, _N_CHECK)
    if not res.converged:
        _warn(res, alpha, tol)
    return res


def lasso_path(X: Any, y: ArrayLike, alphas: ArrayLike, *, tol: float = 1e-6,
               max_iter: int = 50) -> LassoPathResult:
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
    with single_threaded_blas():
        return _path(X, y, alphas, tol, int(max_iter))


def _path(X: Matrix, y: np.ndarray, alphas: np.ndarray, tol: float,
          max_iter: int) -> LassoPathResult:
    n, p = X.shape
    c_y = np.asarray(transposed_product(X, y)).ravel()
    coefs = np.zeros((p, alphas.size))
    stats = np.zeros((4, alphas.size))
    conv = np.zeros(alphas.size, dtype=bool)
    # One path serves every penalty: run it down to the smallest, read each
    # solution off it, and grow the working set where a certificate fails.
    ws = _WorkingSet(X, y, c_y, None, _N_INIT * n)
    for i, a in enumerate(alphas):
        res = _solve_on(ws, a, tol, max_iter, _N_ADD * n)
        if not res.converged:
            _warn(res, a, tol, stacklevel=4)
        coefs[:, i] = res.coef
        stats[:, i] = res.objective, res.duality_gap, res.relative_gap, res.n_iter
        conv[i] = res.converged
    return LassoPathResult(
        alphas=alphas,
        coefs=coefs,
        objectives=stats[0],
        duality_gaps=stats[1],
        relative_gaps=stats[2],
        n_iter=stats[3].astype(int),
        converged=conv,
    )
