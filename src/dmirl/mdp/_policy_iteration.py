"""numba kernels of the stochastic policy iteration behind :func:`dmirl.solve`.

Imported only by :mod:`dmirl.mdp._compiled`, and only when numba is installed;
module-level functions so that numba's on-disk cache (``cache=True``) works. The
layouts (the padded stack and the compact ``P_pi``) and BiCGSTAB are those of
:mod:`dmirl.mdp._kernels`.
"""

from __future__ import annotations

import numba
import numpy as np

from ._kernels import Arr, evaluate_stochastic, policy_rows


@numba.njit(cache=True)
def backup(ix: Arr, d: Arr, oip: Arr, oix: Arr, od: Arr, S: int, A: int, V: Arr, r: Arr,
           gamma: float, pol: Arr, t: float, howard: bool, pix: Arr, pd: Arr, sync: int,
           margin: Arr, stamp: Arr, drift: float, pv: Arr, w: Arr
           ) -> tuple[bool, bool, float, float, float, float, float, int]:  # pragma: no cover
    """One pass over every action's row: the greedy step and the Bellman residual.

    ``Q[a, s]`` (the expected next value) is row ``s * A + a`` times ``V``. With
    ``howard`` a state switches only when its action is more than ``t`` below
    the best (then to the lowest action within ``t``); otherwise every state
    takes the lowest action within ``t`` (the canonical tie pass). ``sync``
    keeps the compact ``P_pi`` rows ``pix, pd (S, K)`` in step with ``pol``
    while the rows are in cache: 0 leaves them alone (a stack with overflow:
    the caller rebuilds them), 1 copies the rows of states that switch, 2
    copies every state's row.

    Rows are read only where the greedy choice is already known. ``margin[s]``
    is the lead of the best action's Q over the runner-up, found when state
    s last had every row read (``-inf``: never), and ``stamp[s]`` the value
    of ``drift`` then. ``drift`` adds up ``span(V_new - V_old)`` over the
    value changes of the solve: between two value vectors every action's Q
    moves by an amount within ``[min, max]`` of the change, so a lead shrinks
    by at most its span. A state whose lead, less the drift since its stamp,
    is still above ``2 t`` keeps its action, the best by more than the tie
    tolerance, and its Q is ``pv[s] = (P_pi V)[s]``, left by the evaluation
    (the same sum, in the same order, as its row): the pass decides exactly
    as a full one would. The other states read every row and renew their
    margin and stamp.

    On return ``pv = P_pi V`` and ``w = R - (I - gamma P_pi) V`` for the new
    policy (its residual, the first step of its evaluation). Returns
    ``(changed, improved, max_s |r + gamma max_a Q - V|, greedy gap, min w,
    max w, max |w|, states read in full)``: ``changed`` whether any action
    changed, ``improved`` whether any state's action was more than ``t``
    below its best (with ``howard`` the two coincide).
    """
    K = ix.shape[1]
    has_over = oix.shape[0] > 0
    q = np.empty(A)
    changed = False
    improved = False
    res = 0.0
    gap = 0.0
    wmin = np.inf
    wmax = -np.inf
    wabs = 0.0
    n_full = 0
    for s in range(S):
        if margin[s] - (drift - stamp[s]) > 2.0 * t:
            acc = pv[s]
            dd = r[s] - (V[s] - gamma * acc)
            if abs(dd) > res:  # here max_a Q is the policy's Q
                res = abs(dd)
        else:
            n_full += 1
            qmax = -np.inf
            best = 0
            for a in range(A):
                row = s * A + a
                acc = 0.0
                for k in range(K):
                    acc += d[row, k] * V[ix[row, k]]
                if has_over:
                    for k in range(oip[row], oip[row + 1]):
                        acc += od[k] * V[oix[k]]
                q[a] = acc
                if acc > qmax:
                    qmax = acc
                    best = a
            second = -np.inf
            for a in range(A):
                if a != best and q[a] > second:
                    second = q[a]
            margin[s] = qmax - second  # inf with one action
            stamp[s] = drift
            below = qmax - q[pol[s]] > t
            if below:
                improved = True
            switched = False
            if not howard or below:
                for a in range(A):
                    if q[a] >= qmax - t:
                        if pol[s] != a:
                            pol[s] = a
                            changed = True
                            switched = True
                        break
            if sync == 2 or (sync == 1 and switched):
                row = s * A + pol[s]
                for k in range(K):
                    pix[s, k] = ix[row, k]
                    pd[s, k] = d[row, k]
            g = gamma * (qmax - q[pol[s]])
            if g > gap:
                gap = g
            acc = q[pol[s]]
            pv[s] = acc
            dd = r[s] - (V[s] - gamma * acc)
            # the optimal operator's residual |r + gamma max_a Q - V|
            dv = abs(r[s] + gamma * qmax - V[s])
            if dv > res:
                res = dv
        w[s] = dd
        if dd < wmin:
            wmin = dd
        if dd > wmax:
            wmax = dd
        if abs(dd) > wabs:
            wabs = abs(dd)
    return changed, improved, res, gap, wmin, wmax, wabs, n_full


# A span contraction above this per product hands an evaluation to BiCGSTAB.
SPAN_RATE_MAX = 0.5


@numba.njit(cache=True)
def evaluate_span(pix: Arr, pd: Arr, poip: Arr, poix: Arr, pod: Arr, S: int, gamma: float,
                  b: Arr, x: Arr, tol: float, max_matvecs: int, w: Arr, pv: Arr, dmin: float,
                  dmax: float, res: float) -> tuple[bool, bool, int, float]:  # pragma: no cover
    """Solve ``(I - gamma P) x = b`` in place by value iteration with the value correction.

    Starts from the true residual ``w = b - (I - gamma P) x`` of x, given with
    its ``dmin, dmax`` and ``res = ||w||_inf`` (:func:`backup` leaves
    them). Each step is ``x <- x + w + c`` with ``c = gamma / (1 - gamma) (max w
    + min w) / 2``, the step of value iteration followed by the correction to
    the middle of MacQueen's bounds (Puterman, Eq. 6.6.12), then one product
    for the new true residual ``w`` (the certificate: stop when ``||w||_inf
    <= tol``; then ``pv = P x``). The correction removes the component along
    the constant vector, which value iteration only shrinks by gamma per
    step, so the residual falls at the rate of ``span(w)``: the mixing of P,
    whatever gamma. Where P mixes slowly (the span shrinks by less than
    :data:`SPAN_RATE_MAX` per step) it gives up after two products and says
    so, and the caller goes on with BiCGSTAB from the current x. Returns
    ``(converged, slow, matvecs, true residual)``.
    """
    K = pix.shape[1]
    has_over = poix.shape[0] > 0
    nmv = 0
    prev_span = dmax - dmin
    while True:
        if res <= tol:
            return True, False, nmv, res
        if not res < np.inf:
            return False, False, nmv, np.inf
        if nmv >= max_matvecs:
            return False, False, nmv, res
        c = gamma / (1.0 - gamma) * (0.5 * (dmax + dmin))
        for s in range(S):
            x[s] += w[s] + c
        dmin = np.inf
        dmax = -np.inf
        res = 0.0
        for s in range(S):
            acc = 0.0
            for k in range(K):
                acc += pd[s, k] * x[pix[s, k]]
            if has_over:
                for k in range(poip[s], poip[s + 1]):
                    acc += pod[k] * x[poix[k]]
            pv[s] = acc
            dd = b[s] - (x[s] - gamma * acc)
            w[s] = dd
            if dd < dmin:
                dmin = dd
            if dd > dmax:
                dmax = dd
            if abs(dd) > res:
                res = abs(dd)
        if res != res:
            res = np.inf
        nmv += 1
        span = dmax - dmin
        if nmv >= 2 and span > SPAN_RATE_MAX * prev_span and res > tol:
            return False, True, nmv, res
        prev_span = span


@numba.njit(cache=True)
def evaluate_policy(pix: Arr, pd: Arr, poip: Arr, poix: Arr, pod: Arr, S: int, gamma: float,
                    r: Arr, V: Arr, tol: float, max_matvecs: int, w: Arr, pv: Arr,
                    dmin: float, dmax: float, res: float, slow: bool) -> tuple[bool, bool]:  # pragma: no cover
    """One evaluation of the policy iteration, from the residual ``w`` the backup left.

    Value iteration with the value correction (:func:`evaluate_span`) unless an
    earlier evaluation of this solve found the chain slow to mix; then, or
    when it gives up, BiCGSTAB (:func:`evaluate_stochastic`) from where it
    stopped, within what is left of the product budget. Returns ``(ok,
    slow)``; when ok, ``pv = P_pi V``.
    """
    used = 0
    if not slow:
        ok, slow, used, eres = evaluate_span(pix, pd, poip, poix, pod, S, gamma, r, V, tol,
                                             max_matvecs, w, pv, dmin, dmax, res)
        if ok:
            return True, slow
    ok, nmv, eres = evaluate_stochastic(pix, pd, poip, poix, pod, S, gamma, r, V, tol,
                                        max(1, max_matvecs - used), False, pv)
    return ok, slow


@numba.njit(cache=True)
def span_change(V: Arr, Vold: Arr) -> float:  # pragma: no cover
    """``max(V - Vold) - min(V - Vold)``: how far any action's Q lead can shrink."""
    lo = np.inf
    hi = -np.inf
    for s in range(V.shape[0]):
        dv = V[s] - Vold[s]
        lo = min(lo, dv)
        hi = max(hi, dv)
    return hi - lo


@numba.njit(cache=True)
def solve_stochastic_column(ix: Arr, d: Arr, oip: Arr, oix: Arr, od: Arr, S: int, A: int,
                            r: Arr, gamma: float, tie: float, eval_tol: float, V: Arr, pol: Arr,
                            max_iter: int, max_matvecs: int, pix: Arr, pd: Arr, poip: Arr,
                            poix: Arr, pod: Arr, margin: Arr, stamp: Arr, Vold: Arr, w: Arr,
                            pv: Arr) -> tuple[int, float, float]:  # pragma: no cover
    """Inexact Howard policy iteration for one reward of a stochastic MDP.

    Modified policy iteration: each greedy step (:func:`backup`, which
    reads no row where the choice is known) is followed by an evaluation
    (:func:`evaluate_policy`) warm-started from the previous values and
    from the residual the greedy step left, to a tolerance that follows the
    Bellman residual (a tenth of it) while the policy still changes, then
    shrinks a hundredfold per step down to ``eval_tol`` (the exactness
    certificate) while it does not. Once the values are
    certified, the greedy step is the canonical tie pass itself: if no action
    improves by more than the tie tolerance the policy is final, and an
    evaluation follows only if a tie changed it. Returns ``status`` (0
    converged, 1 iteration cap, 2 an evaluation did not reach its
    tolerance), the final residual and gap. ``margin, stamp, Vold, w, pv
    (S,)`` are scratch.
    """
    t = tie / max(gamma, 1e-300)
    for s in range(S):
        V[s] = r[s]
        pol[s] = 0
        margin[s] = -np.inf
        stamp[s] = 0.0
    drift = 0.0
    # without overflow the backups keep P_pi's rows in step, so no separate
    # pass re-reads the stack to copy them
    rebuild = oix.shape[0] > 0
    sync = 0 if rebuild else 1
    out = backup(ix, d, oip, oix, od, S, A, V, r, gamma, pol, t, False, pix, pd,
                      0 if rebuild else 2, margin, stamp, drift, pv, w)
    changed, improved, res, gap, wmin, wmax, wabs, nf = out
    status = 1
    slow = False
    tight = False
    tol = max(eval_tol, 0.1 * res)
    n_eval = 0
    while True:
        if rebuild:
            policy_rows(ix, d, oip, oix, od, S, A, pol, pix, pd, poip, poix, pod)
        for s in range(S):
            Vold[s] = V[s]
        ok, slow = evaluate_policy(pix, pd, poip, poix, pod, S, gamma, r, V, tol,
                                    max_matvecs, w, pv, wmin, wmax, wabs, slow)
        n_eval += 1
        if not ok and tight:
            return 2, np.inf, gap
        drift += span_change(V, Vold)
        # certified values: the canonical tie pass, which also tells whether
        # any state still improves; otherwise Howard's step
        out = backup(ix, d, oip, oix, od, S, A, V, r, gamma, pol, t, not tight, pix, pd,
                          sync, margin, stamp, drift, pv, w)
        changed, improved, res, gap, wmin, wmax, wabs, nf = out
        if tight and not improved:
            status = 0
            break
        if n_eval >= max_iter:
            break
        if improved:
            tight = False
            tol = max(eval_tol, 0.1 * res)
        else:
            # tighten in stages: a greedy step between them is cheap (its
            # rows are mostly skipped) and catches a policy that is not yet
            # optimal before all the certificate's decades are spent on it
            tol = max(eval_tol, 0.01 * tol)
            tight = tol <= eval_tol
    if status != 0:
        # the cap: exact values for the current policy, then the tie pass
        if rebuild:
            policy_rows(ix, d, oip, oix, od, S, A, pol, pix, pd, poip, poix, pod)
        for s in range(S):
            Vold[s] = V[s]
        ok, slow = evaluate_policy(pix, pd, poip, poix, pod, S, gamma, r, V, eval_tol,
                                    max_matvecs, w, pv, wmin, wmax, wabs, slow)
        if not ok:
            return 2, np.inf, gap
        drift += span_change(V, Vold)
        out = backup(ix, d, oip, oix, od, S, A, V, r, gamma, pol, t, False, pix, pd,
                          sync, margin, stamp, drift, pv, w)
        changed, improved, res, gap, wmin, wmax, wabs, nf = out
    if changed:
        if rebuild:
            policy_rows(ix, d, oip, oix, od, S, A, pol, pix, pd, poip, poix, pod)
        ok, slow = evaluate_policy(pix, pd, poip, poix, pod, S, gamma, r, V, eval_tol,
                                    max_matvecs, w, pv, wmin, wmax, wabs, slow)
        if not ok:
            return 2, np.inf, gap
    return status, 0.0, gap


@numba.njit(cache=True, nogil=True)
def solve_stochastic_batch(ix: Arr, d: Arr, oip: Arr, oix: Arr, od: Arr, S: int, A: int,
                           R: Arr, gamma: float, tie: Arr, eval_tol: Arr, V: Arr, pol: Arr,
                           max_iter: int, max_matvecs: int, status: Arr, residual: Arr,
                           gap: Arr) -> None:  # pragma: no cover
    K = ix.shape[1]
    pix = np.empty((S, K), dtype=ix.dtype)
    pd = np.empty((S, K))
    poip = np.zeros(S + 1, dtype=np.int64)
    poix = np.empty(oix.shape[0], dtype=oix.dtype)
    pod = np.empty(oix.shape[0])
    margin = np.empty(S)
    stamp = np.empty(S)
    Vold = np.empty(S)
    w = np.empty(S)
    pv = np.empty(S)
    for j in range(R.shape[0]):
        st, res, g = solve_stochastic_column(ix, d, oip, oix, od, S, A, R[j], gamma, tie[j],
                                             eval_tol[j], V[j], pol[j], max_iter,
                                             max_matvecs, pix, pd, poip, poix, pod, margin,
                                             stamp, Vold, w, pv)
        status[j] = st
        residual[j] = res
        gap[j] = g
