"""Optional compiled kernels (numba) for the deterministic fast path of ``solve``.

``benchmarks/bench_core.py`` shows the pure-numpy policy iteration of
:mod:`dmirl.mdp` at about the 10x-over-pymdptoolbox target; the compiled
kernel below evaluates a deterministic policy exactly in O(S) (a functional
graph: closed-form cycle values, then back-substitution along the trees),
which makes each Howard iteration a few microseconds. It is used when numba
is installed (the ``fast`` extra) and neither ``DMIRL_NO_NUMBA`` nor its older
name ``DMIRL_PURE_NUMPY`` is set to a non-empty value other than ``0`` in the
environment when dmirl first solves; the numpy path stays the reference, and
the tests run both (``tests/test_mdp.py`` switches the compiled path off by
monkeypatching :func:`available`; CI runs the whole suite a second time with
``DMIRL_NO_NUMBA=1``).
"""

from __future__ import annotations

import os

import numpy as np

_kernels = None  # the compiled functions, built on first use


_OFF_VARIABLES = ("DMIRL_NO_NUMBA", "DMIRL_PURE_NUMPY")


def _disabled_by_env() -> bool:
    return any(os.environ.get(v, "") not in ("", "0") for v in _OFF_VARIABLES)


def available() -> bool:
    """True when the compiled kernels can be used (numba importable, not disabled)."""
    return _load() is not None


def _load():
    global _kernels
    if _kernels is None:
        if _disabled_by_env():
            _kernels = False
        else:
            try:
                from . import _fast_kernels
            except ImportError:
                _kernels = False
            else:
                _kernels = {"solve_batch": _fast_kernels.solve_batch,
                            "solve_stochastic_batch": _fast_kernels.solve_stochastic_batch,
                            "evaluate_stochastic": _fast_kernels.evaluate_stochastic}
    return _kernels or None


__all__ = ["available", "solve_deterministic_compiled", "solve_stochastic_compiled"]


def solve_deterministic_compiled(next_state: np.ndarray, R: np.ndarray, gamma: float,
                                 tie_tol: np.ndarray, max_iter: int):
    """Howard policy iteration with O(S) exact evaluation, compiled.

    Parameters
    ----------
    next_state : (A, S) int array
    R : (S, n) rewards
    gamma : float
    tie_tol : (n,) tie tolerances on the values
    max_iter : int
        Cap on policy evaluations per reward.

    Returns
    -------
    V : (S, n), policy : (S, n) int64, converged : (n,) bool. The policy is
    the canonical one (lowest index within ``tie_tol``) and V its exact values,
    converged or not.
    """
    A, S = next_state.shape
    RT = np.ascontiguousarray(R.T, dtype=np.float64)
    n = RT.shape[0]
    V = np.empty((n, S))
    pol = np.empty((n, S), dtype=np.int64)
    converged = np.zeros(n, dtype=np.bool_)
    _load()["solve_batch"](np.ascontiguousarray(next_state, dtype=np.int64), RT,
                           float(gamma), np.ascontiguousarray(tie_tol, dtype=np.float64),
                           V, pol, int(max_iter), converged)
    return V.T, pol.T, converged


def _csr_arrays(P):
    """The CSR arrays as they are (int32 or int64 indices: numba specialises on both)."""
    return P.indptr, P.indices, np.ascontiguousarray(P.data, dtype=np.float64)


def solve_stochastic_compiled(Pst, n_states: int, n_actions: int, R: np.ndarray,
                              gamma: float, tie_tol: np.ndarray, eval_tol: np.ndarray,
                              max_iter: int):
    """Inexact Howard policy iteration on the stacked CSR matrix, compiled.

    Parameters
    ----------
    Pst : (S * A, S) csr_matrix
        The state-major stack (row ``s * A + a``), ``dmirl.mdp._state_major``.
    R : (S, n) rewards
    tie_tol, eval_tol : (n,)
        Tie tolerance on Q and the certificate ``||R + gamma P_pi V - V||_inf``.
    max_iter : int
        Cap on policy-iteration steps per reward.

    Returns
    -------
    V : (S, n), policy : (S, n) int64, status : (n,) int (0 converged, 1 cap,
    2 an evaluation stalled), residual : (n,), gap : (n,) greedy gap.
    """
    S, A = int(n_states), int(n_actions)
    RT = np.ascontiguousarray(R.T, dtype=np.float64)
    n = RT.shape[0]
    V = np.empty((n, S))
    pol = np.empty((n, S), dtype=np.int64)
    status = np.zeros(n, dtype=np.int64)
    residual = np.zeros(n)
    gap = np.zeros(n)
    indptr, indices, data = _csr_arrays(Pst)
    from .mdp import _max_matvecs

    max_matvecs = _max_matvecs(gamma)
    _load()["solve_stochastic_batch"](indptr, indices, data, S, A, RT, float(gamma),
                                      np.ascontiguousarray(tie_tol, dtype=np.float64),
                                      np.ascontiguousarray(eval_tol, dtype=np.float64),
                                      V, pol, int(max_iter), max_matvecs, status,
                                      residual, gap)
    return V.T, pol.T, status, residual, gap



def solve_chain_compiled(P, gamma: float, B: np.ndarray, tol: np.ndarray, max_matvecs: int):
    """``(I - gamma P) X = B`` by compiled BiCGSTAB, column by column.

    Returns ``X (S, n)`` and ``ok (n,)``: whether each column's true residual
    reached ``||.||_inf <= tol[j]``.
    """
    S, n = B.shape
    ev = _load()["evaluate_stochastic"]
    indptr, indices, data = _csr_arrays(P)
    X = np.empty((S, n))
    ok = np.zeros(n, dtype=bool)
    for j in range(n):
        b = np.ascontiguousarray(B[:, j], dtype=np.float64)
        x = b.copy()
        ok[j] = ev(indptr, indices, data, S, float(gamma), b, x, float(tol[j]),
                   int(max_matvecs))[0]
        X[:, j] = x
    return X, ok
