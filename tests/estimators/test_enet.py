import numpy as np
import pytest
from sklearn.linear_model import ElasticNet, Ridge

from dmirl.estimators import elastic_net, enet_duality_gap, ridge_dual


def _wide(seed=0, n=30, p=4000):
    rng = np.random.default_rng(seed)
    X = np.abs(rng.standard_normal((n, p))) * rng.random(p) * 10
    X[:, 100:400] = X[:, [7]]  # exact copies, as in the terrain pools
    y = X[:, :5] @ np.ones(5) + 1 + rng.normal(size=n)
    return X, y


def test_ridge_dual_equals_scikit_learn_ridge():
    X, y = _wide(p=300)
    n = X.shape[0]
    for alpha in (1e-3, 1.0, 100.0):
        peer = Ridge(alpha=n * alpha, fit_intercept=False, solver="svd").fit(X, y)
        np.testing.assert_allclose(ridge_dual(X, y, alpha), peer.coef_, rtol=1e-7,
                                   atol=1e-10)


@pytest.mark.parametrize("alpha,l1_ratio", [(1e-2, 0.5), (1e-1, 0.9), (1e-3, 0.1), (3.0, 0.5)])
def test_elastic_net_matches_scikit_learn_on_a_small_problem(alpha, l1_ratio):
    rng = np.random.default_rng(1)
    X, y = rng.random((20, 50)), rng.normal(size=20)
    res = elastic_net(X, y, alpha, l1_ratio, tol=1e-12)
    peer = ElasticNet(alpha=alpha, l1_ratio=l1_ratio, fit_intercept=False, tol=1e-14,
                      max_iter=500000).fit(X, y)
    np.testing.assert_allclose(res.coef, peer.coef_, atol=1e-7)
    assert res.converged and res.relative_gap <= 1e-12
    # the peer's solution is certified optimal by our independent gap, too
    assert enet_duality_gap(X, y, peer.coef_, alpha, l1_ratio) < 1e-8


@pytest.mark.parametrize("alpha,l1_ratio", [(1e-3, 0.5), (1e-2, 0.9), (1e-1, 0.99), (1e-4, 0.5)])
def test_elastic_net_converges_on_wide_degenerate_problems(alpha, l1_ratio):
    X, y = _wide()
    res = elastic_net(X, y, alpha, l1_ratio, tol=1e-8)
    assert res.converged and res.relative_gap <= 1e-8
    # certified independently: the gap recomputed from coef alone
    assert enet_duality_gap(X, y, res.coef, alpha, l1_ratio) <= 1e-6
    # identical columns get identical weights (the penalty is strictly convex)
    np.testing.assert_allclose(res.coef[100:400], res.coef[7], rtol=1e-6, atol=1e-12)
    # stationarity (KKT) on every column
    c = X.T @ (y - X @ res.coef) / X.shape[0] - alpha * (1 - l1_ratio) * res.coef
    lam1 = alpha * l1_ratio
    nz = res.coef != 0
    np.testing.assert_allclose(c[nz], lam1 * np.sign(res.coef[nz]), atol=1e-5 * lam1 + 1e-9)
    assert np.all(np.abs(c[~nz]) <= lam1 * (1 + 1e-6))


def test_elastic_net_refuses_l1_ratio_one_and_warns_when_stopped_early():
    X, y = _wide(p=500)
    with pytest.raises(ValueError, match="l1_ratio"):
        elastic_net(X, y, 1e-2, 1.0)
    from dmirl import LassoConvergenceWarning
    with pytest.warns(LassoConvergenceWarning, match="duality gap"):
        res = elastic_net(X, y, 1e-3, 0.5, tol=1e-15, max_iter=1)
    assert not res.converged
