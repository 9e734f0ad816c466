"""The LARS/homotopy path of the LASSO on a small Gram matrix (Efron et al. 2004).

The restricted problem of :mod:`dmirl.estimators.lasso`: the path of
``min_w ||y - X_W w||^2 / (2 n) + lam ||w||_1`` over a working set ``W`` of
columns, followed from ``alpha_max(W)`` down by joins and drops of the active
set, on the Gram matrix ``X_W^T X_W`` alone (no product over all columns).
:class:`HomotopyPath` keeps every segment, so that a solution at any penalty
can be read off and the path resumed where an added column would have joined.

Its rules for degenerate data (ties, copies, nearly dependent columns) are
described in :mod:`dmirl.estimators.lasso`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg

__all__ = ["HomotopyPath", "join_steps", "polish"]

# A column joins the active set only if its squared sine with the span of the
# active columns exceeds this (below it the Gram inverse is rounding noise; the
# column is skipped and the duality gap judges the result).
_COLLINEAR = 1e-9
# A join candidate whose squared sine with the active set comes out below _ILL
# is tested again with a fresh inverse of the active Gram block (HomotopyPath._schur);
# joins and drops of columns with squared sine below _ILL_UPDATE refresh the
# inverse afterwards (block updates lose about eps / sine^2 each).
_ILL = 1e-5
_ILL_UPDATE = 1e-6


def join_steps(lam: float | np.ndarray, c: np.ndarray, a: np.ndarray,
               separate: bool = False) -> Any:
    """Decrease of the penalty at which each inactive column reaches the boundary.

    Along a segment ``c_j`` moves as ``c_j - g a_j`` and the penalty as
    ``lam - g``; column j joins when ``|c_j - g a_j| = lam - g`` moving
    outwards (``1 - a_j > 0`` for the upper boundary, ``1 + a_j > 0`` for the
    lower).  Columns on the boundary (ties, common with duplicated or
    max-scaled columns) *or already beyond it* and moving outwards join at
    ``g = 0``.  On the exact path no column is beyond the boundary; one that is
    got there through a degenerate vertex (several columns tied where
    ``|A| = n``, where the tied ones are skipped) or rounding, and joining it at
    once puts the path back on the restricted optimum (requiring ``|c_j| <=
    lam`` instead would leave such columns violating for the rest of the path).

    Parameters
    ----------
    lam : float or (K, 1) array
        Penalty at the start of the segment(s).
    c, a : (m,) or (K, m) arrays
        Correlations ``X_j^T r / n`` and their rates of decrease.
    separate : bool
        Return the upper- and lower-boundary steps apart.

    Returns
    -------
    g : ndarray, or (g_upper, g_lower)
        Same shape as ``c``; ``inf`` where the column never joins.
    """
    up, lo = 1.0 - a, 1.0 + a
    with np.errstate(divide="ignore", invalid="ignore"):
        g1 = np.where(up > 0, np.maximum(lam - c, 0.0) / up, np.inf)
        g2 = np.where(lo > 0, np.maximum(lam + c, 0.0) / lo, np.inf)
    return (g1, g2) if separate else np.minimum(g1, g2)


class HomotopyPath:
    """LARS/homotopy path (lasso modification) on a growing working set.

    The working set ``W`` is append-only, so positions stay valid when columns
    are added.  Every segment of the path is recorded so that (i) the solution
    at any penalty above the current end can be read off, and (ii) when columns
    are added, the path is resumed from the first point where one of them would
    have joined, instead of being recomputed from ``alpha_max``.

    Parameters
    ----------
    G : (m, m) ndarray
        Gram matrix ``X_W^T X_W``.
    b : (m,) ndarray
        ``X_W^T y``.
    n : int
        Number of rows (objective scaling ``1 / (2 n)``).
    """

    _TINY = np.finfo(float).eps * 16

    def __init__(self, G: np.ndarray, b: np.ndarray, n: int):
        self.n = n
        self.G = G
        self.b = b
        self.restart()

    def restart(self) -> None:
        # Segment k starts at penalty lams[k] with state (active, signs, w, Ginv),
        # moves w_A by +g * d for a decrease g of the penalty, and has length gams[k].
        self.hist: list[tuple[Any, ...]] = []
        c = self.b / self.n
        j0 = int(np.argmax(np.abs(c)))
        self.lam = float(abs(c[j0]))
        self.lam0 = self.lam
        # The active set holds at most n columns, so its Gram inverse is kept
        # explicitly and updated by blocks: O(a^2) per event, and cheaper in
        # call overhead than refactorising at this size.
        self.excluded = np.zeros(self.b.shape[0], dtype=bool)
        self.skipped: list[int] = []
        # (j, version) -> (v, schur), _schur
        self._last_schur: tuple[Any, tuple[np.ndarray, float]] = (None, (np.zeros(0), 0.0))
        self._version = 0  # bumped whenever the active set or its inverse changes
        self._reanchor = False
        self.dropped = -1
        self.c = c
        if self.lam == 0.0:  # y orthogonal to every column: w = 0 for all penalties
            self.active = np.zeros(0, dtype=np.intp)
            self.signs, self.w, self.Ginv = np.zeros(0), np.zeros(0), np.zeros((0, 0))
            return
        self.active = np.array([j0], dtype=np.intp)
        self.signs = np.array([np.sign(c[j0])])
        self.w = np.zeros(1)
        self.Ginv = np.array([[1.0 / self.G[j0, j0]]])
        self.excluded[j0] = True

    def _invert(self) -> None:
        """Recompute the Gram inverse of the active set from scratch."""
        A = self.active
        if A.size == 0:
            Ginv = np.zeros((0, 0))
        else:
            GAA = self.G[np.ix_(A, A)]
            try:
                Ginv = np.linalg.inv(GAA)
            except np.linalg.LinAlgError:  # exactly singular in floating point
                Ginv = np.linalg.pinv(GAA, hermitian=True)
        self.Ginv = (Ginv + Ginv.T) / 2
        self._version += 1

    def _schur(self, j: int) -> tuple[np.ndarray, float]:
        """``(v, schur)``: ``G_AA^{-1} g_Aj`` and the Schur complement of column j.

        The explicit inverse drifts after joins of nearly dependent columns,
        enough for a dependent column to pass the test below, so a small Schur
        complement is recomputed from a fresh inverse before it is trusted.
        """
        key = (j, self._version)
        if self._last_schur[0] == key:
            return self._last_schur[1]
        G = self.G
        gA = G[self.active, j]
        v = self.Ginv @ gA
        schur = G[j, j] - gA @ v
        if schur < _ILL * G[j, j]:
            self._invert()
            v = self.Ginv @ gA
            schur = G[j, j] - gA @ v
        self._last_schur = (key, (v, schur))
        return v, schur

    def _dependent(self, j: int) -> bool:
        """Whether column ``j`` is (numerically) in the span of the active columns."""
        if self.active.size >= self.n:
            return True
        return not self._schur(j)[1] > _COLLINEAR * self.G[j, j]

    def _join(self, j: int) -> bool:
        """Add column ``j`` (at zero weight) to the active set; False if degenerate."""
        G = self.G
        self.excluded[j] = True
        if self.active.size >= self.n:
            self.skipped.append(j)
            return False
        v, schur = self._schur(j)
        if not schur > _COLLINEAR * G[j, j]:
            # Column dependent on the active set (|A| = n already, or columns
            # not in general position): skip it until the active
            # set changes; the outer duality-gap certificate judges the result.
            self.skipped.append(j)
            return False
        a = self.active.size
        new = np.empty((a + 1, a + 1))
        new[:a, :a] = self.Ginv + np.outer(v, v) / schur
        new[:a, a] = new[a, :a] = -v / schur
        new[a, a] = 1.0 / schur
        A_new = np.append(self.active, j)
        if schur < _ILL_UPDATE * G[j, j]:
            # A badly conditioned update is not trusted, nor a join that leaves
            # an active column nearly dependent on the others (squared sine
            # 1 / (Ginv_kk G_kk) below _COLLINEAR): G_AA would turn singular.
            GAA = G[np.ix_(A_new, A_new)]
            try:
                new = np.linalg.inv(GAA)
            except np.linalg.LinAlgError:
                # exactly singular in floating point: j is dependent
                self.skipped.append(j)
                return False
            new = (new + new.T) / 2
            if not np.min(1.0 / (np.diag(new) * np.diag(GAA))) > _COLLINEAR:
                self.skipped.append(j)
                return False
        self._unskip()
        self.Ginv = new
        self.active = A_new
        self._version += 1
        self.signs = np.append(self.signs, np.sign(self.c[j]))
        self.w = np.append(self.w, 0.0)
        return True

    def _unskip(self) -> None:
        for j in self.skipped:
            self.excluded[j] = False
        self.skipped = []

    def _drop(self, k: int) -> None:
        self._unskip()
        self.dropped = int(self.active[k])  # stays excluded for one step
        self.dropped_sign = self.signs[k]
        keep = np.arange(self.active.size) != k
        e = self.Ginv[keep, k]
        ill = self.Ginv[k, k] * self.G[self.active[k], self.active[k]] > 1.0 / _ILL_UPDATE
        self.Ginv = self.Ginv[np.ix_(keep, keep)] - np.outer(e, e) / self.Ginv[k, k]
        self.active, self.signs, self.w = self.active[keep], self.signs[keep], self.w[keep]
        self._version += 1
        if ill:  # the dropped column was nearly dependent: downdate not trusted
            self._invert()

    def _refresh(self) -> None:
        # Correlations from scratch, to stop rounding drift along the path.
        self.c = (self.b - self.w @ self.G[self.active]) / self.n

    def run(self, alpha: float, max_steps: int) -> int:
        """Follow the path down to penalty ``alpha``; returns steps taken."""
        n, G = self.n, self.G
        steps = 0
        while self.lam > alpha and self.active.size and steps < max_steps:
            steps += 1
            lam = self.lam
            GA = G[self.active]
            if self._reanchor:
                # A column joined beyond the boundary (|c_j| > lam): re-solve the
                # stationarity equations G_AA w = b_A - n lam s_A (the exact path
                # on this active set) instead of keeping the accumulated
                # weights, or its excess stays as a fixed offset that becomes a
                # large relative error as lam -> alpha.  Weights this pushes to
                # the wrong side of zero are set to zero.
                self._reanchor = False
                w = self.Ginv @ (self.b[self.active] - n * lam * self.signs)
                w[w * self.signs < 0] = 0.0
                self.w = w
            # Correlations from scratch each step, to stop rounding drift.
            self.c = (self.b - self.w @ GA) / n
            # Equiangular direction: (G_AA / n) d = s_A keeps active |c_j| = lam.
            d = n * (self.Ginv @ self.signs)
            a = d @ GA / n  # rate of decrease of c; a_A = s_A
            gamma, event, idx = lam - alpha, 0, -1
            g1, g2 = join_steps(lam, self.c, a, separate=True)
            if self.dropped >= 0:
                # A column that just left sits on the boundary of its old sign;
                # it must not re-enter there through rounding (it left because
                # its weight hit 0), but may still reach the opposite boundary.
                j, sj = self.dropped, self.dropped_sign
                self.excluded[j] = False
                (g1 if sj > 0 else g2)[j] = np.inf
                self.dropped = -1
            g = np.minimum(g1, g2)
            g[self.excluded] = np.inf
            if self.active.size >= n:
                # |A| = n with G_AA invertible: X_A spans R^n, so every c_j is
                # proportional to the penalty along the segment (c_j / lam is
                # constant) and no inactive column can reach the boundary.
                # Only drops remain.  Without this, the columns tied at the
                # boundary (many, on histogram data) each cost a step of
                # rounding-noise length and are then skipped.
                g[:] = np.inf
            with np.errstate(divide="ignore", invalid="ignore"):
                gd = -self.w / d
            while True:
                j = int(np.argmin(g))
                if not g[j] < gamma or not self._dependent(j):
                    break
                # Column j lies in the span of the active columns: its c_j / lam
                # is constant, so it cannot cross; skip it without moving (the
                # step it would end is followed by one in the same direction).
                self.excluded[j] = True
                self.skipped.append(j)
                g[j] = np.inf
            if g[j] < gamma:
                gamma, event, idx = float(g[j]), 1, j
            gd = np.where(gd > 0, gd, np.inf)
            k = int(np.argmin(gd))
            if gd[k] < gamma:
                gamma, event, idx = float(gd[k]), 2, k
            self.hist.append((lam, self.active, self.signs, self.w, self.Ginv, d, gamma))
            self.w = self.w + gamma * d
            self.lam = lam - gamma
            if event == 1:
                self.c = self.c - gamma * a
                beyond = abs(self.c[idx]) > self.lam * (1 + 1e-9)
                if self._join(idx) and beyond:
                    self._reanchor = True
            elif event == 2:
                self._drop(idx)
        return steps

    def at(self, alpha: float) -> tuple[np.ndarray, np.ndarray]:
        """Active positions and weights at penalty ``alpha >= self.lam``."""
        if alpha >= self.lam0 or not self.hist and self.active.size == 0:
            return np.zeros(0, dtype=np.intp), np.zeros(0)
        if alpha <= self.lam:
            return self.active, self.w
        for lam, active, _signs, w, _Ginv, d, _gamma in reversed(self.hist):
            if lam >= alpha:
                return active, w + (lam - alpha) * d
        raise AssertionError("unreachable: alpha above the path start")

    def extend(self, G: np.ndarray, b: np.ndarray) -> None:
        """Add columns (positions ``m_old:``) and resume where the first would join.

        ``G`` and ``b`` are the Gram matrix and ``X^T y`` of the enlarged set,
        whose leading block is the old one.
        """
        m_old, n = self.b.shape[0], self.n
        self.G, self.b = G, b
        self.excluded = np.append(self.excluded, np.zeros(b.shape[0] - m_old, dtype=bool))
        V = np.arange(m_old, b.shape[0])
        bV = b[V] / n
        if not self.hist or np.max(np.abs(bV)) > self.lam0:
            self.restart()
            return
        K = len(self.hist)
        Wd = np.zeros((K, m_old))
        Dd = np.zeros((K, m_old))
        lams = np.empty(K)
        gams = np.empty(K)
        for k, (lam, active, _signs, w, _Ginv, d, gamma) in enumerate(self.hist):
            Wd[k, active] = w
            Dd[k, active] = d
            lams[k], gams[k] = lam, gamma
        GV = G[m_old:, :m_old]
        cV = bV[None, :] - Wd @ GV.T / n  # (K, |V|) correlations at segment starts
        aV = Dd @ GV.T / n  # their rates of decrease
        g = join_steps(lams[:, None], cV, aV)
        g[g > gams[:, None] * (1 + self._TINY)] = np.inf
        rows = np.flatnonzero(np.isfinite(g).any(axis=1))
        if rows.size == 0:
            self.restart()  # no crossing found through rounding: start afresh
            return
        k = int(rows[0])
        j = int(np.argmin(g[k]))
        gamma = max(float(g[k, j]), 0.0)
        lam, active, signs, w, Ginv, d, _ = self.hist[k]
        # Keep the part of segment k above the crossing, drop everything below.
        del self.hist[k:]
        if gamma > 0:
            self.hist.append((lam, active, signs, w, Ginv, d, gamma))
        self.lam = lam - gamma
        self.active, self.signs, self.Ginv = active, signs, Ginv
        self._version += 1
        self.w = w + gamma * d
        self.excluded[:] = False
        self.excluded[active] = True
        self.skipped = []
        self.dropped = -1
        self._refresh()
        self._join(m_old + j)
        self._refresh()


def polish(XA: np.ndarray, y: np.ndarray, signs: np.ndarray, n: int,
           alpha: float) -> np.ndarray | None:
    """Weights of a fixed active set with signs ``signs``: (|A|,) ndarray or None.

    ``XA`` (n, |A|) holds the active columns, ``y`` (n,) the targets.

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
    w: np.ndarray = scipy.linalg.solve_triangular(R, Q.T @ y - n * alpha * z,
                                                  check_finite=False)
    if np.any(np.sign(w) != signs):
        return None
    return w
