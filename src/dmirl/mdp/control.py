"""Optimal control: :func:`solve`, Howard policy iteration with exact evaluations.

Deterministic MDPs: each evaluation is exact (an O(S) walk of the policy's
functional graph when compiled, pointer doubling in numpy). Stochastic MDPs:
modified policy iteration whose evaluations are warm-started and stop by
their residual, certified at the end (value iteration with the value
correction where the chain mixes fast, BiCGSTAB, :mod:`dmirl.mdp.bicgstab`,
where it does not). Either way the returned policy is canonical among ties and
the returned values are its exact values.
"""

from __future__ import annotations

import numbers
import warnings

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .._typing import ArrayLike
from .._validation import as_reward, describe_indices
from . import _compiled
from .bicgstab import bicgstab, bicgstab_rows, evaluation_tolerance, max_matvecs
from .doubling import flat_values_by_doubling
from .model import TabularMDP, stacked_transitions

__all__ = ["SolverConvergenceWarning", "solve"]


class SolverConvergenceWarning(RuntimeWarning):
    """:func:`solve` stopped at its iteration cap ``max_iter`` before convergence.

    The values returned are then the exact values of the returned policies,
    but some of those policies may not be optimal.
    """


def _greedy(Q: np.ndarray, tie_tol: np.ndarray) -> np.ndarray:
    """Lowest-index action whose Q is within ``tie_tol`` of the maximum: (S, n)."""
    qmax = Q.max(axis=0)
    best: np.ndarray = np.argmax(Q >= (qmax - tie_tol)[None], axis=0)
    return best


def solve(mdp: TabularMDP, reward: ArrayLike, tol: float = 1e-10,
          max_iter: int = 10_000) -> tuple[np.ndarray, np.ndarray]:
    """Optimal values and a deterministic optimal policy for state reward(s).

    Howard policy iteration with exact policy evaluation, so the returned
    values are those of the returned policy, which is optimal (no action
    improves any state by more than the tie tolerance). Batched over the
    columns of ``reward``.

    * Deterministic MDPs: with numba (the ``fast`` extra) each evaluation is an
      O(S) walk of the policy's functional graph (:mod:`dmirl.mdp._compiled`);
      otherwise a few value-iteration sweeps warm-start policy iteration whose
      evaluations use pointer doubling, in pure numpy.
    * Stochastic MDPs: inexact Howard (modified) policy iteration whose
      evaluations are warm-started from the previous values (loose while the
      policy changes, certified at the end: evaluation residual
      ``<= max(1e-13 (1 - gamma), 16 eps) max|R| / (1 - gamma)``). With numba
      it runs on a padded row layout of the transitions built once per MDP:
      an evaluation is value iteration with the value correction to the
      middle of MacQueen's bounds (Puterman, Eq. 6.6.12), whose residual
      falls at the chain's mixing rate whatever gamma, or BiCGSTAB where the
      chain mixes slowly; a greedy step reads only the rows of the states
      whose best action can have changed (a state's lead over its runner-up
      against how far the values moved since). The rewards of a batch are
      spread over the cores (the environment variable
      ``DMIRL_SOLVER_THREADS`` sets how many threads; the answer does not
      depend on it). Without numba the same policy iteration runs with
      BiCGSTAB evaluations vectorised over the reward columns in
      numpy/scipy. A column that an iterative solve cannot certify falls back
      to sparse LU. See docs/performance.md for the measured speed.

    **Ties.** Whatever the path (numba or numpy, deterministic or stochastic),
    the returned policy is canonical: in every state it takes the lowest
    action index whose Q value is within ``1e-12 * max|R| / (1 - gamma)`` of
    the state's best, and the values are then re-evaluated exactly for that
    policy. So equal rewards give the same policy on every install.

    Parameters
    ----------
    mdp : TabularMDP
    reward : (S,) or (S, n) array
        State reward(s); n rewards are solved in one vectorised call.
    tol : float
        Stopping tolerance of the deterministic numpy path's value-iteration
        warm start (MacQueen bound on the sup-norm error), relative to
        ``max|R| / (1 - gamma)``; the result is exact whatever it is.
    max_iter : int
        Cap on policy-iteration steps (policy evaluations) per reward. If a reward
        has not converged at the cap, a :class:`SolverConvergenceWarning` is
        issued; its values are still exact for its returned policy.

    Returns
    -------
    values : (S,) or (S, n) ndarray
        Optimal values V*.
    policy : (S,) or (S, n) int ndarray
        Greedy deterministic optimal policy (lowest index among ties).

    Examples
    --------
    >>> import numpy as np
    >>> import dmirl
    >>> rng = np.random.default_rng(0)
    >>> mdp = dmirl.grid_mdp(4, 5, rng.random((20, 3)), gamma=0.9)
    >>> R = np.zeros(20)
    >>> R[19] = 1.0                                    # reward in the bottom-right cell
    >>> V, pi = dmirl.solve(mdp, R)
    >>> V.shape, pi.shape
    ((20,), (20,))
    >>> round(float(V[19]), 9)                         # 1 + 0.9 + 0.81 + ...: it stays
    10.0
    >>> V2, pi2 = dmirl.solve(mdp, np.column_stack([R, -R]))   # a batch of rewards
    >>> V2.shape, pi2.shape
    ((20, 2), (20, 2))
    """
    R, was_1d = as_reward(mdp, reward)
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol: must be a positive number, got {tol!r}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, numbers.Integral) or max_iter < 1:
        raise ValueError(f"max_iter: must be a positive integer, got {max_iter!r}")
    max_iter = int(max_iter)
    gamma = mdp.gamma
    if mdp.is_deterministic and _compiled.available():
        # the kernel takes the tie tolerance below itself: no numpy pass here
        V, pol, converged = _compiled.solve_deterministic_compiled(
            _compiled.successor_table(mdp), R, gamma, max_iter)
        if not converged.all():
            _warn_unconverged(converged, max_iter)
        return (V[:, 0], pol[:, 0]) if was_1d else (V, pol)
    scale = np.abs(R).max(axis=0) / (1.0 - gamma)  # (n,) bound on |V|
    scale = np.where(scale > 0, scale, 1.0)
    tie_tol = 1e-12 * scale
    if mdp.is_deterministic:
        V, pol, converged = _solve_deterministic(mdp.next_state, R, gamma, tol * scale,
                                                 tie_tol, max_iter)
    else:
        V, pol, converged = _solve_stochastic(mdp, R, tie_tol, max_iter)
    _warn_unconverged(converged, max_iter)
    return _shape_out(V, pol, was_1d)


def _warn_unconverged(converged: np.ndarray, max_iter: int) -> None:
    if not np.all(converged):
        bad = ~np.asarray(converged, dtype=bool)
        warnings.warn(
            f"solve: policy iteration reached max_iter={max_iter} before converging for "
            f"{int(bad.sum())} of {bad.size} rewards ({describe_indices(bad)}); their "
            f"values are exact for the returned policies, which may not be optimal",
            SolverConvergenceWarning, stacklevel=3)


def _solve_stochastic(mdp: TabularMDP, R: np.ndarray, tie_tol: np.ndarray,
                      max_iter: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stochastic path of :func:`solve`: ``(V (S, n), pol (S, n), converged (n,))``.

    Inexact Howard policy iteration: each evaluation solves ``(I - gamma
    P_pi) V = R`` from the previous values, to a tolerance of a tenth of the
    Bellman residual while the policy changes and to the exactness certificate
    (:func:`dmirl.mdp.bicgstab.evaluation_tolerance`) at the end; then the
    canonical tie pass and, if a tie changed the policy, one more certified
    evaluation. Compiled (:mod:`dmirl.mdp._compiled`, see
    ``_policy_iteration.solve_stochastic_column``) when numba is available,
    else with BiCGSTAB evaluations vectorised over the reward columns in
    numpy/scipy.
    """
    scale = tie_tol / 1e-12
    eval_tol = evaluation_tolerance(scale, mdp.gamma)
    if _compiled.available():
        out = _compiled.solve_stochastic_compiled(_compiled.stack_ell(mdp), mdp.n_states,
                                                  mdp.n_actions, R, mdp.gamma, tie_tol,
                                                  eval_tol, max_iter, max_matvecs(mdp.gamma))
        V, pol, status = out[:3]
        if not np.any(status == 2):
            return V, pol, status == 0
        # an evaluation stalled (not seen in practice): redo those columns in numpy
        bad = np.flatnonzero(status == 2)
        Vb, pb, cb = _solve_stochastic_numpy(mdp, R[:, bad], tie_tol[bad], eval_tol[bad],
                                             max_iter)
        V, pol = V.copy(), pol.copy()
        V[:, bad], pol[:, bad] = Vb, pb
        conv = status == 0
        conv[bad] = cb
        return V, pol, conv
    return _solve_stochastic_numpy(mdp, R, tie_tol, eval_tol, max_iter)


def _solve_stochastic_numpy(mdp: TabularMDP, R: np.ndarray, tie_tol: np.ndarray,
                            eval_tol: np.ndarray,
                            max_iter: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    gamma = mdp.gamma
    S, n = R.shape
    Pst = stacked_transitions(mdp)

    def backup(V: np.ndarray) -> np.ndarray:
        EV = (Pst @ V).reshape(mdp.n_actions, S, V.shape[1])
        Q: np.ndarray = R[None] + gamma * EV
        return Q

    V = R.copy()
    pol = _greedy(backup(V), tie_tol)
    converged = np.zeros(n, dtype=bool)
    tol = np.maximum(eval_tol, 0.1 * np.abs(backup(V).max(axis=0) - V).max(axis=0))
    tight = np.zeros(n, dtype=bool)
    for it in range(max_iter):
        V = _evaluate_stochastic_batch(mdp, pol, R, V, np.where(tight, eval_tol, tol))
        Q = backup(V)
        qmax = Q.max(axis=0)
        improve = qmax > np.take_along_axis(Q, pol[None], axis=0)[0] + tie_tol
        changed = improve.any(axis=0)
        converged = ~changed & tight
        if converged.all() or it == max_iter - 1:
            break
        tight = ~changed  # an unchanged policy is evaluated once more, tightly
        tol = np.maximum(eval_tol, 0.1 * np.abs(qmax - V).max(axis=0))
        pol = np.where(improve, _greedy(Q, tie_tol), pol)
    if not (converged.all() and tight.all()):
        loose = ~(converged & tight)
        V[:, loose] = _evaluate_stochastic_batch(mdp, pol[:, loose], R[:, loose],
                                                 V[:, loose], eval_tol[loose])
    # The canonical tie pass: lowest index within the tolerance, then exact values.
    canon = _greedy(backup(V), tie_tol)
    ch = np.any(canon != pol, axis=0)
    if ch.any():
        V[:, ch] = _evaluate_stochastic_batch(mdp, canon[:, ch], R[:, ch], V[:, ch],
                                              eval_tol[ch])
    return V, canon, converged


def _policy_block_operator(mdp: TabularMDP, pol: np.ndarray) -> sp.csr_matrix:
    """Block-diagonal ``diag(P_pi_1, ..., P_pi_n)`` (n S, n S) for policies ``pol (S, n)``.

    Block j's rows are the stacked matrix's rows ``pol[s, j] * S + s``, so the
    values of all n policies are one sparse matrix-vector product of the
    flattened ``(n, S)`` layout.
    """
    S, n = pol.shape
    Pst = stacked_transitions(mdp)
    rows = (pol.T * S + np.arange(S)).ravel()
    sub = Pst[rows]
    counts = np.diff(sub.indptr)
    offs = np.repeat(np.repeat(np.arange(n) * S, S), counts)
    return sp.csr_matrix((sub.data, sub.indices + offs, sub.indptr), shape=(n * S, n * S))


def _evaluate_stochastic_batch(mdp: TabularMDP, pol: np.ndarray, R: np.ndarray,
                               V0: np.ndarray, tol: ArrayLike) -> np.ndarray:
    """Values of deterministic policies ``pol (S, n)``: ``||residual||_inf <= tol (n,)``.

    Batched BiCGSTAB warm-started from ``V0``, with a sparse LU fallback for
    any column that does not reach ``tol`` within the product budget.
    """
    S, n = R.shape
    gamma = mdp.gamma
    tol = np.asarray(tol, dtype=np.float64)
    if n == 1:  # one policy: its own rows, no block operator, no reshaping
        P_pi = stacked_transitions(mdp)[pol[:, 0] * S + np.arange(S)]
        V = np.array(V0, dtype=np.float64, copy=True)
        ok = np.array([bicgstab(lambda v: v - gamma * (P_pi @ v), R[:, 0], V[:, 0],
                                float(tol[0]), max_matvecs(gamma))])
    else:
        Pb = _policy_block_operator(mdp, pol)

        def op(X: np.ndarray) -> np.ndarray:  # (I - gamma P_pi) X for the (n, S) layout
            out: np.ndarray = X - gamma * (Pb @ X.ravel()).reshape(n, S)
            return out

        B = np.ascontiguousarray(R.T)
        X = np.ascontiguousarray(V0.T, dtype=np.float64).copy()
        ok = bicgstab_rows(op, B, X, tol, max_matvecs(gamma))
        V = X.T.copy()
    for j in np.flatnonzero(~ok):
        V[:, j] = spla.splu(_policy_system(mdp, pol[:, j])).solve(R[:, j])
    return V


def _policy_system(mdp: TabularMDP, pol: np.ndarray) -> sp.csc_matrix:
    """``I - gamma P_pi`` (S, S) of a deterministic policy ``pol (S,)``, for sparse LU."""
    S = mdp.n_states
    P_pi = mdp.transition_matrix(pol)
    return sp.csc_matrix(sp.identity(S, format="csr") - mdp.gamma * P_pi)


def _solve_deterministic(next_state: np.ndarray, R: np.ndarray, gamma: float,
                         vi_tol: np.ndarray, tie_tol: np.ndarray, max_iter: int,
                         vi_sweeps: int = 20) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Deterministic numpy path of :func:`solve`, batched over reward columns.

    A few value-iteration sweeps (stopped early by MacQueen's bound) warm-start
    Howard policy iteration whose evaluations are exact (pointer doubling).
    A column leaves the batch as soon as no action improves any of its states
    by more than ``tie_tol``; its values are then the exact values of its
    policy. At most ``max_iter`` evaluations per column; a column still
    improving then keeps its last policy and is reported unconverged. Finally
    the canonical tie pass (lowest index within the tolerance) and one exact
    evaluation. Internally rewards are laid out ``(n, S)`` and flattened, so
    each gather reads one reward's states contiguously.

    Returns
    -------
    V : (S, n), pol : (S, n) int64, converged : (n,) bool
    """
    A, S = next_state.shape
    n = R.shape[1]
    rT = np.ascontiguousarray(R.T)  # (n, S)
    c = gamma / (1.0 - gamma) if gamma > 0 else 0.0
    V = rT.copy()
    for _ in range(min(vi_sweeps, max_iter)):
        Vn = rT + gamma * np.maximum.reduce(V[:, next_state], axis=1)
        d = Vn - V
        V = Vn
        if np.all(c * (d.max(axis=1) - d.min(axis=1)) <= vi_tol):
            break
    tie = np.asarray(tie_tol, dtype=np.float64)[:, None]  # (n, 1)
    # Q = r + gamma * V[next] is monotone in V[next]: compare V[next] with tie / gamma.
    t_all = tie / max(gamma, 1e-300)
    states = np.arange(S)[None, :]

    def canonical(Vb: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        Q = Vb[:, next_state]  # (m, A, S)
        qmax = Q.max(axis=1)
        return Q, qmax, np.argmax(Q >= (qmax - t)[:, None, :], axis=1)

    def evaluate(rows: np.ndarray, pol: np.ndarray) -> np.ndarray:
        m = rows.size
        offs = (np.arange(m) * S)[:, None]
        succ = (next_state[pol, states] + offs).ravel()
        V: np.ndarray = flat_values_by_doubling(rT[rows].ravel(), succ, gamma).reshape(m, S)
        return V

    V_out = V.copy()
    pol_out = np.zeros((n, S), dtype=np.int64)
    converged = np.zeros(n, dtype=bool)
    active = np.arange(n)
    pol = canonical(V, t_all)[2]
    V = evaluate(active, pol)
    n_eval = 1
    while True:
        t = t_all[active]
        Q, qmax, cand = canonical(V, t)
        cur = np.take_along_axis(Q, pol[:, None, :], axis=1)[:, 0, :]
        better = (qmax - cur) > t
        done = ~better.any(axis=1)
        if done.any() or n_eval >= max_iter:
            leave = done if n_eval < max_iter else np.ones_like(done)
            V_out[active[leave]] = V[leave]
            pol_out[active[leave]] = pol[leave]
            converged[active[done]] = True
            keep = ~leave
            active, V, pol, better, cand = (active[keep], V[keep], pol[keep],
                                            better[keep], cand[keep])
            if active.size == 0:
                break
        pol = np.where(better, cand, pol)
        V = evaluate(active, pol)
        n_eval += 1
    # The canonical tie pass on every column, then exact values of that policy.
    canon = canonical(V_out, t_all)[2]
    changed = np.flatnonzero(np.any(canon != pol_out, axis=1))
    if changed.size:
        V_out[changed] = evaluate(changed, canon[changed])
        pol_out[changed] = canon[changed]
    return V_out.T, pol_out.T, converged


def _shape_out(V: np.ndarray, pol: np.ndarray,
               was_1d: bool) -> tuple[np.ndarray, np.ndarray]:
    pol = pol.astype(np.int64)
    return (V[:, 0], pol[:, 0]) if was_1d else (V, pol)
