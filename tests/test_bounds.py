"""Tests of dmirl.bounds: the LP of Theorem 1, the bounds of Theorems 1-2, BoundReport."""

import itertools
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull, Delaunay

from dmirl import (
    DMIRL,
    SyntheticJudge,
    discounted_feature_sums,
    feature_expectations,
    grid_mdp,
    random_mdp,
    random_policy,
    rollout,
    solve,
)
from dmirl.bounds import (
    BoundReport,
    Representation,
    alpha,
    estimate_delta,
    evaluation_bound,
    in_convex_hull,
    propose_policies,
    representation_cost,
    representation_weights,
    suboptimality_bound,
)

FAST = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.too_slow])
SLOW = settings(max_examples=2500, deadline=None,
                suppress_health_check=[HealthCheck.too_slow])

# --------------------------------------------------------------------------
# independent computations


def brute_force_alpha(M, p, signed):
    """min sum |a| over basic solutions: every optimum of an LP is attained at a
    vertex, i.e. at a representation using linearly independent rows."""
    r, k = M.shape
    best = np.inf
    for size in range(1, min(r, k) + 1):
        for rows in itertools.combinations(range(r), size):
            sub = M[list(rows)].T  # (k, size)
            if np.linalg.matrix_rank(sub) < size:
                continue
            a, *_ = np.linalg.lstsq(sub, p, rcond=None)
            if np.abs(sub @ a - p).max() > 1e-9 * max(1, np.abs(p).max()):
                continue
            if not signed and np.any(a < -1e-12):
                continue
            best = min(best, np.abs(a).sum())
    if np.allclose(p, 0):
        best = 0.0
    return best


def chebyshev_residual_brute(M, v, trials=2000, rng=0):
    """Residual of random perturbations around the l2 fit: none may beat linf."""
    rng = np.random.default_rng(rng)
    w0 = np.linalg.lstsq(M, v, rcond=None)[0]
    ws = w0 + rng.normal(scale=0.3, size=(trials, M.shape[1]))
    return np.abs(ws @ M.T - v).max(axis=1).min()


# --------------------------------------------------------------------------
# alpha and the hull


def test_alpha_of_a_row_is_at_most_one_and_weights_reproduce_p():
    M = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    for sign_constrained in (True, False):
        a, w = representation_weights(M, np.array([1.0, 1.0]),
                                      nonnegative_features=sign_constrained)
        assert a == pytest.approx(1.0)
        np.testing.assert_allclose(M.T @ w, [1.0, 1.0], atol=1e-12)
    assert representation_cost(M, np.array([2.0, 0.5]), nonnegative_features=True) == pytest.approx(2.0)


@pytest.mark.parametrize("p, reachable", [([1.0, 2.0], True), ([0.0, 0.0], True),
                                          ([1.0, -3.0], False)])
def test_representation_weights_has_one_shape_and_its_cost_is_the_weights_sum(p, reachable):
    M = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    rep = representation_weights(M, np.array(p), nonnegative_features=True)
    assert isinstance(rep, Representation) and len(rep) == 2
    assert rep.cost == representation_cost(M, np.array(p), nonnegative_features=True)
    if reachable:
        assert rep.weights.shape == (3,) and np.all(rep.weights >= -1e-12)
        np.testing.assert_allclose(M.T @ rep.weights, p, atol=1e-12)
        assert rep.cost == pytest.approx(np.abs(rep.weights).sum(), abs=1e-12)
    else:
        assert rep.cost == np.inf and rep.weights is None


def test_alpha_is_a_deprecated_alias_with_its_old_return_shapes():
    M = np.array([[1.0, 0.0], [1.0, 1.0]])
    p = np.array([0.0, 1.0])
    with pytest.warns(FutureWarning, match="representation_cost"):
        a = alpha(M, p)
    assert a == representation_cost(M, p)
    with pytest.warns(FutureWarning, match="representation_weights"):
        a, w = alpha(M, p, return_weights=True, nonnegative_features=False)
    want = representation_weights(M, p)
    assert a == want.cost
    np.testing.assert_array_equal(w, want.weights)
    with pytest.warns(FutureWarning):
        assert alpha(M, p, True, True) == (np.inf, None)


@pytest.mark.parametrize("seed", range(40))
def test_alpha_equals_vertex_enumeration(seed):
    rng = np.random.default_rng(seed)
    r, k = rng.integers(1, 6), rng.integers(1, 4)
    signed = bool(seed % 2)
    M = rng.random((r, k)) if not signed else rng.normal(size=(r, k))
    beta = rng.random(r) * (rng.random(r) < 0.6)
    p = M.T @ (beta if not signed else beta * rng.choice([-1, 1], size=r))
    got = representation_cost(M, p, nonnegative_features=not signed)
    want = brute_force_alpha(M, p, signed)
    assert got == pytest.approx(want, rel=1e-7, abs=1e-9)


def test_alpha_is_inf_outside_the_cone_and_outside_the_row_space():
    M = np.array([[1.0, 0.0], [1.0, 1.0]])
    # needs m2 - m1: outside the cone, inside the row space
    assert representation_cost(M, np.array([0.0, 1.0]), nonnegative_features=True) == np.inf
    assert representation_cost(M, np.array([0.0, 1.0])) == pytest.approx(2.0)
    flat = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    assert representation_cost(flat, np.array([1.0, 1.0, 1e-3]), nonnegative_features=False) == np.inf
    assert representation_weights(flat, np.array([1.0, 1.0, 0.0])).cost == pytest.approx(2.0)
    assert representation_weights(flat, np.array([1.0, 1.0, 1e-3])) == (np.inf, None)


def test_negated_rows_are_the_default_whatever_the_sign_of_M():
    M = np.array([[1.0, -1.0], [1.0, 1.0]])
    p = np.array([0.0, -2.0])  # = m1 - m2
    assert representation_cost(M, p) == pytest.approx(2.0)
    assert representation_cost(M, p, nonnegative_features=True) == np.inf
    # non-negative M: still signed by default; None picks the sign-constrained LP
    P = np.array([[1.0, 0.0], [1.0, 1.0]])
    q = np.array([0.0, 1.0])  # = m2 - m1
    assert representation_cost(P, q) == pytest.approx(2.0)
    assert representation_cost(P, q, nonnegative_features=None) == np.inf


def test_evaluation_bound_and_report_agree_on_theorem1_at_mu_hat():
    """The same "Theorem 1 at mu_hat" from the report and from evaluation_bound."""
    mdp, _, M, v, _, est = _grid_setting(seed=0)
    assert np.all(M >= 0)  # where the paper's rule would pick the sign-constrained LP
    rep = BoundReport.from_fit(est, M, v, mdp, delta=1.0)
    direct = evaluation_bound(M, rep.mu_hat, 1.0, rep.eps)
    assert np.isfinite(direct)
    assert rep.evaluation_bound == pytest.approx(direct)
    assert rep.alpha_hat == pytest.approx(representation_cost(M, rep.mu_hat))
    assert suboptimality_bound(M, rep.mu_hat, 1.0, rep.eps) == \
        pytest.approx(rep.suboptimality_bound)


def test_signed_alpha_never_exceeds_the_sign_constrained_one():
    rng = np.random.default_rng(3)
    for _ in range(50):
        M = rng.random((6, 3))
        p = M.T @ rng.random(6)
        assert representation_cost(M, p) <= representation_cost(M, p, nonnegative_features=True) + 1e-9


@pytest.mark.parametrize("seed", range(10))
def test_in_convex_hull_agrees_with_delaunay(seed):
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(7, 2))
    tri = Delaunay(M)
    facets = ConvexHull(M).equations  # (n_facets, 3): normal . q + offset <= 0 inside
    for q in rng.normal(scale=1.5, size=(30, 2)):
        inside = tri.find_simplex(q) >= 0
        # skip points within round-off of the boundary
        if abs((facets[:, :2] @ q + facets[:, 2]).max()) < 1e-6:
            continue
        assert in_convex_hull(M, q) == inside


def test_validation_names_the_argument():
    with pytest.raises(ValueError, match="p: expected shape"):
        representation_cost(np.ones((3, 2)), np.ones(3))
    with pytest.raises(ValueError, match="M: 1 value is not finite"):
        representation_cost(np.array([[1.0, np.nan]]), np.ones(2))
    with pytest.raises(ValueError, match="delta"):
        evaluation_bound(np.eye(2), np.ones(2), -1.0, 0.0)


# --------------------------------------------------------------------------
# Theorem 1 on random instances


def _check_theorem1(seed, r, k, signed, method, noise):
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(r, k)) if signed else rng.random((r, k)) * rng.uniform(0.1, 10)
    w_true = rng.normal(size=k)
    v_true = M @ w_true
    v = v_true + noise * rng.uniform(-1, 1, size=r) * (1 + np.abs(v_true))
    if method == "any":
        w_hat = w_true + rng.normal(size=k)  # Theorem 1 holds for every w_hat
    else:
        w_hat = DMIRL(method, warn_rank=False).fit(M, v).coef_
    delta = np.abs(v_true - v).max()
    eps = np.abs(M @ w_hat - v).max()
    beta = rng.random(r) * (rng.random(r) < 0.7)
    if signed:
        beta = beta * rng.choice([-1.0, 1.0], size=r)
    p = M.T @ beta
    bound = evaluation_bound(M, p, delta, eps, nonnegative_features=not signed)
    error = abs(w_true @ p - w_hat @ p)
    scale = 1e-7 * (1 + np.abs(p).max()) * (1 + np.abs(w_true).max() + np.abs(w_hat).max())
    assert np.isfinite(bound)  # p was built from the rows: always representable
    assert error <= bound + scale
    return bound, error


theorem1_args = dict(
    seed=st.integers(0, 2**32 - 1), r=st.integers(1, 10), k=st.integers(1, 5),
    signed=st.booleans(), method=st.sampled_from(["l2", "linf", "any"]),
    noise=st.sampled_from([0.0, 0.01, 0.5, 2.0]))


@FAST
@given(**theorem1_args)
def test_theorem1_true_evaluation_error_never_exceeds_bound(seed, r, k, signed, method,
                                                            noise):
    _check_theorem1(seed, r, k, signed, method, noise)


@pytest.mark.slow
@SLOW
@given(**theorem1_args)
def test_theorem1_bound_holds_on_thousands_of_instances(seed, r, k, signed, method, noise):
    _check_theorem1(seed, r, k, signed, method, noise)


def test_theorem1_bound_is_tight_for_identity_rows():
    """M = I_k, all noise and all residual pushing one way: equality to 1e-9."""
    k = 4
    rng = np.random.default_rng(0)
    M = np.eye(k)
    w_true = rng.normal(size=k)
    delta, eps = 0.3, 0.2
    v = M @ w_true + delta
    w_hat = w_true + delta + eps  # residual M w_hat - v = eps in every row
    p = np.ones(k)
    assert np.abs(M @ w_hat - v).max() == pytest.approx(eps)
    bound = evaluation_bound(M, p, delta, eps)
    error = abs(w_true @ p - w_hat @ p)
    assert abs(bound - error) <= 1e-9
    assert bound == pytest.approx(k * (delta + eps), abs=1e-12)


def test_theorem1_bound_is_tight_for_a_fitted_estimator():
    """An exact l2 fit (eps = 0) on square M: the error equals alpha * delta."""
    M = np.diag([1.0, 2.0, 4.0])
    w_true = np.array([1.0, -2.0, 0.5])
    delta = 0.25
    v = M @ w_true + delta
    est = DMIRL("l2").fit(M, v)
    eps = est.residual_
    p = np.array([1.0, 2.0, 4.0])  # = m1 + m2 + m3, alpha = 3
    error = abs(w_true @ p - est.coef_ @ p)
    assert eps < 1e-12
    assert abs(evaluation_bound(M, p, delta, eps) - error) <= 1e-9


# --------------------------------------------------------------------------
# Theorem 2 on random MDPs


def _check_theorem2(seed, S, A, k, r, T, eta, method, signed):
    rng = np.random.default_rng(seed)
    mdp = random_mdp(S, A, k, gamma=0.8, deterministic=bool(seed % 2), rng=rng)
    w_true = rng.normal(size=k)
    R = mdp.features @ w_true
    traj = rollout(mdp, "random", r, T, rng)
    M = discounted_feature_sums(traj, mdp.features, mdp.gamma)
    judge = SyntheticJudge(R, mdp.gamma, eta=eta)
    v = judge.score(traj, rng)
    delta = np.abs(judge.true_scores(traj) - v).max()
    est = DMIRL(method, warn_rank=False).fit(M, v)
    eps = np.abs(M @ est.coef_ - v).max()
    _, pol_hat = solve(mdp, mdp.features @ est.coef_)
    _, pol_star = solve(mdp, R)
    p_hat = feature_expectations(mdp, pol_hat)
    p_star = feature_expectations(mdp, pol_star)
    nonneg = not signed
    bound = suboptimality_bound(M, p_hat, delta, eps, p_star=p_star,
                                nonnegative_features=nonneg)
    subopt = w_true @ p_star - w_true @ p_hat
    assert subopt >= -1e-9  # p_star is optimal
    tol = 1e-7 * (1 + np.abs(w_true).max() + np.abs(est.coef_).max()) / (1 - mdp.gamma)
    assert subopt <= bound + tol
    if nonneg and in_convex_hull(M, p_hat) and in_convex_hull(M, p_star):
        assert bound <= 2 * (delta + eps) + 1e-7
    return bound, subopt


theorem2_args = dict(
    seed=st.integers(0, 2**32 - 1), S=st.integers(2, 7), A=st.integers(1, 3),
    k=st.integers(1, 3), r=st.integers(1, 8), T=st.integers(1, 12),
    eta=st.sampled_from([0.0, 0.5, 2.0]), method=st.sampled_from(["l2", "linf"]),
    signed=st.booleans())


@FAST
@given(**theorem2_args)
def test_theorem2_true_suboptimality_never_exceeds_bound(seed, S, A, k, r, T, eta, method,
                                                         signed):
    _check_theorem2(seed, S, A, k, r, T, eta, method, signed)


@pytest.mark.slow
@SLOW
@given(**theorem2_args)
def test_theorem2_bound_holds_on_thousands_of_mdps(seed, S, A, k, r, T, eta, method,
                                                   signed):
    _check_theorem2(seed, S, A, k, r, T, eta, method, signed)


def test_theorem2_bound_is_finite_on_well_covered_instances():
    """Guard against a vacuous property test: most random instances give a finite bound."""
    finite = 0
    for seed in range(40):
        b, _ = _check_theorem2(seed, 5, 2, 2, 8, 10, 0.5, "l2", True)
        finite += np.isfinite(b)
    assert finite >= 35


# --------------------------------------------------------------------------
# linf fits minimise eps


@pytest.mark.parametrize("seed", range(20))
def test_linf_fit_has_the_smallest_residual(seed):
    rng = np.random.default_rng(seed)
    M = rng.random((12, 4))
    v = M @ rng.normal(size=4) + rng.normal(scale=0.5, size=12)
    eps_linf = DMIRL("linf").fit(M, v).residual_
    eps_l2 = DMIRL("l2").fit(M, v).residual_
    assert eps_linf <= eps_l2 + 1e-9
    assert eps_linf <= chebyshev_residual_brute(M, v, rng=seed) + 1e-9


# --------------------------------------------------------------------------
# BoundReport


def _grid_setting(seed=0, r=20, eta=0.5, method="l2"):
    rng = np.random.default_rng(seed)
    H, W, k = 6, 7, 5
    Phi = rng.dirichlet(np.ones(k), size=H * W)
    mdp = grid_mdp(H, W, Phi, 0.9)
    w_true = rng.normal(size=k)
    traj = rollout(mdp, "random", r, 30, rng)
    M = discounted_feature_sums(traj, Phi, mdp.gamma)
    judge = SyntheticJudge(Phi @ w_true, mdp.gamma, eta=eta)
    v = judge.score(traj, rng)
    est = DMIRL(method, warn_rank=False).fit(M, v)
    return mdp, w_true, M, v, judge.true_scores(traj), est


def test_bound_report_matches_direct_computation_and_bounds_the_truth():
    mdp, w_true, M, v, v_true, est = _grid_setting()
    delta = np.abs(v - v_true).max()
    rep = BoundReport.from_fit(est, M, v, mdp, delta=delta, true_weights=w_true)
    _, pol = solve(mdp, mdp.features @ est.coef_)
    mu = feature_expectations(mdp, pol)
    np.testing.assert_allclose(rep.mu_hat, mu)
    assert rep.eps == pytest.approx(np.abs(M @ est.coef_ - v).max())
    assert rep.alpha_hat == pytest.approx(representation_cost(M, mu, nonnegative_features=False))
    assert rep.evaluation_bound == pytest.approx(rep.alpha_hat * (delta + rep.eps))
    assert rep.true_evaluation_error <= rep.evaluation_bound
    assert rep.true_suboptimality <= rep.suboptimality_bound
    assert rep.delta_source == "given"
    text = rep.to_text()
    assert "eps" in text and "suboptimality" in text and "alpha* =" in text
    json.dumps(rep.to_dict(), allow_nan=False)


def test_bound_report_without_delta_prints_an_affine_bound():
    mdp, _, M, v, _, est = _grid_setting(seed=1)
    rep = BoundReport.from_fit(est, M, v, mdp)
    assert rep.delta is None and rep.delta_source == "unknown"
    assert rep.evaluation_bound is None
    assert "* (delta +" in rep.to_text()


def test_bound_report_estimates_delta_from_repeated_scores():
    mdp, _, M, v, _, est = _grid_setting(seed=2)
    M2 = np.vstack([M, M[:3]])
    v2 = np.concatenate([v, v[:3] + np.array([0.4, -1.0, 0.2])])
    est2 = DMIRL("l2").fit(M2, v2)
    rep = BoundReport.from_fit(est2, M2, v2, mdp)
    assert rep.delta_source == "repeats"
    assert rep.delta == pytest.approx(0.5)
    assert "lower bound" in rep.to_text()
    groups = np.arange(M2.shape[0])
    groups[-3:] = [0, 1, 2]
    assert estimate_delta(v2, groups) == pytest.approx(0.5)
    assert estimate_delta(v, np.arange(len(v))) is None


def test_sign_constrained_report_is_honest_about_unreachable_mu():
    mdp, _, M, v, v_true, est = _grid_setting(seed=0)
    rep = BoundReport.from_fit(est, M, v, mdp, delta=1.0, nonnegative_features=True)
    if not np.isfinite(rep.alpha_hat):
        assert "none" in rep.to_text()
        assert rep.to_dict()["alpha_hat"] is None
        json.dumps(rep.to_dict(), allow_nan=False)
    signed = BoundReport.from_fit(est, M, v, mdp, delta=1.0)
    assert signed.alpha_hat <= rep.alpha_hat + 1e-9


def test_bound_report_rejects_mismatched_inputs():
    mdp, _, M, v, _, est = _grid_setting()
    with pytest.raises(ValueError, match="v: expected shape"):
        BoundReport.from_fit(est, M, v[:-1], mdp)
    with pytest.raises(ValueError, match="not fitted"):
        BoundReport.from_fit(DMIRL(), M, v, mdp)


def test_bound_report_rank_is_the_estimators_rank_even_for_wide_M():
    """A wide M (5200 columns) of rank 3 reports rank 3, not min(r, k)."""
    rng = np.random.default_rng(0)
    S, k, r = 6, 5200, 10
    Phi = rng.random((S, 3)) @ rng.random((3, k))  # every psi lies in a 3-D subspace
    mdp = grid_mdp(2, 3, Phi, 0.9)
    traj = rollout(mdp, "random", r, 8, rng)
    M = discounted_feature_sums(traj, Phi, mdp.gamma)
    v = M @ rng.normal(size=k)
    est = DMIRL("l2", warn_rank=False).fit(M, v)
    rep = BoundReport.from_fit(est, M, v, mdp, delta=0.0)
    svals = np.linalg.svd(M, compute_uv=False)
    assert rep.rank == est.rank_ == int(np.sum(svals > svals[0] * 1e-6)) == 3


def test_bound_report_rank_is_computed_whatever_the_size(monkeypatch):
    """The rank comes from the shared numerical_rank on every call: there is no size
    above which min(r, k) is reported instead."""
    import dmirl.bounds as bounds_module
    from dmirl.linalg import numerical_rank
    mdp, _, M, v, _, est = _grid_setting(seed=3)
    seen = []

    def spy(A, **kw):
        seen.append(A.shape)
        return numerical_rank(A, **kw)
    monkeypatch.setattr(bounds_module, "numerical_rank", spy)
    rep = BoundReport.from_fit(est, M, v, mdp, delta=0.0)
    assert seen == [M.shape] and rep.rank == est.rank_ == numerical_rank(M)


def test_bound_report_rank_uses_the_same_tolerance_as_the_estimator():
    """A direction at 1e-10 of the strongest: numpy's matrix_rank counts it, DMIRL does not."""
    rng = np.random.default_rng(1)
    U, _ = np.linalg.qr(rng.normal(size=(8, 3)))
    V, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    M = U @ np.diag([1.0, 0.5, 1e-10]) @ V.T
    assert np.linalg.matrix_rank(M) == 3
    Phi = np.abs(rng.normal(size=(6, 3)))
    mdp = grid_mdp(2, 3, Phi, 0.9)
    v = M @ np.ones(3)
    est = DMIRL("l2", warn_rank=False).fit(M, v)
    rep = BoundReport.from_fit(est, M, v, mdp, delta=0.0)
    assert rep.rank == est.rank_ == 2


def test_bound_reports_compare_by_identity_and_hash():
    mdp, _, M, v, _, est = _grid_setting(seed=1)
    a = BoundReport.from_fit(est, M, v, mdp, delta=1.0)
    b = BoundReport.from_fit(est, M, v, mdp, delta=1.0)
    assert a == a and a != b
    assert len({a, b}) == 2


def test_suboptimality_bound_without_p_star_assumes_the_hull():
    M = np.eye(2)
    p = np.array([0.5, 0.5])
    assert suboptimality_bound(M, p, 0.1, 0.2) == pytest.approx(2 * 0.3)


# --------------------------------------------------------------------------
# propose_policies


def test_proposed_policies_reach_further_along_least_covered_direction():
    mdp, _, M, _, _, _ = _grid_setting(seed=4, r=12)
    rng = np.random.default_rng(0)
    pols, dirs = propose_policies(mdp, M, 3, rng=rng)
    c = feature_expectations(mdp, random_policy(mdp))
    S, A = mdp.n_states, mdp.n_actions
    randoms = [rng.dirichlet(np.ones(A), size=S) for _ in range(30)]
    randoms += [rng.integers(0, A, size=S) for _ in range(30)]
    for pol, u in zip(pols, dirs):
        assert pol.shape == (S, A)
        np.testing.assert_allclose(pol.sum(axis=1), 1.0)
        assert np.linalg.norm(u) == pytest.approx(1.0)
        mine = abs((feature_expectations(mdp, pol) - c) @ u)
        theirs = max(abs((feature_expectations(mdp, q) - c) @ u) for q in randoms)
        assert mine > theirs


def test_proposed_directions_are_the_least_covered_ones():
    mdp, _, M, _, _, _ = _grid_setting(seed=5, r=15)
    _, dirs = propose_policies(mdp, M, 1, rng=0)
    u = dirs[0]
    # class-probability features sum to one: the all-ones direction is the
    # same for every policy and must not be proposed
    assert abs(u.sum()) < 1e-8
    # no unit direction orthogonal to ones is covered less (random search)
    rng = np.random.default_rng(1)
    X = rng.normal(size=(5000, 5))
    X -= X.mean(axis=1, keepdims=True)
    X /= np.linalg.norm(X, axis=1, keepdims=True)
    assert np.linalg.norm(M @ u) <= np.linalg.norm(X @ M.T, axis=1).min() + 1e-9


def test_propose_policies_is_reproducible_and_validates():
    mdp, _, M, _, _, _ = _grid_setting(seed=6, r=10)
    a, da = propose_policies(mdp, M, 7, rng=3)
    b, db = propose_policies(mdp, M, 7, rng=3)
    np.testing.assert_array_equal(da, db)
    assert len(a) == 7
    for p, q in zip(a, b):
        np.testing.assert_array_equal(p, q)
    with pytest.raises(ValueError, match="n: must be a positive integer"):
        propose_policies(mdp, M, 0)
    with pytest.raises(ValueError, match="M: has 3 columns"):
        propose_policies(mdp, M[:, :3], 1)


def test_propose_policies_with_a_large_pool_aims_into_the_null_space():
    mdp, _, M, _, _, _ = _grid_setting(seed=7, r=3)
    pols, dirs = propose_policies(mdp, M, 2, rng=0, max_features=2)
    np.testing.assert_allclose(M @ dirs.T, 0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1)
    assert len(pols) == 2


def test_repeated_rows_change_neither_alpha_nor_the_hull():
    # the same trajectory scored again repeats a row of M: the LPs see it once, and the
    # weights come back in the original rows
    rng = np.random.default_rng(5)
    Mq = rng.normal(size=(6, 4))
    idx = np.array([0, 1, 1, 2, 3, 3, 3, 4, 5, 0])
    M = Mq[idx]
    p = rng.dirichlet(np.ones(6)) @ Mq
    rep = representation_weights(M, p)
    assert rep.cost == pytest.approx(representation_weights(Mq, p).cost, rel=1e-9)
    assert rep.weights.shape == (10,)
    np.testing.assert_allclose(M.T @ rep.weights, p, atol=1e-9)
    assert in_convex_hull(M, p) and in_convex_hull(Mq, p)
    assert not in_convex_hull(M, 3.0 * Mq[0] - 2.0 * Mq[1])


def test_a_point_outside_a_wide_row_space_is_refused_without_the_lp(monkeypatch):
    import dmirl.bounds as B

    rng = np.random.default_rng(6)
    M = rng.normal(size=(5, 40))
    inside = rng.normal(size=5) @ M
    outside = inside + 1e-3 * np.linalg.norm(inside) * rng.normal(size=40)
    assert np.isfinite(representation_cost(M, inside))
    calls = []
    real = B.linprog
    monkeypatch.setattr(B, "linprog", lambda *a, **kw: calls.append(1) or real(*a, **kw))
    assert representation_cost(M, outside) == np.inf
    assert not in_convex_hull(M, outside)
    assert calls == []
    # a point in the row space, off by roundoff only, still goes to the LP
    assert np.isfinite(representation_cost(M, inside * (1 + 1e-13)))
    assert calls


@pytest.mark.parametrize("method", ["l2", "ridge"])
def test_bound_report_with_the_fit_s_design_and_policy_equals_the_report_without(method):
    """Wide M with repeated rows (the judge app's refit): sharing the fit's RowDesign
    and its policy gives the same report."""
    from dmirl.linalg import RowDesign
    rng = np.random.default_rng(4)
    H, W, k = 5, 6, 60
    Phi = rng.random((H * W, 6)) @ rng.random((6, k))  # rank 6: mu_hat is in the row space
    mdp = grid_mdp(H, W, Phi, 0.9)
    traj = rollout(mdp, "random", 8, 12, rng)
    M0 = discounted_feature_sums(traj, Phi, mdp.gamma)
    ids = np.concatenate([np.arange(8), rng.integers(0, 8, size=16)])
    M = M0[ids]
    v = M @ rng.normal(size=k) + 0.05 * rng.standard_normal(ids.size)
    s = rng.uniform(0.5, 2.0, size=k)
    est = DMIRL(method, alpha=0.01, feature_scale=s, warn_rank=False).fit(M, v)
    plain = BoundReport.from_fit(est, M, v, mdp)
    design = RowDesign(M)
    _, pol = solve(mdp, Phi @ est.coef_)
    shared = BoundReport.from_fit(est, M, v, mdp, design=design, policy=pol)
    assert design._grams  # the report used the design's Gram matrices
    assert shared.rank == plain.rank == est.rank_ == 6
    assert np.isfinite(plain.alpha_hat)  # the LP ran: the row-space test let mu_hat in
    assert shared.delta_source == plain.delta_source == "repeats"
    assert shared.delta == pytest.approx(plain.delta, rel=1e-12)
    assert shared.eps == pytest.approx(plain.eps, rel=1e-10)
    assert shared.alpha_hat == pytest.approx(plain.alpha_hat, rel=1e-9)
    assert shared.in_hull == plain.in_hull
    np.testing.assert_allclose(shared.mu_hat, plain.mu_hat, rtol=1e-12)
    with pytest.raises(ValueError, match="design: expected the dmirl.linalg.RowDesign"):
        BoundReport.from_fit(est, M, v, mdp, design=RowDesign(M[:5]))
