"""Optional compiled kernels (numba) behind ``solve``, ``policy_values`` and occupancies.

* Deterministic MDPs: the kernel evaluates a deterministic policy exactly in
  O(S) (a functional graph: closed-form cycle values, then back-substitution
  along the trees), which makes each Howard iteration a few microseconds.
* Stochastic MDPs: inexact Howard policy iteration on a padded row layout
  (:class:`Ell`) of the transitions, with BiCGSTAB evaluations certified on
  the true residual; a batch of rewards is spread over threads (the kernels
  release the GIL).

``benchmarks/bench_core.py`` measures both paths against pymdptoolbox and a
plain value iteration (docs/performance.md). The kernels are used when numba
is installed (the ``fast`` extra) and neither ``DMIRL_NO_NUMBA`` nor its older
name ``DMIRL_PURE_NUMPY`` is set to a non-empty value other than ``0`` in the
environment when dmirl first solves; the numpy path stays the reference, and
the tests run both (``tests/test_mdp.py`` switches the compiled path off by
monkeypatching :func:`available`; CI runs the core subset a second time with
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
                            "transpose": _fast_kernels.transpose,
                            "fill_ell": _fast_kernels.fill_ell}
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

    ``ix, d: (rows, K)``: each row's first K entries (column, value), padded
    with the row's own state and value 0; ``oip (rows + 1,), oix, od``: entries
    beyond K in CSR form (empty unless some row is more than twice the mean
    row length). Within a row, entries keep the CSR order (columns sorted).
    """

    __slots__ = ("ix", "d", "oip", "oix", "od")

    def __init__(self, ix, d, oip, oix, od):
        self.ix, self.d, self.oip, self.oix, self.od = ix, d, oip, oix, od

    @property
    def arrays(self):
        """The five arrays, in the order the kernels take them."""
        return self.ix, self.d, self.oip, self.oix, self.od


def ell_from_csr(mats) -> Ell:
    """The ELL layout of A square CSR matrices ``mats[a] (S, S)``, rows interleaved.

    Output row ``s * A + a`` is row ``s`` of ``mats[a]`` (so one matrix gives
    its own layout; the A transition matrices give the state-major stack),
    padded with column ``s`` and value 0. The width K is the longest row,
    unless that is more than twice the mean length; then K is twice the mean
    and the rest goes to the overflow. Filled by a compiled kernel straight
    from the CSR arrays: no stacked copy and no O(nnz) index temporaries (at
    10^6 states those were the peak of the solve's memory).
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
    fill = _load()["fill_ell"]
    for a, m in enumerate(mats):
        fill(m.indptr, m.indices, np.ascontiguousarray(m.data, dtype=np.float64), a, A,
             *out.arrays)
    return out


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

    tie_tol = np.ascontiguousarray(tie_tol, dtype=np.float64)
    eval_tol = np.ascontiguousarray(eval_tol, dtype=np.float64)
    kernel = _load()["solve_stochastic_batch"]

    def run(lo, hi):
        kernel(*stack.arrays, S, A, RT[lo:hi], float(gamma), tie_tol[lo:hi],
               eval_tol[lo:hi], V[lo:hi], pol[lo:hi], int(max_iter), _max_matvecs(gamma),
               status[lo:hi], residual[lo:hi], gap[lo:hi])

    _over_columns(run, n, S)
    return V.T, pol.T, status, residual, gap


#: Below this many states times rewards a batch runs in the calling thread.
_THREAD_MIN_WORK = 50_000


def solver_threads() -> int:
    """Threads for a batch of rewards.

    ``DMIRL_SOLVER_THREADS`` if set; otherwise the usable cores, capped by
    ``OMP_NUM_THREADS`` when that is set (the usual knob for a process's
    thread budget on shared machines). The experiment runners give each of
    their ``--jobs`` worker processes its share of the cores
    (:func:`call_with_solver_threads`), so 2 jobs on 2 cores run 2 threads, not 4.
    """
    env = os.environ.get("DMIRL_SOLVER_THREADS", "").strip()
    if env:
        try:
            value = int(env)
        except ValueError:
            raise ValueError(f"DMIRL_SOLVER_THREADS: expected a positive integer, "
                             f"got {env!r}") from None
        if value < 1:
            raise ValueError(f"DMIRL_SOLVER_THREADS: expected a positive integer, "
                             f"got {env!r}")
        return value
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    omp = os.environ.get("OMP_NUM_THREADS", "").strip()
    if omp.isdigit() and int(omp) >= 1:
        cores = min(cores, int(omp))
    return cores


def worker_solver_threads(jobs: int) -> int:
    """A worker's share of the solver threads when ``jobs`` processes share the cores.

    ``jobs`` as joblib counts it: ``-1`` is one process per core, ``-2`` all but one.
    """
    total = solver_threads()
    jobs = int(jobs)
    if jobs < 0:
        jobs = max(1, total + 1 + jobs)
    return max(1, total // max(1, jobs))


def call_with_solver_threads(threads: int, fn, *args, **kwargs):
    """Call ``fn(*args, **kwargs)`` with ``DMIRL_SOLVER_THREADS=threads`` (for workers).

    Meant for a worker process of a pool (joblib's loky workers run one task at
    a time and are dmirl's own), so the setting is left in place for the
    worker's next task.
    """
    os.environ["DMIRL_SOLVER_THREADS"] = str(int(threads))
    return fn(*args, **kwargs)


def _over_columns(run, n: int, S: int) -> None:
    """``run(lo, hi)`` on contiguous column ranges, in threads when it pays.

    The columns of a batch are independent (each reward has its own policy),
    and the kernels release the GIL (``nogil``), so on c cores a batch of n
    rewards takes about ceil(n / c) single solves. A fresh pool per call: no
    threads outlive it (safe across fork), and its ~0.1 ms start is noise at
    the sizes where it is used.
    """
    workers = min(n, solver_threads())
    if workers <= 1 or n * S < _THREAD_MIN_WORK:
        run(0, n)
        return
    from concurrent.futures import ThreadPoolExecutor

    bounds = np.linspace(0, n, workers + 1).round().astype(int)
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(run, int(lo), int(hi))
                   for lo, hi in zip(bounds[:-1], bounds[1:]) if hi > lo]
        for f in futures:
            f.result()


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
                         max_matvecs: int, transpose: bool = False, one_norm: bool = False):
    """``(I - gamma P) X = B`` (or ``P^T``) by compiled BiCGSTAB, column by column.

    ``P`` is square (S, S) in ELL layout; with ``transpose`` its transpose is
    built once by a compiled counting sort (O(nnz)) and the same solver runs on
    it. Returns ``X (S, n)`` and ``ok (n,)``: whether each column's true
    residual reached ``||.|| <= tol[j]`` (the inf-norm, or the 1-norm with
    ``one_norm``).
    """
    S, n = B.shape
    if transpose:
        P = Ell(*_load()["transpose"](*P.arrays, S))
    BT = np.ascontiguousarray(np.asarray(B, dtype=np.float64).T)
    X = BT.copy()
    ok = np.zeros(n, dtype=np.bool_)
    tol = np.ascontiguousarray(tol, dtype=np.float64)
    kernel = _load()["evaluate_batch"]

    def run(lo, hi):
        kernel(*P.arrays, S, float(gamma), BT[lo:hi], X[lo:hi], tol[lo:hi],
               int(max_matvecs), bool(one_norm), ok[lo:hi])

    _over_columns(run, n, S)
    return X.T.copy(), ok
