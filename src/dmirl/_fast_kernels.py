"""numba kernels behind :mod:`dmirl._fast` (imported only when numba is installed).

Module-level functions so that numba's on-disk cache (``cache=True``) works.
"""

import numba
import numpy as np


@numba.njit(cache=True)
def evaluate(succ, r, gamma, V, color, path):  # pragma: no cover - compiled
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
def _improve(next_state, V, pol, t, only_if_better):  # pragma: no cover - compiled
    """Greedy step on ``V[next]``: the lowest action within ``t`` of the best.

    With ``only_if_better`` a state switches only when its current action is
    more than ``t`` below the best (Howard's step); otherwise every state takes
    the canonical action (the tie pass). Returns whether any action changed.
    """
    A, S = next_state.shape
    changed = False
    for s in range(S):
        qmax = V[next_state[0, s]]
        for a in range(1, A):
            q = V[next_state[a, s]]
            if q > qmax:
                qmax = q
        if only_if_better and qmax - V[next_state[pol[s], s]] <= t:
            continue
        for a in range(A):
            if V[next_state[a, s]] >= qmax - t:
                if pol[s] != a:
                    pol[s] = a
                    changed = True
                break
    return changed


@numba.njit(cache=True)
def solve_column(next_state, r, gamma, tie, V, pol, max_iter):  # pragma: no cover
    """Howard policy iteration for one reward; returns whether it converged.

    At most ``max_iter`` evaluations; then the canonical tie pass and one
    exact evaluation, so ``V`` are always the exact values of ``pol``.
    """
    A, S = next_state.shape
    succ = np.empty(S, dtype=np.int64)
    color = np.empty(S, dtype=np.int8)
    path = np.empty(S, dtype=np.int64)
    t = tie / max(gamma, 1e-300)
    # initial policy: greedy for the immediate reward of the successor
    for s in range(S):
        best = 0
        bv = r[next_state[0, s]]
        for a in range(1, A):
            v = r[next_state[a, s]]
            if v > bv + t:
                best = a
                bv = v
        pol[s] = best
    converged = False
    n_eval = 0
    while True:
        for s in range(S):
            succ[s] = next_state[pol[s], s]
        evaluate(succ, r, gamma, V, color, path)
        n_eval += 1
        if n_eval >= max_iter:
            # the cap: converged only if no state improves
            converged = not _improve(next_state, V, pol.copy(), t, True)
            break
        if not _improve(next_state, V, pol, t, True):
            converged = True
            break
    if _improve(next_state, V, pol, t, False):
        for s in range(S):
            succ[s] = next_state[pol[s], s]
        evaluate(succ, r, gamma, V, color, path)
    return converged


@numba.njit(cache=True)
def solve_batch(next_state, R, gamma, tie, V, pol, max_iter, converged):  # pragma: no cover
    n = R.shape[0]
    for j in range(n):
        converged[j] = solve_column(next_state, R[j], gamma, tie[j], V[j], pol[j], max_iter)


# ---------------------------------------------------------------------------
# stochastic MDPs: the state-major stacked CSR matrix, row s * A + a, so that a
# backup reads memory front to back (the action-major stack, row a * S + s,
# made every state's A rows four distant streams: ~40x slower at 135,000 states)


@numba.njit(cache=True)
def backup(indptr, indices, data, S, A, V, r, gamma, pol, t, howard):  # pragma: no cover
    """One pass over every action's row: the greedy step and the Bellman residual.

    ``Q[a, s] = sum_k data[k] V[indices[k]]`` (expected next value) over row
    ``s * A + a``. With ``howard`` a state switches only when its action is
    more than ``t`` below the best (then to the lowest action within ``t``);
    otherwise every state takes the lowest action within ``t`` (the canonical
    tie pass). Returns ``(changed, max_s |r + gamma max_a Q - V|, greedy gap)``.
    """
    q = np.empty(A)
    changed = False
    res = 0.0
    gap = 0.0
    for s in range(S):
        qmax = -np.inf
        for a in range(A):
            row = s * A + a
            acc = 0.0
            for k in range(indptr[row], indptr[row + 1]):
                acc += data[k] * V[indices[k]]
            q[a] = acc
            if acc > qmax:
                qmax = acc
        d = abs(r[s] + gamma * qmax - V[s])
        if d > res:
            res = d
        if not howard or qmax - q[pol[s]] > t:
            for a in range(A):
                if q[a] >= qmax - t:
                    if pol[s] != a:
                        pol[s] = a
                        changed = True
                    break
        g = gamma * (qmax - q[pol[s]])
        if g > gap:
            gap = g
    return changed, res, gap


@numba.njit(cache=True)
def policy_rows(indptr, indices, data, S, A, pol, pip, pix, pd):  # pragma: no cover
    """Copy row ``s * A + pol[s]`` of the state-major stack into a compact CSR ``P_pi``."""
    n = 0
    pip[0] = 0
    for s in range(S):
        row = s * A + pol[s]
        for k in range(indptr[row], indptr[row + 1]):
            pix[n] = indices[k]
            pd[n] = data[k]
            n += 1
        pip[s + 1] = n


@numba.njit(cache=True)
def _apply(pip, pix, pd, S, gamma, x, out):  # pragma: no cover
    """``out = (I - gamma P_pi) x`` for a compact CSR ``P_pi``."""
    for s in range(S):
        acc = 0.0
        for k in range(pip[s], pip[s + 1]):
            acc += pd[k] * x[pix[k]]
        out[s] = x[s] - gamma * acc


@numba.njit(cache=True)
def _inf_norm(x):  # pragma: no cover
    """max |x|, or inf as soon as an entry is not finite (a breakdown's NaN)."""
    m = 0.0
    for i in range(x.shape[0]):
        v = abs(x[i])
        if v > m:
            m = v
        elif v != v:
            return np.inf
    return m


@numba.njit(cache=True)
def evaluate_stochastic(pip, pix, pd, S, gamma, b, x, tol, max_matvecs):  # pragma: no cover
    """Solve ``(I - gamma P_pi) x = b`` in place by BiCGSTAB, warm-started from ``x``.

    Stops when the *true* residual ``||b - (I - gamma P_pi) x||_inf <= tol``
    (the recursive one is only a trigger: on a false alarm the method restarts
    from the current x, which also cures stagnation). Returns
    ``(converged, matvecs, true residual)``.
    """
    r = np.empty(S)
    rhat = np.empty(S)
    p = np.zeros(S)
    v = np.zeros(S)
    sv = np.empty(S)
    tv = np.empty(S)
    _apply(pip, pix, pd, S, gamma, x, tv)
    for i in range(S):
        r[i] = b[i] - tv[i]
    nmv = 1
    res = _inf_norm(r)
    if res <= tol:
        return True, nmv, res
    restart = True
    rho = alpha = omega = 1.0
    while nmv < max_matvecs:
        if restart:
            for i in range(S):
                rhat[i] = r[i]
                p[i] = 0.0
                v[i] = 0.0
            rho = alpha = omega = 1.0
            restart = False
        rho1 = 0.0
        for i in range(S):
            rho1 += rhat[i] * r[i]
        if rho1 == 0.0 or omega == 0.0:
            restart = True
            continue
        beta = (rho1 / rho) * (alpha / omega)
        for i in range(S):
            p[i] = r[i] + beta * (p[i] - omega * v[i])
        _apply(pip, pix, pd, S, gamma, p, v)
        nmv += 1
        den = 0.0
        for i in range(S):
            den += rhat[i] * v[i]
        if den == 0.0:
            restart = True
            continue
        alpha = rho1 / den
        for i in range(S):
            sv[i] = r[i] - alpha * v[i]
        _apply(pip, pix, pd, S, gamma, sv, tv)
        nmv += 1
        tt = 0.0
        ts = 0.0
        for i in range(S):
            tt += tv[i] * tv[i]
            ts += tv[i] * sv[i]
        omega = ts / tt if tt > 0.0 else 0.0
        for i in range(S):
            x[i] += alpha * p[i] + omega * sv[i]
            r[i] = sv[i] - omega * tv[i]
        rho = rho1
        rn = _inf_norm(r)
        if rn == np.inf:
            break  # a breakdown produced NaN or inf: the caller falls back to LU
        if rn <= tol:
            _apply(pip, pix, pd, S, gamma, x, tv)
            nmv += 1
            for i in range(S):
                r[i] = b[i] - tv[i]
            res = _inf_norm(r)
            if res <= tol:
                return True, nmv, res
            restart = True
    _apply(pip, pix, pd, S, gamma, x, tv)
    for i in range(S):
        r[i] = b[i] - tv[i]
    return False, nmv, _inf_norm(r)


@numba.njit(cache=True)
def solve_stochastic_column(indptr, indices, data, S, A, r, gamma, tie, eval_tol, V, pol,
                            max_iter, max_matvecs, pip, pix, pd):  # pragma: no cover
    """Inexact Howard policy iteration for one reward of a stochastic MDP.

    Evaluations are BiCGSTAB solves warm-started from the previous values, to a
    tolerance that follows the Bellman residual (a tenth of it) while the
    policy still changes and is ``eval_tol`` (the exactness certificate) at the
    end. Then the canonical tie pass and, if it changed anything, one more
    certified evaluation. Returns ``status`` (0 converged, 1 iteration cap, 2
    an evaluation did not reach its tolerance), the final residual and gap.
    """
    t = tie / max(gamma, 1e-300)
    for s in range(S):
        V[s] = r[s]
        pol[s] = 0
    changed, res, gap = backup(indptr, indices, data, S, A, V, r, gamma, pol, t, False)
    status = 1
    tol = max(eval_tol, 0.1 * res)
    for _ in range(max_iter):
        policy_rows(indptr, indices, data, S, A, pol, pip, pix, pd)
        ok, nmv, eres = evaluate_stochastic(pip, pix, pd, S, gamma, r, V, tol, max_matvecs)
        if not ok and tol <= eval_tol:
            return 2, eres, gap
        changed, res, gap = backup(indptr, indices, data, S, A, V, r, gamma, pol, t, True)
        if not changed:
            if tol <= eval_tol:
                status = 0
                break
            tol = eval_tol
        else:
            tol = max(eval_tol, 0.1 * res)
    if status != 0:
        # the cap: make the values exact for the current policy before the tie pass
        policy_rows(indptr, indices, data, S, A, pol, pip, pix, pd)
        ok, nmv, eres = evaluate_stochastic(pip, pix, pd, S, gamma, r, V, eval_tol,
                                            max_matvecs)
        if not ok:
            return 2, eres, gap
    changed, res, gap = backup(indptr, indices, data, S, A, V, r, gamma, pol, t, False)
    eres = 0.0
    if changed:
        policy_rows(indptr, indices, data, S, A, pol, pip, pix, pd)
        ok, nmv, eres = evaluate_stochastic(pip, pix, pd, S, gamma, r, V, eval_tol,
                                            max_matvecs)
        if not ok:
            return 2, eres, gap
    return status, eres, gap


@numba.njit(cache=True)
def solve_stochastic_batch(indptr, indices, data, S, A, R, gamma, tie, eval_tol, V, pol,
                           max_iter, max_matvecs, status, residual, gap):  # pragma: no cover
    max_row = 0
    for row in range(S * A):
        max_row = max(max_row, indptr[row + 1] - indptr[row])
    pip = np.empty(S + 1, dtype=np.int64)
    pix = np.empty(S * max_row, dtype=indices.dtype)
    pd = np.empty(S * max_row)
    for j in range(R.shape[0]):
        st, res, g = solve_stochastic_column(indptr, indices, data, S, A, R[j], gamma, tie[j],
                                             eval_tol[j], V[j], pol[j], max_iter,
                                             max_matvecs, pip, pix, pd)
        status[j] = st
        residual[j] = res
        gap[j] = g
