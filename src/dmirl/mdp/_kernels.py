"""numba kernels behind :mod:`dmirl.mdp._compiled` (imported only when numba is installed).

Module-level functions so that numba's on-disk cache (``cache=True``) works.
"""

from __future__ import annotations

import numba
import numpy as np

# The annotations are for mypy: numba types the arguments itself when it compiles
# (arrays of the dtypes the callers in dmirl.mdp._compiled pass).
Arr = np.ndarray


@numba.njit(cache=True)
def evaluate(succ: Arr, r: Arr, gamma: float, V: Arr, color: Arr, path: Arr) -> None:  # pragma: no cover - compiled
    """Exact values of the chain ``s -> succ[s]`` with reward r: V (S,), in place."""
    S = succ.shape[0]
    for s in range(S):
        color[s] = 0
    for s0 in range(S):
        if color[s0] != 0:
            continue
        # walk until a state that is done (2) or on this walk (1)
        n = 0
        s = s0
        while color[s] == 0:
            color[s] = 1
            path[n] = s
            n += 1
            s = succ[s]
        end = n
        if color[s] == 1:
            # a cycle: path[k:n] with path[k] == s
            k = 0
            while path[k] != s:
                k += 1
            acc = 0.0
            g = 1.0
            for i in range(k, n):
                acc += g * r[path[i]]
                g *= gamma
            V[path[k]] = acc / (1.0 - g)
            color[path[k]] = 2
            for i in range(n - 1, k, -1):
                p = path[i]
                V[p] = r[p] + gamma * V[succ[p]]
                color[p] = 2
            end = k
        for i in range(end - 1, -1, -1):
            p = path[i]
            V[p] = r[p] + gamma * V[succ[p]]
            color[p] = 2

@numba.njit(cache=True)
def _improve(succ_of: Arr, V: Arr, pol: Arr, succ: Arr, t: float,
             only_if_better: bool) -> bool:  # pragma: no cover
    """Greedy step on ``V[next]``: the lowest action within ``t`` of the best.

    ``succ_of (S, A)`` is the successor table state by state. With
    ``only_if_better`` a state switches only when its current action is more
    than ``t`` below the best (Howard's step); otherwise every state takes the
    canonical action (the tie pass). ``succ`` follows ``pol``. Returns whether
    any action changed.
    """
    S, A = succ_of.shape
    changed = False
    if A == 4:  # the grids: unrolled, the choice among ties made without branches
        for s in range(S):
            q0 = V[succ_of[s, 0]]
            q1 = V[succ_of[s, 1]]
            q2 = V[succ_of[s, 2]]
            q3 = V[succ_of[s, 3]]
            qmax = max(max(q0, q1), max(q2, q3))
            p = pol[s]
            qp = q0 if p == 0 else (q1 if p == 1 else (q2 if p == 2 else q3))
            if only_if_better and qmax - qp <= t:
                continue
            th = qmax - t
            a = 3
            a = 2 if q2 >= th else a
            a = 1 if q1 >= th else a
            a = 0 if q0 >= th else a
            if a != p:
                pol[s] = a
                succ[s] = succ_of[s, a]
                changed = True
        return changed
    for s in range(S):
        qmax = V[succ_of[s, 0]]
        for a in range(1, A):
            qmax = max(qmax, V[succ_of[s, a]])
        if only_if_better and qmax - V[succ[s]] <= t:
            continue
        for a in range(A):
            if V[succ_of[s, a]] >= qmax - t:
                if pol[s] != a:
                    pol[s] = a
                    succ[s] = succ_of[s, a]
                    changed = True
                break
    return changed


@numba.njit(cache=True)
def solve_column(succ_of: Arr, r: Arr, gamma: float, tie: float, V: Arr, pol: Arr,
                 max_iter: int) -> bool:  # pragma: no cover
    """Howard policy iteration for one reward; returns whether it converged.

    ``succ_of (S, A)`` is the successor table state by state. At most
    ``max_iter`` evaluations; then the canonical tie pass and one exact
    evaluation, so ``V`` are always the exact values of ``pol``.
    """
    S, A = succ_of.shape
    succ = np.empty(S, dtype=succ_of.dtype)
    color = np.empty(S, dtype=np.int8)
    path = np.empty(S, dtype=succ_of.dtype)
    t = tie / max(gamma, 1e-300)
    # initial policy: greedy for the immediate reward of the successor
    for s in range(S):
        best = 0
        bv = r[succ_of[s, 0]]
        for a in range(1, A):
            v = r[succ_of[s, a]]
            if v > bv + t:
                best = a
                bv = v
        pol[s] = best
        succ[s] = succ_of[s, best]
    converged = False
    n_eval = 0
    while True:
        evaluate(succ, r, gamma, V, color, path)
        n_eval += 1
        if n_eval >= max_iter:
            # the cap: converged only if no state improves
            converged = not _improve(succ_of, V, pol.copy(), succ.copy(), t, True)
            break
        if not _improve(succ_of, V, pol, succ, t, True):
            converged = True
            break
    if _improve(succ_of, V, pol, succ, t, False):
        evaluate(succ, r, gamma, V, color, path)
    return converged


@numba.njit(cache=True)
def solve_batch(succ_of: Arr, R: Arr, gamma: float, max_iter: int) -> tuple[Arr, Arr, Arr]:  # pragma: no cover
    """:func:`solve_column` for each row of ``R (n, S)``: ``(V, pol (n, S), converged (n,))``.

    Each reward's tie tolerance is ``1e-12 max|r| / (1 - gamma)`` (1e-12 if r is 0).
    """
    n, S = R.shape
    V = np.empty((n, S))
    pol = np.empty((n, S), dtype=np.int64)
    converged = np.zeros(n, dtype=np.bool_)
    for j in range(n):
        m = 0.0
        for s in range(S):
            m = max(m, abs(R[j, s]))
        scale = m / (1.0 - gamma) if m > 0 else 1.0
        converged[j] = solve_column(succ_of, R[j], gamma, 1e-12 * scale, V[j], pol[j],
                                    max_iter)
    return V, pol, converged


# ---------------------------------------------------------------------------
# stochastic MDPs: a padded row layout (ELL) of the state-major stacked matrix.
#
# Row ``s * A + a`` holds Pr(. | s, a): ``ix[row, :K]`` the successors and
# ``d[row, :K]`` their probabilities (padding: the row's own state with
# probability 0), and entries beyond the width K, if any row has more, in a
# CSR "overflow" (``oip`` (rows + 1,), ``oix``, ``od``). A state's A rows are
# adjacent, so a backup reads memory front to back, and the fixed-width inner
# loop has no data-dependent branch (docs/performance.md, "How it works"). The
# row loops are written out in each kernel: numba does not make a shared
# row-product helper as fast, even inlined.


@numba.njit(cache=True)
def fill_ell(indptr: Arr, indices: Arr, data: Arr, a: int, A: int, ix: Arr, d: Arr, oip: Arr,
             oix: Arr, od: Arr) -> None:  # pragma: no cover
    """Rows ``s * A + a`` of an ELL layout from row s of one CSR matrix (S, S)."""
    S = indptr.shape[0] - 1
    K = ix.shape[1]
    for s in range(S):
        row = s * A + a
        lo = indptr[s]
        n = indptr[s + 1] - lo
        for k in range(min(n, K)):
            ix[row, k] = indices[lo + k]
            d[row, k] = data[lo + k]
        for k in range(n, K):
            ix[row, k] = s
            d[row, k] = 0.0
        for k in range(K, n):
            oix[oip[row] + k - K] = indices[lo + k]
            od[oip[row] + k - K] = data[lo + k]


@numba.njit(cache=True)
def policy_rows(ix: Arr, d: Arr, oip: Arr, oix: Arr, od: Arr, S: int, A: int, pol: Arr,
                pix: Arr, pd: Arr, poip: Arr, poix: Arr, pod: Arr) -> None:  # pragma: no cover
    """Copy row ``s * A + pol[s]`` of the stack into the compact ``P_pi`` (S, K) + overflow."""
    K = ix.shape[1]
    n = 0
    poip[0] = 0
    for s in range(S):
        row = s * A + pol[s]
        for k in range(K):
            pix[s, k] = ix[row, k]
            pd[s, k] = d[row, k]
        for k in range(oip[row], oip[row + 1]):
            poix[n] = oix[k]
            pod[n] = od[k]
            n += 1
        poip[s + 1] = n


@numba.njit(cache=True)
def _apply(pix: Arr, pd: Arr, poip: Arr, poix: Arr, pod: Arr, S: int, gamma: float, x: Arr,
           out: Arr) -> None:  # pragma: no cover
    """``out = (I - gamma P) x`` for a square ELL matrix (S, K) + overflow."""
    K = pix.shape[1]
    has_over = poix.shape[0] > 0
    for s in range(S):
        acc = 0.0
        for k in range(K):
            acc += pd[s, k] * x[pix[s, k]]
        if has_over:
            for k in range(poip[s], poip[s + 1]):
                acc += pod[k] * x[poix[k]]
        out[s] = x[s] - gamma * acc


# Reductions inside BiCGSTAB may be reassociated (vectorised): they only steer
# the iteration, whose result is certified on the true residual, computed in
# order by _norm. They are not fused into the product's pass, which would make
# a serial chain per accumulator.
_REASSOC = {"reassoc", "contract", "nsz", "arcp"}


@numba.njit(cache=True, fastmath=_REASSOC)
def _dot(a: Arr, b: Arr) -> float:  # pragma: no cover
    acc = 0.0
    for i in range(a.shape[0]):
        acc += a[i] * b[i]
    return acc


@numba.njit(cache=True, fastmath={"reassoc", "nnan", "ninf", "nsz"})
def _fast_norm(a: Arr, one_norm: bool) -> float:  # pragma: no cover
    """max |a| (or sum |a|) for the convergence trigger (NaN: caught by the caller's dot)."""
    m = 0.0
    if one_norm:
        for i in range(a.shape[0]):
            m += abs(a[i])
    else:
        for i in range(a.shape[0]):
            m = max(m, abs(a[i]))
    return m


@numba.njit(cache=True)
def _norm(x: Arr, one_norm: bool) -> float:  # pragma: no cover
    """max |x| (or sum |x|, in order), or inf if an entry is not finite (a breakdown)."""
    m = 0.0
    for i in range(x.shape[0]):
        v = abs(x[i])
        if v != v:
            return np.inf
        if one_norm:
            m += v
        elif v > m:
            m = v
    return m


@numba.njit(cache=True)
def transpose(pix: Arr, pd: Arr, poip: Arr, poix: Arr, pod: Arr,
              S: int) -> tuple[Arr, Arr, Arr, Arr, Arr]:  # pragma: no cover
    """The transpose of a square ELL matrix, as ELL + overflow (zeros dropped).

    A counting sort by column: row j of the result lists the rows s with
    ``P[s, j] != 0`` in increasing s. Width: the largest in-degree, unless that
    is more than twice the mean (then twice the mean, the rest in the overflow).
    A scattered product with the original would be slower than this gathered
    one (each store waits for the previous one to the same neighbour).
    """
    K = pix.shape[1]
    deg = np.zeros(S, dtype=np.int64)
    for s in range(S):
        # row s's entries: the padded part, then its overflow (not a hot path)
        for k in range(K + poip[s + 1] - poip[s]):
            j = pix[s, k] if k < K else poix[poip[s] + k - K]
            v = pd[s, k] if k < K else pod[poip[s] + k - K]
            if v != 0.0:
                deg[j] += 1
    nnz = 0
    kmax = 0
    for j in range(S):
        nnz += deg[j]
        kmax = max(kmax, deg[j])
    KT = max(1, min(kmax, (2 * nnz) // max(S, 1)))
    n_over = 0
    for j in range(S):
        n_over += max(0, deg[j] - KT)
    tix = np.empty((S, KT), dtype=pix.dtype)
    td = np.zeros((S, KT))
    for j in range(S):
        for k in range(KT):
            tix[j, k] = j
    toip = np.zeros(S + 1, dtype=np.int64)
    for j in range(S):
        toip[j + 1] = toip[j] + max(0, deg[j] - KT)
    toix = np.empty(n_over, dtype=pix.dtype)
    tod = np.empty(n_over)
    fill = np.zeros(S, dtype=np.int64)
    for s in range(S):
        for k in range(K + poip[s + 1] - poip[s]):
            j = pix[s, k] if k < K else poix[poip[s] + k - K]
            v = pd[s, k] if k < K else pod[poip[s] + k - K]
            if v != 0.0:
                f = fill[j]
                if f < KT:
                    tix[j, f] = s
                    td[j, f] = v
                else:
                    toix[toip[j] + f - KT] = s
                    tod[toip[j] + f - KT] = v
                fill[j] = f + 1
    return tix, td, toip, toix, tod


@numba.njit(cache=True)
def _residual(pix: Arr, pd: Arr, poip: Arr, poix: Arr, pod: Arr, S: int, gamma: float, b: Arr,
              x: Arr, r: Arr, pv: Arr, one_norm: bool) -> float:  # pragma: no cover
    """``r = b - (I - gamma P) x`` and ``pv = P x``; returns ``||r||_inf`` or ``||r||_1``
    (inf if not finite)."""
    K = pix.shape[1]
    has_over = poix.shape[0] > 0
    for s in range(S):
        acc = 0.0
        for k in range(K):
            acc += pd[s, k] * x[pix[s, k]]
        if has_over:
            for k in range(poip[s], poip[s + 1]):
                acc += pod[k] * x[poix[k]]
        pv[s] = acc
        r[s] = b[s] - (x[s] - gamma * acc)
    return _norm(r, one_norm)


@numba.njit(cache=True)
def evaluate_stochastic(pix: Arr, pd: Arr, poip: Arr, poix: Arr, pod: Arr, S: int,
                        gamma: float, b: Arr, x: Arr, tol: float, max_matvecs: int,
                        one_norm: bool, pv: Arr) -> tuple[bool, int, float]:  # pragma: no cover
    """Solve ``(I - gamma P) x = b`` in place by BiCGSTAB, warm-started from ``x``.

    Stops when the *true* residual ``||b - (I - gamma P) x|| <= tol``, in the
    inf-norm, or the 1-norm with ``one_norm`` (occupancies), (the
    recursive one is only a trigger: on a false alarm, or a breakdown, the
    method restarts from the current x, which also cures stagnation).
    When it converged, ``pv (S,)`` holds ``P x`` for the returned x (from the
    last true residual). Returns ``(converged, matvecs, true residual)``.
    """
    r = np.empty(S)
    rhat = np.empty(S)
    p = np.zeros(S)
    v = np.zeros(S)
    sv = np.empty(S)
    tv = np.empty(S)
    res = _residual(pix, pd, poip, poix, pod, S, gamma, b, x, r, pv, one_norm)
    nmv = 1
    restart = True
    rho = alpha = omega = 1.0
    rho1 = 0.0
    while res > tol and res < np.inf and nmv < max_matvecs:
        if restart:
            for i in range(S):
                rhat[i] = r[i]
                p[i] = 0.0
                v[i] = 0.0
            rho = alpha = omega = 1.0
            rho1 = _dot(r, r)
            restart = False
        beta = (rho1 / rho) * (alpha / omega)
        for i in range(S):
            p[i] = r[i] + beta * (p[i] - omega * v[i])
        _apply(pix, pd, poip, poix, pod, S, gamma, p, v)
        nmv += 1
        den = _dot(rhat, v)
        if den == 0.0 or den != den:
            restart = True  # breakdown: restart from the current x, exact residual
            res = _residual(pix, pd, poip, poix, pod, S, gamma, b, x, r, pv, one_norm)
            nmv += 1
            continue
        alpha = rho1 / den
        for i in range(S):
            sv[i] = r[i] - alpha * v[i]
        _apply(pix, pd, poip, poix, pod, S, gamma, sv, tv)
        nmv += 1
        tt = _dot(tv, tv)
        omega = _dot(tv, sv) / tt if tt > 0.0 else 0.0
        for i in range(S):
            x[i] += alpha * p[i] + omega * sv[i]
            r[i] = sv[i] - omega * tv[i]
        rho = rho1
        rho1 = _dot(rhat, r)
        if rho1 != rho1 or omega == 0.0 or rho1 == 0.0 or _fast_norm(r, one_norm) <= tol:
            # converged by the recursive residual, or a breakdown (NaN, a zero
            # omega or rho): the true residual decides, and the method restarts
            res = _residual(pix, pd, poip, poix, pod, S, gamma, b, x, r, pv, one_norm)
            nmv += 1
            restart = True
    return res <= tol, nmv, res


@numba.njit(cache=True)
def gs_split(pix: Arr, pd: Arr, S: int, gamma: float) -> tuple[Arr, Arr, Arr, Arr, Arr]:  # pragma: no cover
    """The Gauss-Seidel split of ``I - gamma P`` (P square ELL, no overflow), row-scaled.

    ``D = diag(I - gamma P)``; ``L', U'`` are the strictly lower and upper parts
    of ``D^{-1} (I - gamma P)``, as ELL ``(S, KL)``, ``(S, KU)`` (padding: value
    0 at column 0, or S - 1 for U'). Returns ``(Lix, Ld, Uix, Ud, dg)``.
    """
    K = pix.shape[1]
    nl = 1
    nu = 1
    for s in range(S):
        cl = 0
        cu = 0
        for k in range(K):
            if pd[s, k] != 0.0:
                if pix[s, k] < s:
                    cl += 1
                elif pix[s, k] > s:
                    cu += 1
        nl = max(nl, cl)
        nu = max(nu, cu)
    Lix = np.zeros((S, nl), dtype=pix.dtype)
    Ld = np.zeros((S, nl))
    Uix = np.full((S, nu), S - 1, dtype=pix.dtype)
    Ud = np.zeros((S, nu))
    dg = np.ones(S)
    for s in range(S):
        for k in range(K):
            if pix[s, k] == s:
                dg[s] -= gamma * pd[s, k]
    for s in range(S):
        cl = 0
        cu = 0
        inv = 1.0 / dg[s]  # >= 1 - gamma > 0
        for k in range(K):
            v = pd[s, k]
            if v != 0.0:
                j = pix[s, k]
                if j < s:
                    Lix[s, cl] = j
                    Ld[s, cl] = -gamma * v * inv
                    cl += 1
                elif j > s:
                    Uix[s, cu] = j
                    Ud[s, cu] = -gamma * v * inv
                    cu += 1
    return Lix, Ld, Uix, Ud, dg


@numba.njit(cache=True)
def _eisenstat_apply(Lix: Arr, Ld: Arr, Uix: Arr, Ud: Arr, S: int, v: Arr, out: Arr, w: Arr,
                     z: Arr) -> None:  # pragma: no cover
    """``out = (I + L')^{-1} D^{-1} (I - gamma P) (I + U')^{-1} v`` by Eisenstat's trick.

    With ``D^{-1} (I - gamma P) = (I + L') + (I + U') - I``: ``w = (I + U')^{-1} v``,
    then ``out = w + (I + L')^{-1} (v - w)``: two triangular sweeps, about the
    memory of one product.
    """
    KU = Uix.shape[1]
    KL = Lix.shape[1]
    for s in range(S - 1, -1, -1):
        acc = v[s]
        for k in range(KU):
            acc -= Ud[s, k] * w[Uix[s, k]]
        w[s] = acc
    for s in range(S):
        acc = v[s] - w[s]
        for k in range(KL):
            acc -= Ld[s, k] * z[Lix[s, k]]
        z[s] = acc
        out[s] = acc + w[s]


@numba.njit(cache=True)
def _unsplit(Uix: Arr, Ud: Arr, S: int, y: Arr, x: Arr) -> None:  # pragma: no cover
    """``x = (I + U')^{-1} y``: the preconditioned unknowns back to the values."""
    KU = Uix.shape[1]
    for s in range(S - 1, -1, -1):
        acc = y[s]
        for k in range(KU):
            acc -= Ud[s, k] * x[Uix[s, k]]
        x[s] = acc


@numba.njit(cache=True)
def evaluate_eisenstat(pix: Arr, pd: Arr, poip: Arr, poix: Arr, pod: Arr, Lix: Arr, Ld: Arr,
                       Uix: Arr, Ud: Arr, dg: Arr, S: int, gamma: float, b: Arr, x: Arr,
                       tol: float, max_matvecs: int,
                       one_norm: bool) -> tuple[bool, int, float]:  # pragma: no cover
    """Solve ``(I - gamma P) x = b`` in place by BiCGSTAB with symmetric Gauss-Seidel.

    Split preconditioning (Eisenstat's trick): BiCGSTAB runs on ``y = (I + U')
    x`` for ``(I + L')^{-1} D^{-1} A (I + U')^{-1} y = (I + L')^{-1} D^{-1} b``,
    whose residual ``rh`` maps back as ``r = D (I + L') rh``, so ``||r|| <=
    (1 + gamma) ||rh||`` in the inf- and the 1-norm alike. ``||rh|| <= tol``
    triggers the first check (x is recovered and the *true* residual ``||b -
    (I - gamma P) x||`` must be <= tol); after a false alarm, the bound's
    ``tol / (1 + gamma)`` does, and the iteration goes on without a restart.
    Fewer iterations than the plain method for about twice the cost each (the
    triangular sweeps are chains; docs/performance.md). The iteration is :func:`evaluate_stochastic`'s on another
    operator and unknown, written out apart: a shared body would have to pick
    the operator through a flag in the innermost step. A preconditioned
    product counts as two against ``max_matvecs``. Returns
    ``(converged, matvecs, true residual)``; x holds the last iterate.
    """
    KL = Lix.shape[1]
    KU = Uix.shape[1]
    w = np.zeros(S)
    z = np.zeros(S)
    bhat = np.zeros(S)
    for s in range(S):  # bhat = (I + L')^{-1} D^{-1} b
        acc = b[s] / dg[s]
        for k in range(KL):
            acc -= Ld[s, k] * bhat[Lix[s, k]]
        bhat[s] = acc
    y = np.empty(S)
    for s in range(S):  # y = (I + U') x
        acc = x[s]
        for k in range(KU):
            acc += Ud[s, k] * x[Uix[s, k]]
        y[s] = acc
    r = np.empty(S)
    rhat = np.empty(S)
    p = np.zeros(S)
    v = np.zeros(S)
    sv = np.empty(S)
    tv = np.empty(S)
    tr = np.empty(S)
    res = _residual(pix, pd, poip, poix, pod, S, gamma, b, x, tr, tv, one_norm)
    fresh = True  # x = (I + U')^{-1} y and res is its true residual
    nmv = 1
    restart = True
    rho = alpha = omega = 1.0
    rho1 = 0.0
    bound = 1.0 + gamma
    bound_check = 1.0  # first try the check at ||rh|| <= tol, usually enough
    while res > tol and res < np.inf and nmv < max_matvecs:
        if restart:
            _eisenstat_apply(Lix, Ld, Uix, Ud, S, y, tv, w, z)
            nmv += 2
            for i in range(S):
                r[i] = bhat[i] - tv[i]
                rhat[i] = r[i]
                p[i] = 0.0
                v[i] = 0.0
            rho = alpha = omega = 1.0
            rho1 = _dot(r, r)
            restart = False
        beta = (rho1 / rho) * (alpha / omega)
        for i in range(S):
            p[i] = r[i] + beta * (p[i] - omega * v[i])
        _eisenstat_apply(Lix, Ld, Uix, Ud, S, p, v, w, z)
        nmv += 2
        den = _dot(rhat, v)
        converged_hint = False
        broken = False
        if den == 0.0 or den != den:
            converged_hint = True  # breakdown: check and restart
            broken = True
        else:
            alpha = rho1 / den
            for i in range(S):
                sv[i] = r[i] - alpha * v[i]
            _eisenstat_apply(Lix, Ld, Uix, Ud, S, sv, tv, w, z)
            nmv += 2
            tt = _dot(tv, tv)
            omega = _dot(tv, sv) / tt if tt > 0.0 else 0.0
            for i in range(S):
                y[i] += alpha * p[i] + omega * sv[i]
                r[i] = sv[i] - omega * tv[i]
            rho = rho1
            rho1 = _dot(rhat, r)
            broken = rho1 != rho1 or omega == 0.0 or rho1 == 0.0
            converged_hint = broken or _fast_norm(r, one_norm) <= tol / bound_check
        fresh = False  # y moved: x and res are stale
        if converged_hint:
            _unsplit(Uix, Ud, S, y, x)
            res = _residual(pix, pd, poip, poix, pod, S, gamma, b, x, tr, tv, one_norm)
            nmv += 1
            fresh = True
            if broken:
                restart = True
            else:
                # a false alarm: the bound below was not yet enough; keep the
                # Krylov space and ask for the full bound from now on
                bound_check = bound
    if not fresh:  # stopped by the budget between two checks
        _unsplit(Uix, Ud, S, y, x)
        res = _residual(pix, pd, poip, poix, pod, S, gamma, b, x, tr, tv, one_norm)
    return res <= tol, nmv, res


@numba.njit(cache=True, nogil=True)
def evaluate_batch(pix: Arr, pd: Arr, poip: Arr, poix: Arr, pod: Arr, S: int, gamma: float,
                   B: Arr, X: Arr, tol: Arr, max_matvecs: int, one_norm: bool,
                   ok: Arr) -> None:  # pragma: no cover
    """Columns of ``(I - gamma P) X = B`` (``B, X (n, S)``, X the warm start), in place.

    Gauss-Seidel-preconditioned (:func:`evaluate_eisenstat`) when P has no
    overflow, the plain method otherwise; a column the preconditioned method
    does not certify goes on with the plain one from where it stopped.
    """
    pre = poix.shape[0] == 0
    pv = np.empty(S)
    if pre:
        Lix, Ld, Uix, Ud, dg = gs_split(pix, pd, S, gamma)
    for j in range(B.shape[0]):
        done = False
        if pre:  # a quarter of the budget, then the plain method has its own
            done = evaluate_eisenstat(pix, pd, poip, poix, pod, Lix, Ld, Uix, Ud, dg, S,
                                      gamma, B[j], X[j], tol[j], max_matvecs // 4,
                                      one_norm)[0]
        if not done:
            done = evaluate_stochastic(pix, pd, poip, poix, pod, S, gamma, B[j], X[j], tol[j],
                                       max_matvecs, one_norm, pv)[0]
        ok[j] = done
