"""Optional compiled kernels (numba) for the deterministic fast path of ``solve``.

``benchmarks/bench_core.py`` shows the pure-numpy policy iteration of
:mod:`dmirl.mdp` at about the 10x-over-pymdptoolbox target; the compiled
kernel below evaluates a deterministic policy exactly in O(S) (a functional
graph: closed-form cycle values, then back-substitution along the trees),
which makes each Howard iteration a few microseconds. It is used when numba
is installed (the ``fast`` extra) and ``DMIRL_PURE_NUMPY`` is not set; the
numpy path stays the reference, and the tests run both.
"""

from __future__ import annotations

import os

import numpy as np

_kernels = None  # the compiled functions, built on first use


def available() -> bool:
    """True when the compiled kernels can be used (numba importable, not disabled)."""
    return _load() is not None


def _load():
    global _kernels
    if _kernels is None:
        if os.environ.get("DMIRL_PURE_NUMPY"):
            _kernels = False
        else:
            try:
                from . import _fast_kernels
            except ImportError:
                _kernels = False
            else:
                _kernels = {"solve_batch": _fast_kernels.solve_batch}
    return _kernels or None


__all__ = ["available", "solve_deterministic_compiled"]


def solve_deterministic_compiled(next_state: np.ndarray, R: np.ndarray, gamma: float,
                                 tie_tol: np.ndarray):
    """Howard policy iteration with O(S) exact evaluation, compiled.

    Parameters
    ----------
    next_state : (A, S) int array
    R : (S, n) rewards
    gamma : float
    tie_tol : (n,) tie tolerances on the values

    Returns
    -------
    V : (S, n), policy : (S, n) int64 — or None if policy iteration did not end
    within its iteration cap (the caller then falls back to the numpy path).
    """
    A, S = next_state.shape
    RT = np.ascontiguousarray(R.T, dtype=np.float64)
    n = RT.shape[0]
    V = np.empty((n, S))
    pol = np.empty((n, S), dtype=np.int64)
    ok = _load()["solve_batch"](np.ascontiguousarray(next_state, dtype=np.int64), RT, float(gamma),
                      np.ascontiguousarray(tie_tol, dtype=np.float64), V, pol,
                      10 * S + 10)
    if not ok:
        return None
    return V.T, pol.T
