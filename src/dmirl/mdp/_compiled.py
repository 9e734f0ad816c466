"""The compiled path (numba) behind ``solve``, ``policy_values`` and occupancies.

* Deterministic MDPs: the kernel evaluates a deterministic policy exactly in
  O(S) (a functional graph: closed-form cycle values, then back-substitution
  along the trees), which makes each Howard iteration a few microseconds.
* Stochastic MDPs: modified policy iteration on a padded row layout
  (:class:`Ell`) of the transitions, with evaluations certified on the true
  residual (value iteration with the value correction, or BiCGSTAB where the
  chain mixes slowly) and greedy steps that skip the states whose choice is
  known; a batch of rewards is spread over threads (:mod:`dmirl.mdp.threads`;
  the kernels release the GIL).

This module wraps the kernels of :mod:`dmirl.mdp._kernels` and, for the
stochastic policy iteration, :mod:`dmirl.mdp._policy_iteration` (imported on
first use, and only here); their product budget and certificates come from the
callers (:mod:`dmirl.mdp.bicgstab`). The kernels are used when numba is
installed (the ``fast`` extra) and neither ``DMIRL_NO_NUMBA`` nor
``DMIRL_PURE_NUMPY`` is set to a non-empty value other than ``0`` in the
environment when dmirl first solves (:func:`available`, public as
``dmirl.mdp.compiled_available``). The numpy path stays the reference, and the
tests run both (``tests/mdp/conftest.py`` switches this path off by
monkeypatching :func:`available`). ``benchmarks/bench_core.py`` measures both
(docs/performance.md).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from types import ModuleType
from typing import Any, Literal

import numpy as np

from .model import TabularMDP, cached_layout
from .threads import over_columns

__all__ = ["Ell", "available", "ell_from_csr", "policy_ell", "solve_chain_compiled",
           "solve_deterministic_compiled", "solve_stochastic_compiled", "stack_ell",
           "successor_table"]

_OFF_VARIABLES = ("DMIRL_NO_NUMBA", "DMIRL_PURE_NUMPY")

_loaded: ModuleType | Literal[False] | None = None  # the kernel module, False if unusable


def _disabled_by_env() -> bool:
    return any(os.environ.get(v, "") not in ("", "0") for v in _OFF_VARIABLES)


def available() -> bool:
    """True when the compiled kernels can be used (numba importable, not disabled)."""
    return _load() is not None


def _load() -> ModuleType | None:
    """The kernel module, or None; the environment is read on the first call only."""
    global _loaded
    if _loaded is None:
        if _disabled_by_env():
            _loaded = False
        else:
            try:
                from . import _kernels
            except ImportError:
                _loaded = False
            else:
                _loaded = _kernels
    return _loaded or None


def _kernels() -> ModuleType:
    """The kernel module, for the callers that checked :func:`available` first."""
    mod = _load()
    assert mod is not None, "the compiled path runs only when available() is True"
    return mod


def successor_table(mdp: TabularMDP) -> np.ndarray:
    """``(S, A)`` int64 successors of a deterministic MDP, state by state (cached on the MDP).

    The greedy step reads a state's A successors side by side.
    """
    return cached_layout(mdp, "successors",
                         lambda m: np.ascontiguousarray(m.next_state.T, dtype=np.int64))


def solve_deterministic_compiled(succ_of: np.ndarray, R: np.ndarray, gamma: float,
                                 max_iter: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Howard policy iteration with O(S) exact evaluation, compiled.

    Parameters
    ----------
    succ_of : (S, A) int64 array
        :func:`successor_table`.
    R : (S, n) rewards
    gamma : float
    max_iter : int
        Cap on policy evaluations per reward.

    Returns
    -------
    V : (S, n), policy : (S, n) int64, converged : (n,) bool. The policy is
    the canonical one (lowest index within ``1e-12 max|R| / (1 - gamma)`` of
    the best, as :func:`dmirl.solve` documents) and V its exact values,
    converged or not.
    """
    RT = R.T if R.shape[1] == 1 and R.dtype == np.float64 else np.ascontiguousarray(
        R.T, dtype=np.float64)
    V, pol, converged = _kernels().solve_batch(succ_of, np.ascontiguousarray(RT), float(gamma),
                                            int(max_iter))
    return V.T, pol.T, converged


class Ell:
    """A sparse matrix in padded row layout (ELL) plus a CSR overflow, for the kernels.

    ``ix, d: (rows, K)``: each row's first K entries (column, value), padded
    with the row's own state and value 0; ``oip (rows + 1,), oix, od``: entries
    beyond K in CSR form (empty unless some row is more than twice the mean
    row length). Within a row, entries keep the CSR order (columns sorted).
    """

    __slots__ = ("ix", "d", "oip", "oix", "od")

    def __init__(self, ix: np.ndarray, d: np.ndarray, oip: np.ndarray, oix: np.ndarray,
                 od: np.ndarray):
        self.ix, self.d, self.oip, self.oix, self.od = ix, d, oip, oix, od

    @property
    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The five arrays, in the order the kernels take them."""
        return self.ix, self.d, self.oip, self.oix, self.od


def ell_from_csr(mats: Sequence[Any]) -> Ell:
    """The ELL layout of A square CSR matrices ``mats[a] (S, S)``, rows interleaved.

    Output row ``s * A + a`` is row ``s`` of ``mats[a]`` (so one matrix gives
    its own layout; the A transition matrices give the state-major stack),
    padded with column ``s`` and value 0. The width K is the longest row,
    unless that is more than twice the mean length; then K is twice the mean
    and the rest goes to the overflow. Filled by a compiled kernel straight
    from the CSR arrays, so no stacked copy and no O(nnz) index temporaries
    add to the solve's peak memory.
    """
    A = len(mats)
    S = mats[0].shape[0]
    lengths = [np.diff(m.indptr).astype(np.int64) for m in mats]
    nnz = int(sum(int(n.sum()) for n in lengths))
    kmax = max(int(n.max(initial=0)) for n in lengths)
    K = max(1, min(kmax, (2 * nnz) // max(S * A, 1)))
    counts = np.zeros(S * A + 1, dtype=np.int64)
    for a, n in enumerate(lengths):
        counts[1 + a::A] = np.maximum(n - K, 0)
    oip = np.cumsum(counts)
    idx_dtype = np.int32 if S < 2**31 - 1 else np.int64
    out = Ell(np.empty((S * A, K), dtype=idx_dtype), np.empty((S * A, K)), oip,
              np.empty(int(oip[-1]), dtype=idx_dtype), np.empty(int(oip[-1])))
    fill = _kernels().fill_ell
    for a, m in enumerate(mats):
        fill(m.indptr, m.indices, np.ascontiguousarray(m.data, dtype=np.float64), a, A,
             *out.arrays)
    return out


def stack_ell(mdp: TabularMDP) -> Ell:
    """The stacked transitions, rows ordered ``s * A + a``, in ELL layout (cached on the MDP).

    The layout the compiled backup reads front to back: all of a state's
    actions are adjacent (:func:`dmirl.mdp.stacked_transitions` is
    action-major), with fixed-width rows padded by the state itself.
    """
    return cached_layout(mdp, "ell", lambda m: ell_from_csr(list(m.P)))


def solve_stochastic_compiled(stack: Ell, n_states: int, n_actions: int, R: np.ndarray,
                              gamma: float, tie_tol: np.ndarray, eval_tol: np.ndarray,
                              max_iter: int, max_matvecs: int
                              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                         np.ndarray]:
    """Modified policy iteration on the stacked transitions, compiled.

    Parameters
    ----------
    stack : Ell
        The state-major stack (row ``s * A + a``) in ELL layout, :func:`stack_ell`.
    R : (S, n) rewards
    tie_tol, eval_tol : (n,)
        Tie tolerance on Q and the certificate ``||R + gamma P_pi V - V||_inf``.
    max_iter : int
        Cap on policy-iteration steps per reward.
    max_matvecs : int
        Budget of matrix-vector products per evaluation
        (:func:`dmirl.mdp.bicgstab.max_matvecs`).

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
    tie_tol = np.ascontiguousarray(tie_tol, dtype=np.float64)
    eval_tol = np.ascontiguousarray(eval_tol, dtype=np.float64)
    from . import _policy_iteration  # numba is there: _load() succeeded for the caller

    kernel = _policy_iteration.solve_stochastic_batch

    def run(lo: int, hi: int) -> None:
        kernel(*stack.arrays, S, A, RT[lo:hi], float(gamma), tie_tol[lo:hi],
               eval_tol[lo:hi], V[lo:hi], pol[lo:hi], int(max_iter), int(max_matvecs),
               status[lo:hi], residual[lo:hi], gap[lo:hi])

    over_columns(run, n, S)
    return V.T, pol.T, status, residual, gap


def policy_ell(stack: Ell, n_states: int, n_actions: int, pol: np.ndarray) -> Ell:
    """The compact ``P_pi`` (S, S) of a deterministic policy ``pol (S,)``, from the stack."""
    S, A = int(n_states), int(n_actions)
    ix, d, oip, oix, od = stack.arrays
    K = ix.shape[1]
    out = Ell(np.empty((S, K), dtype=ix.dtype), np.empty((S, K)),
              np.empty(S + 1, dtype=np.int64), np.empty(oix.shape[0], dtype=oix.dtype),
              np.empty(oix.shape[0]))
    _kernels().policy_rows(ix, d, oip, oix, od, S, A,
                        np.ascontiguousarray(pol, dtype=np.int64), *out.arrays)
    return out


def solve_chain_compiled(P: Ell, gamma: float, B: np.ndarray, tol: np.ndarray,
                         max_matvecs: int, transpose: bool = False,
                         one_norm: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """``(I - gamma P) X = B`` (or ``P^T``) by compiled BiCGSTAB, column by column.

    ``P`` is square (S, S) in ELL layout; with ``transpose`` its transpose is
    built once by a compiled counting sort (O(nnz)) and the same solver runs on
    it. Returns ``X (S, n)`` and ``ok (n,)``: whether each column's true
    residual reached ``||.|| <= tol[j]`` (the inf-norm, or the 1-norm with
    ``one_norm``).
    """
    S, n = B.shape
    if transpose:
        P = Ell(*_kernels().transpose(*P.arrays, S))
    BT = np.ascontiguousarray(np.asarray(B, dtype=np.float64).T)
    X = BT.copy()
    ok = np.zeros(n, dtype=np.bool_)
    tol = np.ascontiguousarray(tol, dtype=np.float64)
    kernel = _kernels().evaluate_batch

    def run(lo: int, hi: int) -> None:
        kernel(*P.arrays, S, float(gamma), BT[lo:hi], X[lo:hi], tol[lo:hi],
               int(max_matvecs), bool(one_norm), ok[lo:hi])

    over_columns(run, n, S)
    return X.T.copy(), ok
