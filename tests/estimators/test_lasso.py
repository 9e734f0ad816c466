"""Tests for the exact LASSO solver (``dmirl.estimators.lasso``), against scikit-learn and
against the optimality conditions written out independently of the solver."""

import warnings

import numpy as np
import pytest
import scipy.sparse
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.exceptions import ConvergenceWarning
from sklearn.linear_model import Lasso, LassoLars

from dmirl.estimators.lasso import (
    LassoConvergenceWarning,
    alpha_max,
    duality_gap,
    lasso,
    lasso_path,
)


def _problem(n, p, seed, kind="gamma", k=5, noise=0.01):
    rng = np.random.default_rng(seed)
    if kind == "gamma":
        X = rng.gamma(0.5, size=(n, p))
        X /= X.max(axis=0)
    elif kind == "uniform":
        X = rng.uniform(size=(n, p))
        X /= X.max(axis=0)
    else:
        X = rng.standard_normal((n, p))
    w = np.zeros(p)
    support = rng.choice(p, size=min(k, p), replace=False)
    w[support] = rng.uniform(1, 5, size=support.size) * rng.choice([-1, 1], support.size)
    y = X @ w + noise * rng.standard_normal(n)
    return X, y, w


def _objective(X, y, w, alpha):
    """The objective written out directly, (1 / 2n) ||y - X w||^2 + alpha ||w||_1."""
    n = X.shape[0]
    r = y - X @ w
    return r @ r / (2 * n) + alpha * np.abs(w).sum()


def _sklearn_cd(X, y, alpha):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return Lasso(alpha=alpha, fit_intercept=False, tol=1e-14, max_iter=200_000).fit(X, y).coef_


def _sklearn_lars(X, y, alpha):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)  # its degeneracy notes
        return LassoLars(alpha=alpha, fit_intercept=False, max_iter=10_000).fit(X, y).coef_


@pytest.mark.parametrize(
    "n, p, alpha_frac, seed",
    [(20, 10, 0.1, 0), (20, 50, 0.05, 1), (15, 120, 0.01, 2), (40, 40, 0.2, 3), (10, 300, 0.02, 4)],
)
def test_objective_matches_sklearn_lasso_and_lassolars(n, p, alpha_frac, seed):
    X, y, _ = _problem(n, p, seed)
    alpha = alpha_frac * np.max(np.abs(X.T @ y)) / n
    res = lasso(X, y, alpha, tol=1e-10)
    ours = _objective(X, y, res.coef, alpha)
    assert res.objective == pytest.approx(ours, rel=1e-12)
    for peer in (_sklearn_cd(X, y, alpha), _sklearn_lars(X, y, alpha)):
        theirs = _objective(X, y, peer, alpha)
        # Ours can only be lower (it is certified optimal to 1e-10).
        assert ours <= theirs * (1 + 1e-10)
        assert ours == pytest.approx(theirs, rel=1e-8)
    # Columns drawn from a continuous law are in general position: the solution
    # is unique, so the weights agree too.
    np.testing.assert_allclose(res.coef, _sklearn_lars(X, y, alpha), atol=1e-7, rtol=1e-6)


@pytest.mark.parametrize("seed", range(4))
def test_kkt_conditions_hold_on_the_output(seed):
    n, p = 25, 400
    X, y, _ = _problem(n, p, seed, kind="uniform")
    alpha = 1e-3 * np.max(np.abs(X.T @ y)) / n
    res = lasso(X, y, alpha, tol=1e-10)
    c = X.T @ (y - X @ res.coef) / n
    assert np.all(np.abs(c) <= alpha * (1 + 1e-8))
    nz = res.coef != 0
    np.testing.assert_allclose(c[nz], alpha * np.sign(res.coef[nz]), rtol=1e-7)
    np.testing.assert_array_equal(res.active, np.flatnonzero(nz))
    # With p >> n and a tiny alpha the solution interpolates with at most n columns.
    assert res.active.size <= n


@pytest.mark.parametrize("factor", [1.0, 1.5, 100.0])
def test_zero_solution_at_and_above_alpha_max(factor):
    X, y, _ = _problem(12, 60, 5)
    amax = np.max(np.abs(X.T @ y)) / 12
    assert alpha_max(X, y) == pytest.approx(amax, rel=1e-14)
    res = lasso(X, y, factor * amax)
    assert not res.coef.any()
    assert res.active.size == 0
    assert res.converged and res.duality_gap <= 1e-15 * res.objective
    assert res.objective == pytest.approx(y @ y / 24, rel=1e-14)


def test_just_below_alpha_max_one_feature_enters():
    X, y, _ = _problem(12, 60, 6)
    amax = np.max(np.abs(X.T @ y)) / 12
    res = lasso(X, y, 0.999 * amax, tol=1e-10)
    np.testing.assert_array_equal(res.active, [np.argmax(np.abs(X.T @ y))])


def test_exact_sparse_recovery_on_a_well_specified_instance():
    rng = np.random.default_rng(7)
    n, p = 60, 500
    X = rng.standard_normal((n, p))
    w_true = np.zeros(p)
    support = np.array([3, 77, 200, 451])
    w_true[support] = [2.0, -3.0, 1.5, 4.0]
    y = X @ w_true
    alpha = 1e-6
    # tol 1e-8: with noise-free y the residual is ~1e-5 and rounding in
    # r = y - X w (~eps ||y||) limits the relative gap to ~1e-10.
    res = lasso(X, y, alpha, tol=1e-8)
    np.testing.assert_array_equal(res.active, support)
    # On the support, X_S^T (y - X_S w_S) = n alpha sign(w_S): the bias is exactly
    # n alpha (X_S^T X_S)^{-1} sign(w_S), computed here by a dense solve.
    XS = X[:, support]
    expected = w_true[support] - n * alpha * np.linalg.solve(XS.T @ XS, np.sign(w_true[support]))
    np.testing.assert_allclose(res.coef[support], expected, rtol=1e-9)


def test_duality_gap_matches_textbook_dual():
    X, y, _ = _problem(15, 80, 8)
    n = 15
    alpha = 0.01
    rng = np.random.default_rng(0)
    w = rng.standard_normal(80) * (rng.uniform(size=80) < 0.2)
    primal, gap, rel = duality_gap(X, y, w, alpha)
    r = y - X @ w
    theta = r / max(1.0, np.max(np.abs(X.T @ r)) / (n * alpha))
    assert np.max(np.abs(X.T @ theta)) <= n * alpha * (1 + 1e-12)  # dual feasible
    dual = y @ theta / n - theta @ theta / (2 * n)
    assert primal == pytest.approx(_objective(X, y, w, alpha), rel=1e-13)
    assert gap == pytest.approx(primal - dual, rel=1e-9)
    assert rel == pytest.approx(gap / primal, rel=1e-13)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    # n >= 5: with 2-4 rows, max-scaled columns tie exactly (every column has a
    # 1 in one of few rows) and the path can stall; the next test pins that the
    # certificate then says so honestly.
    n=st.integers(5, 12),
    p=st.integers(1, 60),
    seed=st.integers(0, 2**31 - 1),
    frac=st.floats(1e-4, 1.2),
    kind=st.sampled_from(["gamma", "uniform", "normal"]),
    tol=st.sampled_from([1e-6, 1e-9]),
)
def test_duality_gap_is_nonnegative_and_within_tol(n, p, seed, frac, kind, tol):
    X, y, _ = _problem(n, p, seed, kind=kind)
    amax = np.max(np.abs(X.T @ y)) / n
    if amax == 0:
        return
    alpha = frac * amax
    with warnings.catch_warnings():
        warnings.simplefilter("error", LassoConvergenceWarning)
        res = lasso(X, y, alpha, tol=tol)
    assert res.converged
    assert 0.0 <= res.duality_gap
    assert res.relative_gap <= tol
    # The certificate is an upper bound on the distance to the optimum: an
    # independent solver cannot beat the objective by more than the gap.
    theirs = _objective(X, y, _sklearn_lars(X, y, alpha), alpha)
    assert res.objective - theirs <= res.duality_gap + 1e-12 * res.objective


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    n=st.integers(2, 4),
    p=st.integers(1, 300),
    seed=st.integers(0, 2**31 - 1),
    log_frac=st.floats(-5, 0.1),
    kind=st.sampled_from(["gamma", "uniform"]),
)
def test_certificate_is_honest_on_tied_tiny_problems(n, p, seed, log_frac, kind):
    X, y, _ = _problem(n, p, seed, kind=kind)
    alpha = 10**log_frac * np.max(np.abs(X.T @ y)) / n
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = lasso(X, y, alpha)
    warned = any(issubclass(w.category, LassoConvergenceWarning) for w in caught)
    assert res.duality_gap >= 0
    assert res.converged == (res.relative_gap <= 1e-6) == (not warned)
    # Whatever happened, the reported gap bounds the distance to the optimum.
    theirs = _objective(X, y, _sklearn_cd(X, y, alpha), alpha)
    assert res.objective - theirs <= res.duality_gap * (1 + 1e-9) + 1e-12 * res.objective


def test_degenerate_duplicate_columns_reach_the_optimal_objective():
    X, y, _ = _problem(10, 20, 9)
    X = np.hstack([X, X[:, :5]])  # exact duplicates: the weights are not unique
    alpha = 0.01 * np.max(np.abs(X.T @ y)) / 10
    res = lasso(X, y, alpha, tol=1e-9)
    assert res.converged
    theirs = _objective(X, y, _sklearn_cd(X, y, alpha), alpha)
    assert res.objective == pytest.approx(theirs, rel=1e-8)


def test_float32_and_sparse_inputs_give_the_float64_solution():
    X, y, _ = _problem(15, 200, 10)
    X32 = X.astype(np.float32)
    alpha = 0.01
    ref = lasso(X32.astype(np.float64), y, alpha, tol=1e-10)
    res32 = lasso(X32, y.astype(np.float32), alpha, tol=1e-10)
    np.testing.assert_allclose(res32.coef, ref.coef, atol=1e-6)
    Xs = scipy.sparse.csr_matrix(np.where(X32 > 0.3, X32, 0).astype(np.float64))
    dense = lasso(Xs.toarray(), y, alpha, tol=1e-10)
    sparse = lasso(Xs, y, alpha, tol=1e-10)
    np.testing.assert_allclose(sparse.coef, dense.coef, atol=1e-10)
    assert sparse.relative_gap <= 1e-10


def test_inputs_are_not_modified():
    X, y, _ = _problem(10, 40, 11)
    X0, y0 = X.copy(), y.copy()
    w0 = np.zeros(40)
    w0[3] = 1.0
    lasso(X, y, 0.01, coef_init=w0)
    np.testing.assert_array_equal(X, X0)
    np.testing.assert_array_equal(y, y0)
    assert w0[3] == 1.0 and np.count_nonzero(w0) == 1


def test_warm_start_reaches_the_same_solution():
    X, y, _ = _problem(20, 300, 12)
    cold = lasso(X, y, 1e-3, tol=1e-10)
    rng = np.random.default_rng(1)
    warm = lasso(X, y, 1e-3, tol=1e-10, coef_init=rng.standard_normal(300))
    np.testing.assert_allclose(warm.coef, cold.coef, atol=1e-8)


def test_lasso_path_matches_single_solves():
    X, y, _ = _problem(20, 500, 13, kind="uniform")
    amax = np.max(np.abs(X.T @ y)) / 20
    alphas = amax * np.array([1e-3, 0.5, 1e-2, 2.0, 0.1])
    path = lasso_path(X, y, alphas, tol=1e-10)
    np.testing.assert_array_equal(path.alphas, np.sort(alphas)[::-1])
    assert path.coefs.shape == (500, 5)
    assert path.converged.all() and np.all(path.relative_gaps <= 1e-10)
    for i, a in enumerate(path.alphas):
        single = lasso(X, y, a, tol=1e-10)
        np.testing.assert_allclose(path.coefs[:, i], single.coef, atol=1e-8)
        assert path.objectives[i] == pytest.approx(single.objective, rel=1e-9)
    assert not path.coefs[:, 0].any()  # 2 alpha_max


def test_warns_when_it_cannot_reach_tol():
    # A tolerance below what float64 can certify, and a single iteration.
    X, y, _ = _problem(30, 3000, 14, kind="uniform", k=30)
    with pytest.warns(LassoConvergenceWarning, match="relative duality gap"):
        res = lasso(X, y, 1e-4, max_iter=1, tol=1e-300)
    assert not res.converged and res.relative_gap > 1e-300
    assert issubclass(LassoConvergenceWarning, ConvergenceWarning)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"X": np.full((3, 4), np.nan)}, "X: 12 values are not finite"),
        ({"y": np.array([1.0, np.inf, 2.0])}, r"y: 1 values are not finite \(at 1\)"),
        ({"y": np.ones(4)}, "y: has 4 values but X has 3 rows"),
        ({"y": np.ones((3, 1))}, "y: expected a 1-D"),
        ({"X": np.ones(3)}, "X: expected a 2-D"),
        ({"alpha": -1.0}, "alpha: must be positive"),
        ({"alpha": 0.0}, "alpha: must be positive"),
        ({"alpha": np.nan}, "alpha: must be finite"),
        ({"tol": 0.0}, "tol: must be a positive number"),
        ({"max_iter": 0}, "max_iter: must be >= 1"),
        ({"coef_init": np.ones(5)}, r"coef_init: expected shape \(4,\)"),
    ],
)
def test_bad_input_raises_value_error_naming_the_argument(kwargs, match):
    args = {"X": np.ones((3, 4)), "y": np.ones(3), "alpha": 0.1}
    args.update(kwargs)
    X, y, alpha = args.pop("X"), args.pop("y"), args.pop("alpha")
    with pytest.raises(ValueError, match=match):
        lasso(X, y, alpha, **args)


def test_bad_path_alphas_raise():
    with pytest.raises(ValueError, match="alphas: must be positive"):
        lasso_path(np.ones((3, 4)), np.ones(3), [0.1, -1.0])
    with pytest.raises(ValueError, match="alphas: expected at least one"):
        lasso_path(np.ones((3, 4)), np.ones(3), [])


@pytest.mark.parametrize(
    "X, y",
    [(np.zeros((3, 4)), np.ones(3)), (np.ones((3, 4)), np.zeros(3)), (np.ones((1, 1)), np.ones(1))],
)
def test_trivial_problems(X, y):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = lasso(X, y, 0.1)
    if X.any() and y.any():  # 1 x 1: w = y / x - n alpha / x^2 = 0.9
        np.testing.assert_allclose(res.coef, [0.9])
    else:
        assert not res.coef.any()
    assert res.converged


def test_zero_column_is_never_selected():
    X, y, _ = _problem(8, 30, 15)
    X[:, 4] = 0.0
    res = lasso(X, y, 1e-4, tol=1e-9)
    assert res.coef[4] == 0.0 and res.converged


# --------------------------------------------------------------------------------------
# histogram-like data: exact duplicates and ties (the real Fig. 1d / 2c matrices)


def _histogram_problem(seed, n=5, p=4000, copies=4):
    """Few rows, max-scaled columns with quantised entries, each repeated ``copies``
    times: like the expanded terrain pool summed over a handful of trajectories
    (exact duplicate groups, many columns tied at 1 in the same row)."""
    rng = np.random.default_rng(seed)
    base = rng.choice([0, 0, 0, 0.25, 0.5, 0.75, 1.0], size=(n, p // copies))
    base = base[:, base.any(axis=0)]
    X = np.hstack([base] * copies)[:, :p]
    X = X / X.max(axis=0)
    y = -(X[:, :50] @ rng.uniform(1, 5, 50)) + rng.normal(0, 1, n)
    return X, y


@pytest.mark.parametrize("seed", [0, 1, 2, 19])
def test_histogram_like_ties_converge_in_one_working_set_iteration(seed):
    # Seed 19 stalled at the 50-iteration cap with a relative gap of 0.99 before
    # columns beyond the boundary were joined at once and copies kept out of W.
    X, y = _histogram_problem(seed)
    res = lasso(X, y, 1e-3)
    assert res.converged and res.relative_gap <= 1e-6
    assert res.n_iter <= 3
    # The certificate, recomputed independently of the solver's bookkeeping.
    obj, gap, rel = duality_gap(X, y, res.coef, 1e-3)
    assert obj == pytest.approx(_objective(X, y, res.coef, 1e-3), rel=1e-12)
    assert rel <= 1e-6


def test_duplicate_groups_give_the_lassolars_objective_of_the_collapsed_problem():
    # 20 x 600: 200 distinct max-scaled columns, each present three times.  The
    # optimum of the uncollapsed problem equals that of the collapsed one (one copy
    # per group): splitting a group's weight among its copies any way is equally
    # optimal.  LassoLars is the reference on the collapsed problem only: on the
    # uncollapsed one its path degenerates at the first tie (objective 1.92 here
    # against 0.0155).
    rng = np.random.default_rng(3)
    base = rng.gamma(0.5, size=(20, 200))
    base /= base.max(axis=0)
    X = np.hstack([base, base, base])[:, rng.permutation(600)]
    y = X[:, :8] @ rng.uniform(1, 5, 8) + 0.01 * rng.standard_normal(20)
    alpha = 1e-3
    res = lasso(X, y, alpha, tol=1e-10)
    assert res.converged
    theirs = _objective(base, y, _sklearn_lars(base, y, alpha), alpha)
    assert res.objective == pytest.approx(theirs, rel=1e-7)
    collapsed = lasso(base, y, alpha, tol=1e-10)
    assert res.objective == pytest.approx(collapsed.objective, rel=1e-8)
    assert res.objective <= _objective(X, y, _sklearn_lars(X, y, alpha), alpha)


def test_working_set_never_holds_two_copies_of_a_column():
    from dmirl.estimators.lasso import _N_ADD, _N_CHECK, _N_INIT, _solve_on, _WorkingSet

    X, y = _histogram_problem(19)
    n = X.shape[0]
    ws = _WorkingSet(X, y, X.T @ y, None, _N_INIT * n)
    _solve_on(ws, 1e-3, 1e-6, 50, _N_ADD * n, _N_CHECK)
    W = X[:, ws.idx]
    assert np.unique(W.T, axis=0).shape[0] == ws.idx.size
    # ... and the copies left out are covered by the certificate all the same.
    assert lasso(X, y, 1e-3).converged


def test_lasso_agrees_with_the_collapsed_problem_on_histogram_data():
    X, y = _histogram_problem(2, n=8, p=3000, copies=3)
    uniq, first = np.unique(X.T, axis=0, return_index=True)
    res = lasso(X, y, 1e-3, tol=1e-9)
    ref = lasso(X[:, np.sort(first)], y, 1e-3, tol=1e-9)
    assert res.converged and ref.converged
    assert res.objective == pytest.approx(ref.objective, rel=1e-7)


def test_active_gram_inverse_stays_accurate_with_nearly_dependent_columns():
    # Columns that are sparse combinations of 12 base columns plus a 1e-6
    # perturbation: many joins at squared sines far below 1e-3.  The explicit
    # inverse of the active Gram block must keep matching a fresh inverse (a
    # drifted one lets a dependent column in), and the active Gram block must stay
    # non-singular.
    from dmirl.estimators._homotopy import HomotopyPath

    for seed in range(3):
        rng = np.random.default_rng(seed)
        n = 10
        B = rng.gamma(0.5, size=(n, 12))
        C = np.zeros((12, 300))
        for j in range(300):
            C[rng.choice(12, 3, replace=False), j] = rng.uniform(0, 1, 3)
        X = np.hstack([B, B @ C + 1e-6 * rng.random((n, 300)) * rng.random(300)])
        X /= X.max(axis=0)
        y = -(X[:, :12] @ rng.uniform(1, 3, 12))
        path = HomotopyPath(X.T @ X, X.T @ y, n)
        while path.lam > 1e-3 and path.run(1e-3, 1):
            A = path.active
            GA = path.G[np.ix_(A, A)]
            assert np.abs(path.Ginv @ GA - np.eye(A.size)).max() < 1e-7
            assert np.linalg.cond(GA) < 1e12
        res = lasso(X, y, 1e-3)
        assert res.converged


def test_copies_share_the_weight_of_their_group_equally():
    # Each of 200 columns present three times (shuffled): the solution is the
    # collapsed problem's (unique there: columns in general position) with every
    # group's weight split equally among its copies, whatever the column order.
    rng = np.random.default_rng(4)
    base = rng.gamma(0.5, size=(20, 200))
    base /= base.max(axis=0)
    perm = rng.permutation(600)
    X = np.hstack([base, base, base])[:, perm]
    group = np.tile(np.arange(200), 3)[perm]
    y = base[:, :8] @ rng.uniform(1, 5, 8) + 0.01 * rng.standard_normal(20)
    res = lasso(X, y, 1e-3, tol=1e-10)
    ref = lasso(base, y, 1e-3, tol=1e-10)
    np.testing.assert_allclose(res.coef, ref.coef[group] / 3, rtol=1e-7, atol=1e-9)
    assert np.array_equal(res.active, np.flatnonzero(res.coef))
    again = lasso(X[:, ::-1], y, 1e-3, tol=1e-10)
    np.testing.assert_allclose(again.coef[::-1], res.coef, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize(
    "n, p, seed, log_frac, kind",
    [
        (2, 230, 816954898, -1.3010009158111822, "uniform"),
        (2, 161, 1323674112, -4.836385122047416, "uniform"),
        (2, 213, 1306034641, -3.6139081609660675, "gamma"),
        (2, 139, 1666710152, -0.07350403730361421, "gamma"),
        (3, 285, 1391484133, -3.6456931644058557, "uniform"),
    ],
)
def test_tied_tiny_problems_converge(n, p, seed, log_frac, kind):
    # Tied columns left beyond the boundary must join at once, or these stall with
    # relative gaps of 0.01-1.
    X, y, _ = _problem(n, p, seed, kind=kind)
    alpha = 10**log_frac * np.max(np.abs(X.T @ y)) / n
    res = lasso(X, y, alpha)
    assert res.converged
    theirs = _objective(X, y, _sklearn_cd(X, y, alpha), alpha)
    assert res.objective <= theirs * (1 + 1e-6) + 1e-12


def test_a_join_whose_gram_block_is_exactly_singular_is_skipped(monkeypatch):
    # The re-inversion of an ill-conditioned join can meet a G_AA that is singular
    # in floating point (as on Fig. 2c data): such a column must be skipped and the
    # solve still certified, not crash with LinAlgError.
    import dmirl.estimators._homotopy as H
    from dmirl.estimators import lasso

    real_inv = np.linalg.inv
    calls = {"n": 0}

    def flaky_inv(a):
        if a.shape[0] > 1 and calls["n"] == 0:
            calls["n"] += 1
            raise np.linalg.LinAlgError("Singular matrix")
        return real_inv(a)

    monkeypatch.setattr(H, "_ILL_UPDATE", 1.0)  # every join takes the re-inversion
    monkeypatch.setattr(H.np.linalg, "inv", flaky_inv)
    rng = np.random.default_rng(0)
    X = rng.random((12, 60))
    y = X[:, :4] @ np.array([1.0, -2.0, 0.5, 3.0])
    res = lasso(X, y, 1e-3, tol=1e-6)
    assert calls["n"] == 1
    assert res.converged and res.relative_gap <= 1e-6


def test_lasso_results_compare_by_identity_and_hash():
    from dmirl.estimators import lasso
    X = np.random.default_rng(0).normal(size=(8, 4))
    y = X @ np.array([1.0, 0.0, -2.0, 0.0])
    a, b = lasso(X, y, 0.01), lasso(X, y, 0.01)
    assert a == a and a != b
    assert len({a, b}) == 2
