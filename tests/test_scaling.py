import numpy as np
import pytest
import scipy.sparse as sp
from sklearn.linear_model import Lasso

import dmirl
from dmirl import DMIRL
from dmirl.scaling import FeatureScaler, feature_scale


def _pool(seed=0, S=60, k=7):
    rng = np.random.default_rng(seed)
    Phi = rng.random((S, k)) * rng.choice([1e-3, 1.0, 1e3], size=k)
    Phi[:, 3] = 2.5          # constant over the states: std 0
    Phi[:, 5] = 0.0          # zero everywhere
    Phi[rng.random(S) < 0.7, 6] = 0.0
    return Phi


def test_std_is_the_population_std_over_states_never_centring_the_data():
    Phi = _pool()
    s = feature_scale(Phi, "std")
    ref = Phi.std(axis=0)
    ref[3] = 2.5             # constant: falls back to its max |phi|
    ref[5] = 1.0             # zero: 1
    np.testing.assert_allclose(s, ref, rtol=1e-10)
    scaled = FeatureScaler("std").fit_transform(Phi)
    np.testing.assert_allclose(scaled, Phi / ref, rtol=1e-12)  # divided, not shifted


def test_max_and_none_scales():
    Phi = _pool(1)
    Phi[0, 0] = -50.0
    s = feature_scale(Phi, "max")
    ref = np.abs(Phi).max(axis=0)
    ref[5] = 1.0
    np.testing.assert_allclose(s, ref)
    np.testing.assert_array_equal(feature_scale(Phi, "none"), np.ones(Phi.shape[1]))


@pytest.mark.parametrize("method", ["max", "std"])
def test_sparse_float32_subsets_and_unions_agree_with_dense_float64(method):
    Phi = _pool(2)
    dense = feature_scale(Phi, method)
    np.testing.assert_allclose(feature_scale(sp.csr_matrix(Phi), method), dense, rtol=1e-12)
    np.testing.assert_allclose(feature_scale(Phi.astype(np.float32), method), dense,
                               rtol=1e-5)
    idx = np.arange(0, 60, 3)
    np.testing.assert_allclose(feature_scale(Phi, method, states=idx),
                               feature_scale(Phi[idx], method))
    mask = np.zeros(60, bool)
    mask[idx] = True
    np.testing.assert_allclose(feature_scale(Phi, method, states=mask),
                               feature_scale(Phi[idx], method))
    A, B = Phi[:25], Phi[25:]
    np.testing.assert_allclose(feature_scale([A, B], method), dense, rtol=1e-12)


def test_bad_arguments_are_named():
    Phi = _pool()
    with pytest.raises(ValueError, match="method"):
        feature_scale(Phi, "centre")
    with pytest.raises(ValueError, match="states"):
        feature_scale(Phi, "std", states=[100])
    with pytest.raises(ValueError, match="features\\[1\\]"):
        feature_scale([Phi, Phi[:, :3]], "std")
    sc = FeatureScaler("std").fit(Phi)
    with pytest.raises(ValueError, match="X: has 3 features"):
        sc.transform(Phi[:, :3])
    with pytest.raises(RuntimeError, match="fit"):
        FeatureScaler().transform(Phi)
    with pytest.raises(ValueError, match="feature_scale: expected shape"):
        DMIRL(feature_scale=np.ones(3)).fit(np.ones((4, 7)), np.ones(4))
    with pytest.raises(ValueError, match="feature_scale: every scale must be positive"):
        DMIRL(feature_scale=np.r_[np.ones(6), 0.0]).fit(np.ones((4, 7)), np.ones(4))
    with pytest.raises(ValueError, match="not both"), pytest.warns(FutureWarning):
        DMIRL(feature_scale=np.ones(7), column_scaling="max").fit(np.ones((4, 7)), np.ones(4))


def _instance(seed=3, S=80, k=12, r=9, T=25, gamma=0.9):
    rng = np.random.default_rng(seed)
    Phi = rng.random((S, k)) * rng.choice([1e-2, 1.0, 1e2], size=k)
    trajs = rng.integers(0, S, size=(r, T))
    M = dmirl.discounted_feature_sums(trajs, Phi, gamma)
    v = M @ rng.normal(size=k) + rng.normal(size=r)
    return Phi, M, v


@pytest.mark.filterwarnings("ignore::dmirl.estimators.RankDeficiencyWarning")
@pytest.mark.parametrize("method", ["none", "max", "std"])
@pytest.mark.parametrize("est", [dict(method="l2"), dict(method="lasso", alpha=1e-2),
                                 dict(method="ridge", alpha=1e-2),
                                 dict(method="enet", alpha=1e-2, l1_ratio=0.5)])
def test_every_scaling_returns_original_units_and_identical_predictions(method, est):
    Phi, M, v = _instance()
    scaler = FeatureScaler(method).fit(Phi)
    # the estimator with the scale passed ...
    fitted = DMIRL(feature_scale=scaler.scale_, **est).fit(M, v)
    # ... and by hand: fit on the scaled copies, then map the weights back
    u = DMIRL(feature_scale="none", **est).fit(scaler.transform(M), v).coef_
    np.testing.assert_allclose(fitted.coef_, scaler.coef_to_original(u), rtol=1e-7,
                               atol=1e-10 * np.abs(fitted.coef_).max())
    np.testing.assert_allclose(scaler.coef_to_scaled(fitted.coef_), u, rtol=1e-7,
                               atol=1e-10 * np.abs(u).max())
    # M = Z Phi is linear in Phi: the scaled copies predict exactly the same
    np.testing.assert_allclose(M @ fitted.coef_, scaler.transform(M) @ u, rtol=1e-9,
                               atol=1e-9)
    np.testing.assert_allclose(fitted.reward(Phi), scaler.transform(Phi) @ u, rtol=1e-9,
                               atol=1e-9)
    np.testing.assert_allclose(fitted.predict(M), M @ fitted.coef_)
    # a fitted FeatureScaler is accepted in place of its scale
    again = DMIRL(feature_scale=scaler, **est).fit(M, v)
    np.testing.assert_allclose(again.coef_, fitted.coef_)


def test_least_squares_fit_does_not_depend_on_a_full_rank_scaling():
    # with k < r least squares is scale-invariant: every scaling gives the same reward
    rng = np.random.default_rng(4)
    Phi = rng.random((50, 4)) * [1e-3, 1.0, 10.0, 1e3]
    M = dmirl.discounted_feature_sums(rng.integers(0, 50, (20, 15)), Phi, 0.9)
    v = M @ rng.normal(size=4) + rng.normal(size=20)
    ref = np.linalg.lstsq(M, v, rcond=None)[0]
    for method in ("none", "max", "std"):
        est = DMIRL(feature_scale=feature_scale(Phi, method)).fit(M, v)
        np.testing.assert_allclose(est.coef_, ref, rtol=1e-8)


def _barely_visited_problem():
    """A common feature ``a`` and a feature ``b`` that one trajectory touches once.

    ``phi_a`` is uniform on [0, 1] on every state; ``phi_b`` is 1 on half of
    the states (region B) and 0 elsewhere. Nine trajectories stay in region A;
    the tenth enters B once, at its last step (weight gamma^19 = 0.135). The
    scores are ``v = M_a`` plus a fixed judge error: the true reward has no
    ``b`` in it.
    """
    rng = np.random.default_rng(0)
    S, T, r, gamma = 200, 20, 10, 0.9
    in_b = np.arange(S) >= S // 2
    Phi = np.column_stack([rng.random(S), in_b.astype(float)])
    trajs = rng.integers(0, S // 2, size=(r, T))   # region A only
    trajs[0, -1] = S - 1                             # ... but one step into B
    M = dmirl.discounted_feature_sums(trajs, Phi, gamma)
    noise = np.array([0.6, -0.2, 0.1, -0.3, 0.25, -0.15, 0.05, -0.1, 0.2, -0.4])
    v = M[:, 0] + noise
    return Phi, M, v


def _a_only_kkt(Ms, v, alpha):
    """Whether the lasso optimum on the scaled columns leaves b at zero (KKT).

    Closed form with b excluded: ``u_a = soft(c_a, alpha) / (||m_a||^2 / r)``;
    b = 0 is optimal iff ``|m_b^T (v - m_a u_a)| / r <= alpha``.
    """
    r = Ms.shape[0]
    ma, mb = Ms[:, 0], Ms[:, 1]
    c = ma @ v / r
    ua = np.sign(c) * max(abs(c) - alpha, 0.0) / (ma @ ma / r)
    return abs(mb @ (v - ma * ua)) / r <= alpha


def test_m_max_scaling_picks_a_barely_visited_feature_and_phi_std_does_not():
    Phi, M, v = _barely_visited_problem()
    alpha = 3e-2  # inside the window [0.02, 0.06] where the two scalings disagree
    m_max = np.abs(M).max(axis=0)
    phi_std = feature_scale(Phi, "std")
    # the premise: b is tiny in M, but M-max scaling blows it up to the size of a
    assert M[0, 1] == pytest.approx(0.9 ** 19) and not M[1:, 1].any()
    np.testing.assert_allclose((M / m_max)[0], [M[0, 0] / m_max[0], 1.0])
    # the proof, by the optimality conditions on the two scaled problems
    assert not _a_only_kkt(M / m_max, v, alpha)    # b must enter
    assert _a_only_kkt(M / phi_std, v, alpha)      # b stays out
    # the estimator agrees, and so does an independent solver
    by_m = DMIRL("lasso", alpha=alpha, feature_scale="max").fit(M, v)
    by_phi = DMIRL("lasso", alpha=alpha, feature_scale=phi_std).fit(M, v)
    assert by_m.coef_[1] != 0 and by_phi.coef_[1] == 0
    peer = Lasso(alpha=alpha, fit_intercept=False, tol=1e-12, max_iter=100000)
    assert peer.fit(M / m_max, v).coef_[1] != 0
    assert peer.fit(M / phi_std, v).coef_[1] == 0
    # the consequence: M-max puts a large reward on the whole barely seen region B
    R = by_m.reward(Phi)
    assert abs(by_m.coef_[1]) > 1.0 and abs(R[Phi[:, 1] == 1].mean()) > 1.0
    np.testing.assert_allclose(by_phi.reward(Phi), Phi[:, 0] * by_phi.coef_[0])
