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

