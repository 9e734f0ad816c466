"""Dense linear algebra shared by the core: rank, Gram matrices, blocked products.

One definition of the numerical rank (used by :class:`dmirl.DMIRL` for
``rank_`` and by :class:`dmirl.bounds.BoundReport`), the float64
products over large float32 feature matrices (the expanded terrain pool has
about 63,000 columns) that never copy or upcast the whole matrix, and the
single-threaded BLAS context and ``X^T v`` product of the wide solvers
(:mod:`dmirl.estimators`).
"""

from __future__ import annotations

import contextlib
import threading
from collections import OrderedDict
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

__all__ = [
    "blocked_left_matmul",
    "cholesky_if_well_conditioned",
    "chunked_matmul",
    "gram",
    "numerical_rank",
    "psd_solve",
    "rank_tolerance",
    "repeated_rows",
    "RowDesign",
    "single_threaded_blas",
    "transposed_product",
]

#: Bytes of float64 per block in the blocked products (about 16 MB).
_BLOCK_BYTES = 1 << 24


def rank_tolerance(shape: tuple) -> float:
    """Relative singular-value threshold of :func:`numerical_rank`: ``sqrt(max(r, k) eps)``."""
    return float(np.sqrt(max(shape) * np.finfo(float).eps))


#: Ranks of the last wide matrices :func:`numerical_rank` computed, keyed by
#: content (a copy of each): a figure's trial fits the same ``M`` at every
#: judge level and estimator (Fig. 1d: 24 fits, 6 distinct ``M`` of together
#: 53 MB). Bounded to ``_RANK_MEMO_BYTES`` of copies. Entries: ``[copy, rank,
#: clock of the last use]``, least recently used first. A full memo makes room
#: only by dropping entries unused for ``2 x len(memo)`` lookups, and otherwise
#: does not store: a trial that cycles through more matrices than fit (a
#: companion figure's 4 scalings x 5 prefixes) keeps the first ones and hits
#: them on every later level, where dropping the oldest would miss every time.
_RANK_MEMO: OrderedDict[int, list[Any]] = OrderedDict()
_RANK_MEMO_BYTES = 1 << 27
#: Matrices of fewer elements or a smaller side than this (their rank costs
#: about as little as the comparison), or of more than a quarter of the
#: budget, are not memoised.
_RANK_MEMO_MIN_SIZE, _RANK_MEMO_MIN_SIDE = 1 << 17, 8
_RANK_MEMO_LOCK = threading.Lock()
_rank_memo_key = 0
_rank_memo_clock = 0


def _rank_memo_lookup(A: np.ndarray) -> int | None:
    global _rank_memo_clock
    flat = A.reshape(-1)
    with _RANK_MEMO_LOCK:
        _rank_memo_clock += 1
        entries = list(_RANK_MEMO.items())
    for key, entry in entries:
        B = entry[0]
        # the head first: two different matrices of one shape differ there
        if B.shape == A.shape and np.array_equal(B.reshape(-1)[:1024], flat[:1024]) \
                and np.array_equal(B, A):
            with _RANK_MEMO_LOCK:
                if key in _RANK_MEMO:
                    _RANK_MEMO.move_to_end(key)
                    entry[2] = _rank_memo_clock
            return int(entry[1])
    return None


def _rank_memo_store(A: np.ndarray, rank: int) -> None:
    global _rank_memo_key
    with _RANK_MEMO_LOCK:
        total = sum(e[0].nbytes for e in _RANK_MEMO.values()) + A.size * 8
        while total > _RANK_MEMO_BYTES:
            oldest = next(iter(_RANK_MEMO.values()))
            if _rank_memo_clock - oldest[2] <= 2 * len(_RANK_MEMO):
                return  # full of matrices in use: keep them
            _RANK_MEMO.popitem(last=False)
            total -= oldest[0].nbytes
    copy = np.array(A, dtype=np.float64, copy=True)
    with _RANK_MEMO_LOCK:
        _rank_memo_key += 1
        _RANK_MEMO[_rank_memo_key] = [copy, rank, _rank_memo_clock]


def numerical_rank(M: Any, *, gram: np.ndarray | None = None) -> int:
    """Numerical rank of ``M``: singular values above ``sigma_max * rank_tolerance``.

    Parameters
    ----------
    M : (r, k) array or scipy.sparse matrix
    gram : (r, r) array, optional
        ``M M^T`` when already made (e.g. :meth:`RowDesign.gram`), for a wide ``M``
        (``r <= k``): then ``M`` is only read for its shape.

    Returns
    -------
    int
        The number of singular values ``sigma_i > tau sigma_max`` with ``tau =
        sqrt(max(r, k) * eps)``. The squared singular values are the eigenvalues
        of the small Gram matrix (``M M^T`` or ``M^T M``, whichever is smaller),
        O(min(r, k)^2 max(r, k)) on a single BLAS thread instead of an SVD of a
        wide M; squaring limits the resolvable relative singular values to about
        sqrt(eps), hence this tolerance (looser than numpy's ``matrix_rank``):
        directions weaker than ``tau`` times the strongest count as missing.
        Always computed, whatever the size; the rank of a large matrix equal
        (bit for bit) to one of the last few is not computed again
        (``_RANK_MEMO``: the comparison costs a few percent of the Gram product).
    """
    from threadpoolctl import threadpool_limits

    if gram is not None and 0 < M.shape[0] <= M.shape[1]:
        lam = np.linalg.eigvalsh(gram)
        if lam[-1] <= 0:
            return 0
        return int(np.sum(lam > lam[-1] * rank_tolerance(M.shape) ** 2))
    A = M.toarray() if sp.issparse(M) else np.asarray(M, dtype=np.float64)
    if A.ndim != 2 or A.size == 0:
        return 0
    memo = (A.size >= _RANK_MEMO_MIN_SIZE and min(A.shape) >= _RANK_MEMO_MIN_SIDE
            and A.size * 8 <= _RANK_MEMO_BYTES // 4)
    if memo:
        known = _rank_memo_lookup(A)
        if known is not None:
            return known
    with threadpool_limits(1):
        G = A @ A.T if A.shape[0] <= A.shape[1] else A.T @ A
        lam = np.linalg.eigvalsh(G)
    rank = 0 if lam[-1] <= 0 else int(np.sum(lam > lam[-1] * rank_tolerance(A.shape) ** 2))
    if memo:
        _rank_memo_store(A, rank)
    return rank


def chunked_matmul(A: Any, B: Any, chunk: int = 4096) -> np.ndarray:
    """``A @ B`` in float64 without a float64 copy of a wide float32 ``A`` (S, k).

    Parameters
    ----------
    A : (S, k) array, float64 or float32
    B : (k,) or (k, n) array

    Returns
    -------
    (S,) or (S, n) float64 ndarray
        Accumulated over blocks of ``chunk`` columns of ``A``.
    """
    if A.shape[1] <= chunk or A.dtype == np.float64:
        return np.asarray(A, dtype=np.float64) @ B
    out = np.zeros((A.shape[0],) + B.shape[1:])
    for j in range(0, A.shape[1], chunk):
        out += np.asarray(A[:, j:j + chunk], dtype=np.float64) @ B[j:j + chunk]
    return out


def gram(Phi: Any, chunk: int = 4096) -> np.ndarray:
    """``Phi @ Phi.T`` in float64, accumulated over column chunks.

    Parameters
    ----------
    Phi : (S, k) array, float64 or float32

    Returns
    -------
    G : (S, S) float64 ndarray
    """
    S, k = Phi.shape
    G = np.zeros((S, S))
    for j in range(0, k, chunk):
        blk = np.asarray(Phi[:, j:j + chunk], dtype=np.float64)
        G += blk @ blk.T
    return G


def blocked_left_matmul(L: np.ndarray, Phi: Any, rows: np.ndarray | None = None) -> np.ndarray:
    """``L @ Phi[rows]`` in float64, a block of columns of ``Phi`` at a time.

    Parameters
    ----------
    L : (n, m) array or scipy.sparse matrix
    Phi : (S, k) array, float64 or float32
        Only the rows ``rows`` (all when None; then ``m == S``) are read, a
        block of about 16 MB of float64 at a time, so a float32 pool is never
        copied or upcast whole.
    rows : (m,) int array, optional

    Returns
    -------
    (n, k) float64 ndarray
    """
    m = Phi.shape[0] if rows is None else len(rows)
    out = np.empty((L.shape[0], Phi.shape[1]))
    step = max(1, (_BLOCK_BYTES // 8) // max(1, m))
    for j in range(0, Phi.shape[1], step):
        blk = Phi[:, j:j + step] if rows is None else Phi[rows, j:j + step]
        out[:, j:j + step] = L @ np.asarray(blk, dtype=np.float64)
    return out


def cholesky_if_well_conditioned(G: np.ndarray) -> tuple[np.ndarray, bool] | None:
    """Cholesky factor of a symmetric PSD ``G`` if cond(G) < 1 / (S eps), else None.

    Returns
    -------
    (c, lower) as from :func:`scipy.linalg.cho_factor`, or None.
    """
    try:
        c = sla.cho_factor(G, lower=True, check_finite=False)
    except np.linalg.LinAlgError:
        return None
    d = np.diag(c[0])
    if d.min() ** 2 > d.max() ** 2 * G.shape[0] * np.finfo(float).eps:
        return c
    return None


def psd_solve(G: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``G^+ R`` for a symmetric PSD ``G`` (S, S).

    Cholesky when ``G`` is well conditioned, an eigendecomposition
    (pseudo-inverse, eigenvalues below ``S eps lambda_max`` dropped) otherwise,
    about ten times dearer.
    """
    c = cholesky_if_well_conditioned(G)
    if c is not None:
        return sla.cho_solve(c, R, check_finite=False)
    evals, evecs = np.linalg.eigh(G)
    keep = evals > evals.max() * G.shape[0] * np.finfo(float).eps
    return evecs[:, keep] @ ((evecs[:, keep].T @ R) / evals[keep])


_CONTROLLER: list[Any] = []  # the one ThreadpoolController, made on first use


def single_threaded_blas() -> contextlib.AbstractContextManager[object]:
    """Context limiting BLAS to one thread while it lasts (process-wide).

    The wide solvers' BLAS work is on tiny matrices (``r x |W|``, ``|A| x |A|``), where
    threads only add synchronisation and, on shared cores, spin between calls.
    Uses threadpoolctl, a scikit-learn dependency.

    Returns
    -------
    context manager
    """
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # pragma: no cover - scikit-learn always ships it
        return contextlib.nullcontext()
    if not _CONTROLLER:
        _CONTROLLER.append(ThreadpoolController())
    return _CONTROLLER[0].limit(limits=1, user_api="blas")


def transposed_product(X: Any, v: np.ndarray) -> np.ndarray:
    """``X^T v`` for a dense or scipy.sparse ``X``.

    Parameters
    ----------
    X : (n, p) array or scipy.sparse matrix
    v : (n,) array

    Returns
    -------
    (p,) ndarray
        Dense ``X``: a row-streaming ``einsum`` rather than BLAS ``gemv``, whose
        threads slow down many times over on shared cores while the loop does not.
    """
    if sp.issparse(X):
        return X.T @ v
    return np.einsum("ij,i->j", X, v)


def repeated_rows(M: np.ndarray, direction: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Groups of identical rows of ``M (r, k)``, or None when every row is distinct.

    A trajectory scored by several judges is a row repeated in ``M``; the closed-form
    fits, the noise estimate and the bounds' linear programs need each row once.

    Returns ``(first, inverse, counts)``: ``first (q,)`` the index of each distinct row's
    first occurrence, in order of first occurrence; ``inverse (r,)`` the group of every
    row; ``counts (q,)``. Rows are screened by their projection on a fixed random
    ``direction (k,)`` (one pass over ``M``): rows whose projections are all apart
    are distinct. BLAS may round the projections of two identical rows differently
    (by their position in ``M``), so projections within a rounding tolerance of each
    other are settled exactly, by a sort of the rows.
    """
    r = M.shape[0]
    if r < 2:
        return None
    if direction is None:
        direction = np.random.default_rng(0).standard_normal(size=int(M.shape[1]))
    return _group_rows(M, M @ direction, np.abs(M) @ np.abs(direction))


def _group_rows(M: np.ndarray, p: np.ndarray, size: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """:func:`repeated_rows` from the rows' projections ``p (r,)``, each with the size
    ``size (r,)`` of its terms (``|M| @ |direction|``), which bounds its rounding."""
    r = M.shape[0]
    order = np.argsort(p, kind="stable")
    # a dot product of k terms is exact to about k eps times the sum of its terms' sizes
    tol = 4 * M.shape[1] * np.finfo(float).eps * np.maximum(size[order][1:], size[order][:-1])
    starts = np.concatenate([[True], np.diff(p[order]) > tol])
    if starts.all():
        return None
    inverse = np.empty(r, dtype=np.int64)
    inverse[order] = np.cumsum(starts) - 1              # runs of near-equal projections
    first = np.full(int(starts.sum()), r, dtype=np.int64)
    np.minimum.at(first, inverse, np.arange(r))
    if not np.array_equal(M[first[inverse]], M):        # a run of different rows: exactly
        _, first, inverse = np.unique(M, axis=0, return_index=True, return_inverse=True)
        inverse = inverse.ravel()
    if first.size == r:
        return None
    order = np.argsort(first, kind="stable")           # groups by first occurrence
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    inverse = rank[inverse]
    return first[order], inverse, np.bincount(inverse, minlength=order.size)


class RowDesign:
    """The distinct rows of one ``M (r, k)`` and their Gram matrices, computed once.

    A fit, its rank and its bound report all work on the distinct rows of the same
    ``M`` (a trajectory scored by several judges is a repeated row, see
    :func:`repeated_rows`) and on products ``X X^T`` of those rows; with a wide ``M``
    (the expanded pool: ``k`` about 63,000) each product is the dominant cost, so this
    object makes each at most once and hands it to every consumer
    (:meth:`dmirl.DMIRL.fit`, :meth:`dmirl.DMIRLCV.fit`,
    :meth:`dmirl.bounds.BoundReport.from_fit`, their ``design=`` keyword).

    Parameters
    ----------
    M : (r, k) float64 ndarray
        Kept by reference (not copied): it must not change while the design is used.

    Use :meth:`with_repeats` when the groups are already known (from trajectory ids).

    Attributes
    ----------
    M : (r, k) ndarray
    repeats : (first (q,), inverse (r,), counts (q,)) or None
        None when every row is distinct.
    distinct : (q, k) ndarray
        The distinct rows in order of first occurrence (``M`` itself when none repeats).
    """

    def __init__(self, M: np.ndarray) -> None:
        self._set(M, repeated_rows(M))

    @classmethod
    def with_repeats(cls, M: np.ndarray,
                     repeats: tuple[np.ndarray, np.ndarray, np.ndarray] | None) -> RowDesign:
        """The design of ``M`` with its groups given, trusted, not recomputed.

        Parameters
        ----------
        M : (r, k) float64 ndarray
        repeats : (first (q,), inverse (r,), counts (q,)) or None
            Exactly what :func:`repeated_rows` returns for ``M`` (groups of identical
            rows in order of first occurrence; None when every row is distinct).

        Returns
        -------
        RowDesign
        """
        design = cls.__new__(cls)
        design._set(M, repeats)
        return design

    def _set(self, M: np.ndarray,
             repeats: tuple[np.ndarray, np.ndarray, np.ndarray] | None) -> None:
        self.M = M
        self.repeats = repeats
        self.distinct = M if repeats is None else M[repeats[0]]
        self._grams: dict[bytes | None, np.ndarray] = {}
        self._eighs: dict[bytes | None, tuple[np.ndarray, np.ndarray]] = {}

    @property
    def shape(self) -> tuple[int, int]:
        """``(r, k)`` of ``M``."""
        return (int(self.M.shape[0]), int(self.M.shape[1]))

    def gram(self, scale: np.ndarray | None = None) -> np.ndarray:
        """``X X^T`` of the distinct rows ``X = distinct / scale``, made once per ``scale``.

        Parameters
        ----------
        scale : (k,) array, optional
            A per-feature divisor (the estimators' ``scale_``); None or all ones: unscaled.

        Returns
        -------
        G : (q, q) float64 ndarray
            Read-only; shared by every caller with the same ``scale``.
        """
        s = None if scale is None else np.asarray(scale, dtype=np.float64)
        if s is not None and bool(np.all(s == 1.0)):
            s = None
        key = None if s is None else s.tobytes()
        G = self._grams.get(key)
        if G is None:
            X = self.distinct if s is None else self.distinct / s
            with single_threaded_blas():  # one BLAS-3 product: threads only contend
                G = X @ X.T
            G.setflags(write=False)
            self._grams[key] = G
        return G

    def eigh(self, scale: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The eigendecomposition of :meth:`gram`, made once per ``scale``.

        Returns
        -------
        d : (q,) ndarray
            Eigenvalues, ascending (``numpy.linalg.eigh``).
        U : (q, q) ndarray
            Orthonormal eigenvectors, column ``i`` for ``d[i]``. Both read-only.
        """
        G = self.gram(scale)
        key = None if scale is None or bool(np.all(np.asarray(scale) == 1.0)) \
            else np.asarray(scale, dtype=np.float64).tobytes()
        eig = self._eighs.get(key)
        if eig is None:
            with single_threaded_blas():
                d, U = np.linalg.eigh(G)
            d.setflags(write=False)
            U.setflags(write=False)
            eig = self._eighs[key] = (d, U)
        return eig
