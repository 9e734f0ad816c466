"""The shared linear algebra: numerical rank and blocked float64 products."""

import numpy as np
import pytest
import scipy.sparse as sp

from dmirl.linalg import (
    RowDesign,
    blocked_left_matmul,
    chunked_matmul,
    gram,
    numerical_rank,
    psd_solve,
    rank_tolerance,
    repeated_rows,
)


@pytest.mark.parametrize("shape", [(7, 3), (3, 7), (20, 20), (4, 9000)])
@pytest.mark.parametrize("true_rank", [0, 1, 2, 3])
def test_numerical_rank_counts_singular_values_above_the_tolerance(shape, true_rank):
    rng = np.random.default_rng(true_rank)
    r, k = shape
    M = rng.normal(size=(r, true_rank)) @ rng.normal(size=(true_rank, k))
    s = np.linalg.svd(M, compute_uv=False) if M.size else np.zeros(0)
    want = 0 if true_rank == 0 else int(np.sum(s > s[0] * rank_tolerance(shape)))
    assert numerical_rank(M) == want == true_rank
    assert numerical_rank(sp.csr_matrix(M)) == want


def test_numerical_rank_drops_directions_below_sqrt_eps():
    rng = np.random.default_rng(0)
    U, _ = np.linalg.qr(rng.normal(size=(10, 4)))
    for weak, want in ((1e-6, 4), (1e-10, 3)):
        M = U @ np.diag([1.0, 0.3, 0.1, weak])
        assert numerical_rank(M) == want
        assert numerical_rank(M.T) == want


def test_blocked_products_equal_dense_float64_products():
    rng = np.random.default_rng(2)
    Phi = rng.random((30, 9000)).astype(np.float32)
    P64 = Phi.astype(np.float64)
    L = sp.random(5, 12, density=0.5, random_state=3, format="csr")
    rows = np.sort(rng.choice(30, size=12, replace=False))
    np.testing.assert_allclose(blocked_left_matmul(L, Phi, rows=rows), L @ P64[rows],
                               rtol=1e-12, atol=1e-12)
    a = rng.normal(size=30)
    np.testing.assert_allclose(blocked_left_matmul(a[None, :], Phi)[0], P64.T @ a, rtol=1e-10)
    w = rng.normal(size=9000)
    np.testing.assert_allclose(chunked_matmul(Phi, w), P64 @ w, rtol=1e-10)
    np.testing.assert_allclose(gram(Phi), P64 @ P64.T, rtol=1e-12)


def test_psd_solve_is_the_pseudo_inverse():
    rng = np.random.default_rng(4)
    B = rng.normal(size=(6, 6))
    G = B @ B.T
    R = rng.normal(size=6)
    np.testing.assert_allclose(psd_solve(G, R), np.linalg.solve(G, R), rtol=1e-8)
    C = rng.normal(size=(6, 3))
    G_low = C @ C.T
    np.testing.assert_allclose(psd_solve(G_low, R), np.linalg.pinv(G_low) @ R, atol=1e-8)


def test_the_rank_memo_answers_only_for_the_same_matrix_bit_for_bit(monkeypatch):
    import dmirl.linalg as L

    monkeypatch.setattr(L, "_RANK_MEMO", type(L._RANK_MEMO)())
    rng = np.random.default_rng(0)
    A = rng.normal(size=(10, 20_000))
    A[9] = A[0] + A[1]  # rank 9
    evals = []
    real = np.linalg.eigvalsh
    monkeypatch.setattr(np.linalg, "eigvalsh", lambda G: (evals.append(1), real(G))[1])
    assert numerical_rank(A) == 9
    assert numerical_rank(A.copy()) == 9  # equal content: from the memo
    assert len(evals) == 1
    B = A.copy()
    B[9, -1] += 1.0  # one entry past the compared head differs: full rank, computed
    assert numerical_rank(B) == 10
    A[9, 5] += 1.0  # the memo holds a copy: changing A in place is seen
    assert numerical_rank(A) == 10
    assert len(evals) == 3
    small = rng.normal(size=(3, 4))  # too small to memoise
    numerical_rank(small)
    numerical_rank(small)
    assert len(evals) == 5


def test_a_full_rank_memo_keeps_the_matrices_of_a_cycle_it_holds(monkeypatch):
    # a trial cycling through more matrices than fit: the first ones stay and are hit
    import dmirl.linalg as L

    monkeypatch.setattr(L, "_RANK_MEMO", type(L._RANK_MEMO)())
    rng = np.random.default_rng(1)
    mats = [rng.normal(size=(8, 20_000)) for _ in range(6)]  # 1.28 MB each
    monkeypatch.setattr(L, "_RANK_MEMO_BYTES", 4 * mats[0].nbytes)  # room for 4
    evals = []
    real = np.linalg.eigvalsh
    monkeypatch.setattr(np.linalg, "eigvalsh", lambda G: (evals.append(1), real(G))[1])
    for _level in range(4):
        for A in mats:
            assert numerical_rank(A) == 8
    assert len(evals) == 6 + 3 * 2  # the first level computes all; then the 2 that did not fit
    # matrices no longer used make room again
    for A in [rng.normal(size=(8, 20_000)) for _ in range(4)]:
        for _ in range(12):
            numerical_rank(rng.normal(size=(8, 20_000)))  # lookups pass: old entries age
        numerical_rank(A)
        numerical_rank(A)
    assert len(L._RANK_MEMO) == 4
    assert not any(np.array_equal(e[0], A) for e in L._RANK_MEMO.values() for A in mats)


def test_row_design_gram_is_the_product_of_the_scaled_distinct_rows_made_once():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(6, 40))
    M = X[[0, 1, 1, 2, 3, 0, 4, 5]]
    s = rng.uniform(0.5, 2.0, size=40)
    design = RowDesign(M)
    assert all(np.array_equal(a, b) for a, b in zip(design.repeats, repeated_rows(M)))
    X = M[design.repeats[0]]
    np.testing.assert_array_equal(design.distinct, X)
    G = design.gram(s)
    np.testing.assert_allclose(G, (X / s) @ (X / s).T, rtol=1e-13)
    np.testing.assert_allclose(design.gram(), X @ X.T, rtol=1e-13)
    assert design.gram(s.copy()) is G and design.gram(np.ones(40)) is design.gram()
    d, U = design.eigh(s)
    np.testing.assert_allclose((U * d) @ U.T, G, atol=1e-12 * np.abs(G).max())
    assert numerical_rank(design.distinct, gram=design.gram()) == numerical_rank(X) == 6


def test_row_design_with_repeats_trusts_the_given_groups():
    M = np.arange(12.0).reshape(3, 4)
    design = RowDesign.with_repeats(M[[0, 0, 2]], (np.array([0, 2]), np.array([0, 0, 1]),
                                                   np.array([2, 1])))
    np.testing.assert_array_equal(design.distinct, M[[0, 2]])
    assert design.shape == (3, 4) and design.gram().shape == (2, 2)


def test_identical_rows_are_grouped_even_when_their_projections_round_apart():
    """BLAS may round the projections of two identical rows differently (by their
    position in M): a difference within rounding still groups them, and a run of
    near-equal projections of different rows is settled exactly."""
    from dmirl.linalg import _group_rows

    rng = np.random.default_rng(0)
    M = rng.normal(size=(9, 40))
    M[[4, 7]] = M[1]
    d = rng.normal(size=40)
    p, size = M @ d, np.abs(M) @ np.abs(d)
    p[7] = np.nextafter(p[7], np.inf)  # one ulp apart, as a blocked product may give
    first, inverse, counts = _group_rows(M, p, size)
    assert first.tolist() == [0, 1, 2, 3, 5, 6, 8]
    assert inverse[1] == inverse[4] == inverse[7] and counts[inverse[1]] == 3
    # two different rows whose projections tie: not merged
    q = p.copy()
    q[2] = q[3]
    first2, inverse2, _ = _group_rows(M, q, size)
    assert inverse2[2] != inverse2[3] and np.array_equal(first2, first)
    assert _group_rows(M[[0, 2, 3]], p[[0, 2, 3]], size[[0, 2, 3]]) is None
    assert repeated_rows(M)[0].tolist() == first.tolist()
