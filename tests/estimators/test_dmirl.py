import warnings

import numpy as np
import pytest
from scipy.optimize import linprog
from sklearn.model_selection import GridSearchCV, cross_val_score
from sklearn.utils.estimator_checks import check_estimator

import dmirl
from dmirl.estimators import DMIRL, DMIRLCV, RankDeficiencyWarning


def _linear_instance(seed=0, k=5, r=30, S=200, T=40, gamma=0.9):
    rng = np.random.default_rng(seed)
    Phi = rng.random((S, k))
    w = rng.normal(size=k) * 3
    trajs = rng.integers(0, S, size=(r, T))
    M = dmirl.discounted_feature_sums(trajs, Phi, gamma)
    return Phi, w, M, M @ w


@pytest.mark.parametrize("method", ["l2", "linf"])
def test_well_specified_instance_recovers_w_to_1e8(method):
    Phi, w, M, v = _linear_instance()
    est = DMIRL(method=method).fit(M, v)
    np.testing.assert_allclose(est.coef_, w, atol=1e-8)
    assert est.rank_ == 5 and est.residual_ < 1e-8


def test_recovered_reward_scores_f_one_on_a_grid():
    rng = np.random.default_rng(3)
    Phi = rng.random((100, 4))
    w = np.array([5.0, -2.0, 1.0, -4.0])
    mdp = dmirl.grid_mdp(10, 10, Phi, 0.95)
    trajs = dmirl.rollout(mdp, "random", 8, 30, rng=1)
    v = dmirl.true_scores(trajs, Phi @ w, 0.95)
    est = DMIRL().fit(dmirl.discounted_feature_sums(trajs, Phi, 0.95), v)
    assert dmirl.learning_score(mdp, Phi @ w, est.reward(Phi)) == pytest.approx(1.0)


def test_linf_residual_equals_lp_optimum_and_beats_l2():
    rng = np.random.default_rng(1)
    M = rng.random((25, 4))
    v = rng.normal(size=25)
    lin = DMIRL(method="linf").fit(M, v)
    l2 = DMIRL(method="l2").fit(M, v)
    # independent LP on (w+, w-, t) in standard non-negative form
    k = 4
    c = np.r_[np.zeros(2 * k), 1.0]
    A = np.block([[M, -M, -np.ones((25, 1))], [-M, M, -np.ones((25, 1))]])
    ref = linprog(c, A_ub=A, b_ub=np.r_[v, -v], bounds=(0, None), method="highs-ipm")
    assert lin.residual_ == pytest.approx(ref.fun, rel=1e-7)
    assert lin.residual_ <= l2.residual_ + 1e-12


def test_l2_is_minimum_norm_least_squares_when_rank_deficient():
    rng = np.random.default_rng(2)
    M = rng.random((3, 6))
    v = rng.normal(size=3)
    with pytest.warns(RankDeficiencyWarning, match="3 more trajectories"):
        est = DMIRL().fit(M, v)
    np.testing.assert_allclose(est.coef_, np.linalg.pinv(M) @ v, atol=1e-10)


def test_rank_warning_can_be_silenced():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        DMIRL(warn_rank=False).fit(np.ones((2, 3)), np.ones(2))


def test_max_column_scaling_reports_coef_in_original_units():
    Phi, w, M, v = _linear_instance(seed=4)
    Ms = M * np.array([1e3, 1, 1e-3, 1, 1])
    est = DMIRL(feature_scale="max").fit(Ms, v)
    np.testing.assert_allclose(Ms @ est.coef_, v, atol=1e-8)
    assert not np.allclose(est.scale_, 1)


def test_predict_and_reward():
    Phi, w, M, v = _linear_instance(seed=5)
    est = DMIRL().fit(M, v)
    np.testing.assert_allclose(est.predict(M), v, atol=1e-8)
    np.testing.assert_allclose(est.reward(Phi), Phi @ w, atol=1e-8)
    with pytest.raises(ValueError, match="fitted with 5"):
        est.reward(Phi[:, :3])


def _cv_r2_by_hand(M, v, name, values, make, folds=4):
    """Mean R^2 over `folds` contiguous folds (scikit-learn's KFold without shuffling)."""
    edges = np.concatenate([[0], np.cumsum([len(v) // folds + (i < len(v) % folds)
                                            for i in range(folds)])])
    out = {}
    for val in values:
        r2 = []
        for i in range(folds):
            test = np.arange(edges[i], edges[i + 1])
            train = np.setdiff1d(np.arange(len(v)), test)
            pred = make(**{name: val}).fit(M[train], v[train]).predict(M[test])
            resid = np.sum((v[test] - pred) ** 2)
            r2.append(1 - resid / np.sum((v[test] - v[test].mean()) ** 2))
        out[val] = float(np.mean(r2))
    return out


def test_works_in_grid_search_and_cross_validation():
    Phi, w, M, v = _linear_instance(seed=6, r=40)
    v = v + np.random.default_rng(0).normal(scale=0.1, size=40)
    gs = GridSearchCV(DMIRL(), {"method": ["l2", "linf"]}, cv=4).fit(M, v)
    by_hand = _cv_r2_by_hand(M, v, "method", ["l2", "linf"], DMIRL)
    best = max(by_hand, key=by_hand.get)
    assert gs.best_params_ == {"method": best}
    assert gs.best_score_ == pytest.approx(by_hand[best], rel=1e-9)
    scores = cross_val_score(DMIRL(method="linf"), M, v, cv=5)
    assert np.all(scores > 0.9)


def test_passes_scikit_learn_estimator_checks():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RankDeficiencyWarning)
        check_estimator(DMIRL())
        check_estimator(DMIRL(method="linf"))


def test_bad_input_is_named_and_not_mutated():
    M = np.ones((4, 2))
    v = np.arange(4.0)
    M0, v0 = M.copy(), v.copy()
    with pytest.raises(ValueError, match="scores: got 3 scores for 4 trajectories"):
        DMIRL().fit(M, v[:3])
    with pytest.raises(ValueError, match=r"scores: 1 value is not finite \(NaN or inf\)"):
        DMIRL().fit(M, np.array([0, 1, np.nan, 2]))
    with pytest.raises(ValueError, match="M: 1 value is not finite"):
        DMIRL().fit(np.array([[1, np.inf], [0, 1]]), np.ones(2))
    with pytest.raises(ValueError, match="method"):
        DMIRL(method="l1").fit(M, v)
    with pytest.raises(ValueError, match="alpha"):
        DMIRL(method="lasso", alpha=-1).fit(M, v)
    DMIRL(warn_rank=False).fit(M, v)
    np.testing.assert_array_equal(M, M0)
    np.testing.assert_array_equal(v, v0)


def _sparse_instance(seed=0, r=30, k=400, support=(3, 17, 250)):
    rng = np.random.default_rng(seed)
    S = 300
    Phi = rng.random((S, k))
    w = np.zeros(k)
    w[list(support)] = [6.0, -4.0, 3.0]
    trajs = rng.integers(0, S, size=(r, 30))
    M = dmirl.discounted_feature_sums(trajs, Phi, 0.9)
    return M, M @ w, w


def test_lasso_zeroes_irrelevant_features_on_a_sparse_instance():
    M, v, w = _sparse_instance()
    est = DMIRL(method="lasso", alpha=1e-2).fit(M, v)
    support = np.flatnonzero(w)
    off = np.setdiff1d(np.arange(w.size), support)
    assert np.all(est.coef_[support] != 0)
    # the optimality (KKT) conditions in the scaled space the estimator solves:
    # |x_j . r| / n <= alpha on zero weights, = alpha * sign(c_j) on the others
    X = M / est.scale_
    c = est.coef_ * est.scale_
    grad = X.T @ (v - X @ c) / len(v)
    nz = c != 0
    assert np.all(np.abs(grad[~nz]) <= 1e-2 * (1 + 1e-6))
    np.testing.assert_allclose(grad[nz], 1e-2 * np.sign(c[nz]), rtol=1e-4, atol=1e-8)
    assert np.abs(est.coef_[off]).sum() < 0.05 * np.abs(w).sum()
    assert est.duality_gap_ <= 1e-6


def test_lasso_objective_matches_scikit_learn_lasso_lars():
    from sklearn.linear_model import LassoLars

    M, v, _ = _sparse_instance(seed=1)
    scale = np.abs(M).max(axis=0)
    est = DMIRL(method="lasso", alpha=1e-3).fit(M, v)
    ref = LassoLars(alpha=1e-3, fit_intercept=False).fit(M / scale, v)

    def objective(c):  # in the scaled space the estimator solves
        return 0.5 / len(v) * np.sum((v - (M / scale) @ c) ** 2) + 1e-3 * np.abs(c).sum()

    assert objective(est.coef_ * scale) == pytest.approx(objective(ref.coef_), rel=1e-6)


def test_alpha_is_tunable_by_grid_search_on_scores():
    M, v, _ = _sparse_instance(seed=2, r=40)
    v = v + np.random.default_rng(0).normal(scale=0.5, size=v.size)
    gs = GridSearchCV(DMIRL(method="lasso"), {"alpha": [1e-3, 1e-2, 1e-1]}, cv=4).fit(M, v)
    by_hand = _cv_r2_by_hand(M, v, "alpha", [1e-3, 1e-2, 1e-1],
                             lambda alpha: DMIRL(method="lasso", alpha=alpha))
    best = max(by_hand, key=by_hand.get)
    assert gs.best_params_ == {"alpha": best}
    assert gs.best_score_ == pytest.approx(by_hand[best], rel=1e-6)


def test_lasso_passes_scikit_learn_estimator_checks():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_estimator(DMIRL(method="lasso", alpha=1e-2))


@pytest.mark.parametrize("shape, rank", [((30, 500), 30), ((30, 500), 7), ((200, 6), 4),
                                         ((5, 5), 5)])
def test_rank_matches_numpy_matrix_rank(shape, rank):
    from dmirl.linalg import numerical_rank

    rng = np.random.default_rng(rank)
    r, k = shape
    M = rng.normal(size=(r, rank)) @ rng.normal(size=(rank, k))
    sv = np.linalg.svd(M, compute_uv=False)
    tol = sv[0] * np.sqrt(max(M.shape) * np.finfo(float).eps)
    assert numerical_rank(M) == np.linalg.matrix_rank(M, tol=tol) == rank


def test_rank_counts_a_nearly_dependent_direction_as_missing():
    from dmirl.linalg import numerical_rank

    rng = np.random.default_rng(0)
    M = rng.normal(size=(40, 4))
    M[:, 3] = M[:, 2] + 1e-9 * rng.normal(size=40)
    assert numerical_rank(M) == 3
    M[:, 3] = M[:, 2] + 1e-3 * rng.normal(size=40)
    assert numerical_rank(M) == 4


def test_lasso_ignores_all_zero_columns_exactly():
    M, v, _ = _sparse_instance(seed=3, k=120, support=(3, 17, 100))
    padded = np.zeros((M.shape[0], 300))
    cols = np.arange(0, 300, 2)[:120]
    padded[:, cols] = M
    a = DMIRL(method="lasso", alpha=1e-2).fit(M, v)
    b = DMIRL(method="lasso", alpha=1e-2).fit(padded, v)
    np.testing.assert_allclose(b.coef_[cols], a.coef_, atol=1e-10)
    assert np.all(np.delete(b.coef_, cols) == 0)


def test_lasso_warm_start_reaches_the_same_optimum():
    M, v, _ = _sparse_instance(seed=4)
    cold = DMIRL(method="lasso", alpha=1e-3).fit(M, v)
    warm = DMIRL(method="lasso", alpha=1e-3, warm_start=True).fit(M[:12], v[:12])
    warm.fit(M, v)
    assert warm.converged_ and cold.converged_
    np.testing.assert_allclose(warm.coef_, cold.coef_, atol=1e-6)


# -- ridge, elastic net, alpha by cross-validation ------------------------------------


def _wide_instance(seed=7, r=30, k=600):
    rng = np.random.default_rng(seed)
    Phi = rng.random((200, k))
    trajs = rng.integers(0, 200, size=(r, 30))
    M = dmirl.discounted_feature_sums(trajs, Phi, 0.9)
    w = np.zeros(k)
    w[[1, 20, k - 1]] = [4.0, -3.0, 2.0]
    return Phi, M, M @ w + rng.normal(scale=0.5, size=r)


def test_ridge_equals_scikit_learn_ridge_in_its_scaling():
    from sklearn.linear_model import Ridge

    _, M, v = _wide_instance()
    est = DMIRL(method="ridge", alpha=0.05).fit(M, v)
    peer = Ridge(alpha=M.shape[0] * 0.05, fit_intercept=False, solver="svd").fit(M, v)
    np.testing.assert_allclose(est.coef_, peer.coef_, rtol=1e-7, atol=1e-12)


def test_enet_equals_scikit_learn_elastic_net_and_is_certified():
    from sklearn.linear_model import ElasticNet

    _, M, v = _wide_instance(k=150)
    est = DMIRL(method="enet", alpha=0.05, l1_ratio=0.7, tol=1e-10).fit(M, v)
    peer = ElasticNet(alpha=0.05, l1_ratio=0.7, fit_intercept=False, tol=1e-14,
                      max_iter=500000).fit(M, v)
    np.testing.assert_allclose(est.coef_, peer.coef_, atol=1e-7)
    assert est.converged_ and est.duality_gap_ <= 1e-10


@pytest.mark.parametrize("est", [DMIRL(method="ridge", alpha=0.1),
                                 DMIRL(method="enet", alpha=0.01),
                                 DMIRLCV(method="ridge", alphas=5),
                                 DMIRLCV(method="lasso", alphas=4, cv=3)])
def test_new_estimators_pass_scikit_learn_estimator_checks(est):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_estimator(est)


def test_ridge_leave_one_out_equals_brute_force_refits():
    _, M, v = _wide_instance(k=80)
    cv = DMIRLCV(method="ridge", alphas=[10.0, 1.0, 0.1, 0.01]).fit(M, v)
    brute = []
    for a in cv.alphas_:
        err = [v[i] - DMIRL(method="ridge", alpha=a).fit(np.delete(M, i, 0),
                                                          np.delete(v, i)).predict(M[[i]])[0]
               for i in range(M.shape[0])]
        brute.append(np.mean(np.square(err)))
    # DMIRL refits on r - 1 rows use r - 1 in the loss scaling; LOO uses the same alpha
    # on the hat matrix of r rows: compare with the ridge on the unnormalised loss
    from sklearn.linear_model import Ridge
    r = M.shape[0]
    peer = [np.mean([(v[i] - Ridge(alpha=r * a, fit_intercept=False, solver="svd")
                      .fit(np.delete(M, i, 0), np.delete(v, i)).predict(M[[i]])[0]) ** 2
                     for i in range(r)]) for a in cv.alphas_]
    np.testing.assert_allclose(cv.cv_mse_, peer, rtol=1e-6)
    assert np.all(np.isfinite(brute))
    assert cv.alpha_ == cv.alphas_[int(np.argmin(peer))]
    np.testing.assert_allclose(cv.coef_, DMIRL(method="ridge", alpha=cv.alpha_).fit(M, v).coef_)


def test_lasso_cv_matches_grid_search_with_the_same_folds():
    from sklearn.model_selection import KFold

    _, M, v = _wide_instance(k=120)
    alphas = [1.0, 0.3, 0.1, 0.03]
    cv = DMIRLCV(method="lasso", alphas=alphas, cv=4, feature_scale="none").fit(M, v)
    gs = GridSearchCV(DMIRL(method="lasso", feature_scale="none"), {"alpha": alphas},
                      cv=KFold(4), scoring="neg_mean_squared_error").fit(M, v)
    # equal folds of 30 / 4: the fold-averaged MSE equals the pooled one up to weights
    assert cv.alpha_ == gs.best_params_["alpha"]
    ref = DMIRL(method="lasso", alpha=cv.alpha_, feature_scale="none").fit(M, v)
    np.testing.assert_allclose(cv.coef_, ref.coef_, atol=1e-8)


def _largest_fold_alpha_max(M, v, folds):
    """max over the training folds of ||M_train^T v_train||_inf / r_train, by hand."""
    from sklearn.model_selection import KFold

    return max(float(np.abs(M[tr].T @ v[tr]).max()) / tr.size
               for tr, _ in KFold(folds).split(M))


def test_cv_ties_go_to_the_larger_alpha():
    # Above alpha_max of every training fold the lasso zeroes every weight: the
    # held-out predictions are all 0, so the CV errors of such alphas tie exactly.
    _, M, v = _wide_instance(k=120)
    amax = _largest_fold_alpha_max(M, v, 3)
    tied = [2.0 * amax, 4.0 * amax, 3.0 * amax]
    cv = DMIRLCV(method="lasso", alphas=tied, cv=3, feature_scale="none").fit(M, v)
    assert cv.cv_mse_[0] == cv.cv_mse_[1] == cv.cv_mse_[2]
    assert cv.cv_mse_[0] == pytest.approx(np.mean(v ** 2), rel=1e-12)
    assert cv.alpha_ == 4.0 * amax
    assert not np.any(cv.coef_)
    # a strictly better alpha still wins over the tied ones
    cv = DMIRLCV(method="lasso", alphas=tied + [0.01 * amax], cv=3,
                 feature_scale="none").fit(M, v)
    assert cv.cv_mse_[-1] < cv.cv_mse_[0] and cv.alpha_ == 0.01 * amax


def test_cv_uses_the_feature_scale_and_reports_original_units():
    Phi, M, v = _wide_instance(k=100)
    from dmirl.scaling import feature_scale
    s = feature_scale(Phi, "std")
    cv = DMIRLCV(method="ridge", feature_scale=s).fit(M, v)
    u = DMIRL(method="ridge", alpha=cv.alpha_, feature_scale="none").fit(M / s, v).coef_
    np.testing.assert_allclose(cv.coef_, u / s, rtol=1e-8)
    np.testing.assert_allclose(cv.reward(Phi), Phi @ cv.coef_)


# -- one rule for M and the scores, short messages ----------------------------------


@pytest.mark.parametrize("X, kind, pattern", [
    (np.arange(5.0), ValueError, r"M: expected a 2-D array \(r trajectories, k features\), "
                                 r"got shape \(5,\)"),
    (np.ones((3, 2)) * 1j, ValueError, r"M: Complex data not supported \(dtype complex128, "
                                       r"shape \(3, 2\)\)"),
    (np.array([["1.5", "2"], ["3", "4"], ["5", "6"]]), TypeError,
     r"M: expected numeric values, got dtype <U3 \(shape \(3, 2\)\)"),
    (np.array([[1.0, "2"], [3, 4], [5, 6]], dtype=object), TypeError,
     "M: expected numeric values, found strings"),
])
def test_bad_M_gets_one_short_line_naming_argument_and_shape(X, kind, pattern):
    with pytest.raises(kind, match=pattern) as exc:
        DMIRL().fit(X, np.ones(X.shape[0]))
    msg = str(exc.value)
    assert "\n" not in msg and len(msg) < 200 and "array=" not in msg


def test_bad_scores_and_predict_input_follow_the_same_rule():
    M = np.random.default_rng(0).random((4, 2))
    with pytest.raises(TypeError, match="scores: expected numeric values"):
        DMIRL().fit(M, np.array(["1", "2", "3", "4"]))
    with pytest.raises(ValueError, match="scores: Complex data"):
        DMIRL().fit(M, np.ones(4) * 1j)
    est = DMIRL(warn_rank=False).fit(M, np.arange(4.0))
    with pytest.raises(ValueError, match=r"M: expected a 2-D array .* got shape \(2,\)"):
        est.predict(np.ones(2))
    # numbers stored as objects stay accepted, as scikit-learn does
    np.testing.assert_allclose(DMIRL().fit(M.astype(object), np.arange(4.0)).coef_, est.coef_)


@pytest.mark.parametrize("method, extra", [("lasso", {}), ("enet", {"l1_ratio": 0.5})])
def test_alpha_above_the_largest_useful_one_warns_with_that_alpha(method, extra):
    from dmirl.estimators import ZeroWeightsWarning

    _, M, v = _wide_instance(k=50)
    scale = np.abs(M).max(axis=0)
    l1 = extra.get("l1_ratio", 1.0)
    amax = np.abs((M / scale).T @ v).max() / M.shape[0] / l1
    with pytest.warns(ZeroWeightsWarning, match=f"largest useful alpha .* = {amax:.4g}"):
        est = DMIRL(method=method, alpha=1.01 * amax, feature_scale="max", **extra).fit(M, v)
    assert not est.coef_.any()
    with warnings.catch_warnings():
        warnings.simplefilter("error", ZeroWeightsWarning)
        est = DMIRL(method=method, alpha=0.9 * amax, feature_scale="max", **extra).fit(M, v)
    assert est.coef_.any()


def test_penalised_methods_refuse_alpha_zero_and_say_why():
    M, v = np.ones((3, 2)), np.ones(3)
    for method in ("lasso", "ridge", "enet"):
        with pytest.raises(ValueError, match="alpha: must be > 0 .* use method='l2'"):
            DMIRL(method=method, alpha=0).fit(M, v)
    with pytest.raises(ValueError, match=r"l1_ratio: must be a number in \[0, 1\)"):
        DMIRL(method="enet", l1_ratio=1.0).fit(M, v)


@pytest.mark.parametrize("wide", [False, True], ids=["tall", "wide"])
def test_repeated_trajectories_collapse_to_the_same_fit(wide):
    # a judge study: each trajectory scored by several judges, so rows of M repeat;
    # the collapsed solve must give what the solve on every row gives
    rng = np.random.default_rng(3)
    q, k = (12, 5) if not wide else (8, 40)
    Mq = rng.normal(size=(q, k))
    reps = rng.integers(1, 5, size=q)
    idx = rng.permutation(np.repeat(np.arange(q), reps))
    M = Mq[idx]
    v = rng.normal(size=M.shape[0])
    from dmirl.estimators.dmirl import _chebyshev_fit, _min_norm_lstsq
    from dmirl.estimators.enet import ridge_dual
    from dmirl.linalg import repeated_rows as _repeated_rows

    assert _repeated_rows(M) is not None
    l2 = DMIRL(method="l2", warn_rank=False).fit(M, v)
    np.testing.assert_allclose(l2.coef_, _min_norm_lstsq(M, v), rtol=1e-9, atol=1e-12)
    assert l2.rank_ == np.linalg.matrix_rank(M)
    ridge = DMIRL(method="ridge", alpha=0.3).fit(M, v)
    np.testing.assert_allclose(ridge.coef_, ridge_dual(M, v, 0.3), rtol=1e-9, atol=1e-12)
    linf = DMIRL(method="linf", warn_rank=False).fit(M, v)
    best = np.abs(M @ _chebyshev_fit(M, v) - v).max()
    assert linf.residual_ == pytest.approx(best, rel=1e-7, abs=1e-10)
    assert linf.rank_ == np.linalg.matrix_rank(M)


def test_rows_equal_under_the_projection_but_different_are_not_merged():
    from dmirl.linalg import repeated_rows as _repeated_rows

    M = np.array([[1.0, 2.0], [1.0, 2.0], [3.0, 4.0]])
    first, inverse, counts = _repeated_rows(M)
    assert first.tolist() == [0, 2] and inverse.tolist() == [0, 0, 1]
    assert counts.tolist() == [2, 1]
    assert _repeated_rows(np.eye(3)) is None
    # different rows with the same projection are told apart exactly
    g = np.array([1.0, 1.0])
    A = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]])   # all three project to 1
    first, inverse, counts = _repeated_rows(A, direction=g)
    assert first.tolist() == [0, 1] and inverse.tolist() == [0, 1, 0]
    assert _repeated_rows(A[:2], direction=g) is None


def test_large_wide_min_norm_solve_by_the_gram_matrix_matches_the_qr(monkeypatch):
    # the Gram path (large k r^2) against the QR path, on an ill-conditioned wide M with
    # an inconsistent right-hand side in the directions kept
    from dmirl.estimators import dmirl as D

    rng = np.random.default_rng(8)
    r, k = 40, 600
    U, _ = np.linalg.qr(rng.normal(size=(r, r)))
    V, _ = np.linalg.qr(rng.normal(size=(k, r)))
    s = np.logspace(0, -5, r)
    M = (U * s) @ V.T
    v = rng.normal(size=r)
    qr = D._min_norm_lstsq(M, v)
    monkeypatch.setattr(D, "_QR_WORK", 0)
    gram = D._min_norm_lstsq(M, v)
    np.testing.assert_allclose(gram, qr, rtol=1e-8, atol=1e-8 * np.abs(qr).max())
    np.testing.assert_allclose(gram, np.linalg.pinv(M) @ v, rtol=1e-7,
                               atol=1e-8 * np.abs(qr).max())
    # a direction below the rank tolerance carries no weight
    s2 = s.copy()
    s2[-1] = 1e-9
    M2 = (U * s2) @ V.T
    w = D._min_norm_lstsq(M2, v)
    assert abs(V[:, -1] @ w) < 1e-6 * np.abs(w).max()


def test_cv_leaves_a_trajectory_scored_several_times_out_whole():
    # leave-one-trajectory-out by brute force: refit without every score of trajectory i
    from sklearn.model_selection import GroupKFold

    from dmirl.estimators.enet import ridge_dual

    rng = np.random.default_rng(9)
    q, k = 9, 30
    Mq = rng.normal(size=(q, k))
    reps = np.array([1, 3, 2, 1, 4, 2, 1, 3, 2])
    groups = np.repeat(np.arange(q), reps)
    M, v = Mq[groups], rng.normal(size=groups.size)
    alphas = np.array([3.0, 0.3, 0.03])
    cv = DMIRLCV("ridge", alphas=alphas, feature_scale="none").fit(M, v)
    # as for leave-one-out: the same penalty r * alpha on the unnormalised loss
    from sklearn.linear_model import Ridge

    r = v.size
    brute = []
    for a in np.sort(alphas)[::-1]:
        err = 0.0
        for i in range(q):
            out = groups == i
            w = Ridge(alpha=r * a, fit_intercept=False, solver="svd").fit(
                M[~out], v[~out]).coef_
            err += ((M[out] @ w - v[out]) ** 2).sum()
        brute.append(err / r)
    np.testing.assert_allclose(cv.cv_mse_, brute, rtol=1e-8)
    # k folds keep a trajectory's scores together
    cv5 = DMIRLCV("ridge", alphas=alphas, cv=3, feature_scale="none").fit(M, v)
    brute = []
    for a in np.sort(alphas)[::-1]:
        err = 0.0
        for train, test in GroupKFold(3).split(M, groups=groups):
            w = ridge_dual(M[train], v[train], a)
            err += ((M[test] @ w - v[test]) ** 2).sum()
        brute.append(err / v.size)
    np.testing.assert_allclose(cv5.cv_mse_, brute, rtol=1e-8)


def _wide_repeated(seed=0, q=12, k=300, reps=40):
    """A wide M (reps rows of q distinct ones, k features) and noisy scores."""
    rng = np.random.default_rng(seed)
    X = rng.random((q, k))
    ids = np.concatenate([np.arange(q), rng.integers(0, q, size=reps - q)])
    M = X[ids]
    v = M @ rng.normal(size=k) + 0.1 * rng.standard_normal(reps)
    return M, v, rng.uniform(0.5, 2.0, size=k)


@pytest.mark.parametrize("method", ["l2", "ridge", "linf"])
@pytest.mark.parametrize("repeats", [True, False])
@pytest.mark.parametrize("via_gram", [True, False])
def test_fit_with_a_shared_design_equals_the_fit_without(method, repeats, via_gram,
                                                          monkeypatch):
    """RowDesign's Gram matrix (scaled, weighted by the repeats) stands in for the ones
    the fit makes itself: the same weights, rank and residual to rounding."""
    import dmirl.estimators.dmirl as module
    from dmirl.linalg import RowDesign
    if via_gram:  # the minimum-norm solve through the Gram matrix, as on a large pool
        monkeypatch.setattr(module, "_QR_WORK", 0)
    M, v, s = _wide_repeated()
    if not repeats:
        M, v = M[:12], v[:12]
    kw = dict(method=method, feature_scale=s, warn_rank=False, alpha=0.01)
    plain = DMIRL(**kw).fit(M, v)
    design = RowDesign(M)
    shared = DMIRL(**kw).fit(M, v, design=design)
    assert (design.repeats is not None) == repeats and design._grams
    np.testing.assert_allclose(shared.coef_, plain.coef_, rtol=1e-10,
                               atol=1e-10 * np.abs(plain.coef_).max())
    assert shared.rank_ == plain.rank_ == 12
    assert shared.residual_ == pytest.approx(plain.residual_, rel=1e-10, abs=1e-12)


@pytest.mark.parametrize("repeats", [True, False])
def test_cv_with_a_shared_design_equals_the_cv_without(repeats):
    from dmirl.linalg import RowDesign
    M, v, s = _wide_repeated(seed=1)
    if not repeats:
        M, v = M[:12], v[:12]
    plain = DMIRLCV(method="ridge", feature_scale=s).fit(M, v)
    shared = DMIRLCV(method="ridge", feature_scale=s).fit(M, v, design=RowDesign(M))
    np.testing.assert_allclose(shared.cv_mse_, plain.cv_mse_, rtol=1e-10)
    np.testing.assert_allclose(shared.alphas_, plain.alphas_, rtol=1e-10)
    assert shared.alpha_ == pytest.approx(plain.alpha_, rel=1e-10)
    np.testing.assert_allclose(shared.coef_, plain.coef_, rtol=1e-10,
                               atol=1e-10 * np.abs(plain.coef_).max())


def test_a_design_of_another_m_is_refused():
    from dmirl.linalg import RowDesign
    M, v, _ = _wide_repeated()
    with pytest.raises(ValueError, match="design: made for M of shape"):
        DMIRL().fit(M, v, design=RowDesign(M[:20]))
    with pytest.raises(TypeError, match="design: expected a dmirl.linalg.RowDesign"):
        DMIRLCV().fit(M, v, design=M)
