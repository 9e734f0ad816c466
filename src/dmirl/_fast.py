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
                            "policy_rows": _fast_kernels.policy_rows,
                            "evaluate_batch": _fast_kernels.evaluate_batch,
                            "transpose": _fast_kernels.transpose}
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


class Ell:
    """A sparse matrix in padded row layout (ELL) plus a CSR overflow, for the kernels.

    ``ix, d: (rows, K)``: row ``i``'s first K entries (column, value), padded
    with column ``pad[i]`` and value 0; ``oip (rows + 1,), oix, od``: entries
    beyond K in CSR form (empty unless some row is more than twice the mean
    row length). Within a row, entries keep the CSR order (columns sorted).
    """

    __slots__ = ("ix", "d", "oip", "oix", "od", "n_rows")

    def __init__(self, ix, d, oip, oix, od):
        self.ix, self.d, self.oip, self.oix, self.od = ix, d, oip, oix, od
        self.n_rows = ix.shape[0]

    @property
    def arrays(self):
        return self.ix, self.d, self.oip, self.oix, self.od

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in self.arrays)


def ell_from_csr(P, row_of=None, pad=None) -> Ell:
    """The ELL layout of a CSR matrix ``P (m, n)``, rows optionally renumbered.

    Parameters
    ----------
    P : (m, n) csr_matrix with sorted indices
    row_of : (m,) int array, optional
        Output row of each input row (a permutation); identity if omitted.
    pad : (m,) int array, optional
        Padding column of each *output* row (default: the row index modulo the
        number of columns). A padded slot contributes ``0 * x[pad]``.

    The width K is the longest row, unless that is more than twice the mean
    length; then K is twice the mean and the rest goes to the overflow.
    Vectorised: O(nnz) numpy work, no Python loop over rows.
    """
    m = P.shape[0]
    lengths = np.diff(P.indptr).astype(np.int64)
    nnz = int(lengths.sum())
    kmax = int(lengths.max(initial=0))
    K = max(1, min(kmax, int(2 * nnz // max(m, 1))))
    row_of = np.arange(m) if row_of is None else np.asarray(row_of, dtype=np.int64)
    if pad is None:
        pad = np.arange(m) % max(P.shape[1], 1)
    idx_dtype = np.int32 if P.shape[1] < 2**31 - 1 else np.int64
    ix = np.empty((m, K), dtype=idx_dtype)
    ix[:] = np.asarray(pad, dtype=idx_dtype)[:, None]
    d = np.zeros((m, K))
    rows_in = np.repeat(np.arange(m), lengths)
    pos = np.arange(nnz) - np.repeat(P.indptr[:-1].astype(np.int64), lengths)
    main = pos < K
    out_rows = row_of[rows_in]
    ix[out_rows[main], pos[main]] = P.indices[main]
    d[out_rows[main], pos[main]] = P.data[main]
    over = ~main
    counts = np.zeros(m + 1, dtype=np.int64)
    if over.any():
        orow = out_rows[over]
        order = np.argsort(orow, kind="stable")  # within a row: the CSR order
        np.add.at(counts, orow + 1, 1)
        oix = P.indices[over][order].astype(idx_dtype)
        od = np.asarray(P.data[over][order], dtype=np.float64)
    else:
        oix = np.zeros(0, dtype=idx_dtype)
        od = np.zeros(0)
    return Ell(ix, d, np.cumsum(counts), oix, od)


def solve_stochastic_compiled(stack: Ell, n_states: int, n_actions: int, R: np.ndarray,
                              gamma: float, tie_tol: np.ndarray, eval_tol: np.ndarray,
                              max_iter: int):
    """Inexact Howard policy iteration on the stacked transitions, compiled.

    Parameters
    ----------
    stack : Ell
        The state-major stack (row ``s * A + a``) in ELL layout,
        ``dmirl.mdp._ell_stack``.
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
    from .mdp import _max_matvecs

    _load()["solve_stochastic_batch"](*stack.arrays, S, A, RT, float(gamma),
                                      np.ascontiguousarray(tie_tol, dtype=np.float64),
                                      np.ascontiguousarray(eval_tol, dtype=np.float64),
                                      V, pol, int(max_iter), _max_matvecs(gamma), status,
                                      residual, gap)
    return V.T, pol.T, status, residual, gap


def policy_ell(stack: Ell, n_states: int, n_actions: int, pol: np.ndarray) -> Ell:
    """The compact ``P_pi`` (S, S) of a deterministic policy ``pol (S,)``, from the stack."""
    S, A = int(n_states), int(n_actions)
    ix, d, oip, oix, od = stack.arrays
    K = ix.shape[1]
    out = Ell(np.empty((S, K), dtype=ix.dtype), np.empty((S, K)),
              np.empty(S + 1, dtype=np.int64), np.empty(oix.shape[0], dtype=oix.dtype),
              np.empty(oix.shape[0]))
    _load()["policy_rows"](ix, d, oip, oix, od, S, A,
                           np.ascontiguousarray(pol, dtype=np.int64), *out.arrays)
    return out


def solve_chain_compiled(P: Ell, gamma: float, B: np.ndarray, tol: np.ndarray,
                         max_matvecs: int, transpose: bool = False):
    """``(I - gamma P) X = B`` (or ``P^T``) by compiled BiCGSTAB, column by column.

    ``P`` is square (S, S) in ELL layout; with ``transpose`` its transpose is
    built once by a compiled counting sort (O(nnz)) and the same solver runs on
    it. Returns ``X (S, n)`` and ``ok (n,)``: whether each column's true
    residual reached ``||.||_inf <= tol[j]``.
    """
    S, n = B.shape
    if transpose:
        P = Ell(*_load()["transpose"](*P.arrays, S))
    BT = np.ascontiguousarray(np.asarray(B, dtype=np.float64).T)
    X = BT.copy()
    ok = np.zeros(n, dtype=np.bool_)
    _load()["evaluate_batch"](*P.arrays, S, float(gamma), BT, X,
                              np.ascontiguousarray(tol, dtype=np.float64), int(max_matvecs),
                              ok)
    return X.T.copy(), ok
