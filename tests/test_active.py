"""Active selection: each rule against a dense brute force, the protocol, the pool."""

import numpy as np
import pytest

import dmirl
from dmirl.active import (
    IDRL,
    STRATEGIES,
    CandidatePool,
    DOptimal,
    ExpectedPolicyDivergence,
    MaxVariance,
    RandomSelection,
    candidate_pool,
    gram_features,
    make_strategy,
)
from dmirl.estimators import BayesianDMIRL


def _small_world(seed=0, k=4):
    rng = np.random.default_rng(seed)
    Phi = rng.random((30, k))
    w = rng.normal(size=k) * 3
    mdp = dmirl.grid_mdp(5, 6, Phi, gamma=0.9)
    pool = candidate_pool(mdp, 40, 12, rng=seed)
    v = pool.visitation @ (Phi @ w)
    return mdp, pool, np.asarray(v).ravel(), Phi, w


def _dense_posterior(M, tau2, noise):
    S = np.linalg.inv(M.T @ M / noise + np.eye(M.shape[1]) / tau2)
    return S


def test_d_optimal_matches_brute_force_greedy_log_det():
    _, pool, _, _, _ = _small_world()
    X = pool.psi
    scored = np.array([0, 1])
    lam = 0.1
    picks = DOptimal(lam).select(pool, scored, None, 3, rng=0)
    A = X[scored]
    ref = []
    for _ in range(3):
        gains = [np.linalg.slogdet(np.vstack([A, X[j]]).T @ np.vstack([A, X[j]])
                                   + lam * np.eye(X.shape[1]))[1]
                 if j not in ref and j not in scored else -np.inf for j in range(len(X))]
        j = int(np.argmax(gains))
        ref.append(j)
        A = np.vstack([A, X[j]])
    assert list(picks) == ref


def test_max_variance_is_the_dense_posterior_greedy():
    _, pool, v, _, _ = _small_world(1)
    X = pool.psi
    scored = np.arange(3)
    model = BayesianDMIRL(prior_var=2.0, noise_var=0.5).fit(X[scored], v[scored])
    picks = MaxVariance().select(pool, scored, model, 3)
    S = _dense_posterior(X[scored], 2.0, 0.5)
    ref, avail = [], np.ones(len(X), bool)
    avail[scored] = False
    for _ in range(3):
        var = np.einsum("ij,jk,ik->i", X, S, X)
        j = int(np.argmax(np.where(avail, var, -np.inf)))
        ref.append(j)
        avail[j] = False
        g = S @ X[j]
        S = S - np.outer(g, g) / (X[j] @ g + 0.5)
    assert list(picks) == ref


def test_with_known_noise_the_variance_rules_ignore_the_scores_but_idrl_does_not():
    mdp, pool, v, _, _ = _small_world(2)
    X = pool.psi
    scored = np.arange(4)
    rng = np.random.default_rng(0)
    mv, idrl_picks = set(), set()
    for _ in range(6):
        y = rng.normal(scale=20, size=4)
        model = BayesianDMIRL(prior_var=1.0, noise_var=1.0).fit(X[scored], y)
        mv.add(tuple(MaxVariance().select(pool, scored, model, 2)))
        idrl_picks.add(tuple(IDRL(n_samples=6).select(pool, scored, model, 2, rng=1)))
    assert len(mv) == 1   # a precomputable design
    assert len(idrl_picks) > 1  # adapts to what the judge said


class _FixedPolicies:
    """Mixin: the policy-aware rules with a fixed candidate set (for brute force)."""

    def __init__(self, pol, mu, **kw):
        super().__init__(**kw)
        self._fixed = (pol, mu)

    def _policies(self, mdp, model, rng):
        return self._fixed


class _IDRLFixed(_FixedPolicies, IDRL):
    pass


class _EPDFixed(_FixedPolicies, ExpectedPolicyDivergence):
    pass


def _fixed_candidates(mdp, model, n=5, seed=0):
    W = model.sample_coef(n, rng=seed)
    R = mdp.features @ np.vstack([model.coef_, W]).T
    _, pol = dmirl.solve(mdp, R)
    _, first = np.unique(pol.T, axis=0, return_index=True)
    keep = np.sort(np.union1d([0], first))
    pol = pol[:, keep]
    mu = np.stack([dmirl.feature_expectations(mdp, pol[:, j]) for j in range(pol.shape[1])])
    return pol, mu


def test_idrl_picks_the_trajectory_that_most_reduces_the_return_difference_variance():
    mdp, pool, v, _, _ = _small_world(3)
    X = pool.psi
    scored = np.arange(3)
    model = BayesianDMIRL(prior_var=4.0, noise_var=0.3).fit(X[scored], v[scored])
    pol, mu = _fixed_candidates(mdp, model, 8)
    assert mu.shape[0] >= 2
    pick = _IDRLFixed(pol, mu).select(pool, scored, model, 1)[0]
    S = _dense_posterior(X[scored], 4.0, 0.3)
    C = mu @ S @ mu.T
    dv = np.diag(C)
    a, b = np.unravel_index(np.argmax(dv[:, None] + dv[None, :] - 2 * C), C.shape)
    d = mu[a] - mu[b]
    after = []
    for j in range(len(X)):
        if j in scored:
            after.append(np.inf)
            continue
        M2 = np.vstack([X[scored], X[j]])
        after.append(d @ _dense_posterior(M2, 4.0, 0.3) @ d)
    assert pick == int(np.argmin(after))


def test_epd_matches_a_dense_expected_divergence():
    mdp, pool, v, _, _ = _small_world(4)
    X = pool.psi
    scored = np.arange(3)
    model = BayesianDMIRL(prior_var=4.0, noise_var=0.3).fit(X[scored], v[scored])
    pol, mu = _fixed_candidates(mdp, model, 8, seed=2)
    assert mu.shape[0] >= 2
    pick = _EPDFixed(pol, mu, n_quadrature=9).select(pool, scored, model, 1)[0]
    S = _dense_posterior(X[scored], 4.0, 0.3)
    occ = dmirl.discounted_occupancy(mdp, pol[:, 0])
    occ /= occ.sum()
    div = np.array([occ @ (pol[:, p] != pol[:, 0]) for p in range(pol.shape[1])])
    z, wq = np.polynomial.hermite_e.hermegauss(9)
    wq /= wq.sum()
    score, var = [], []
    for j in range(len(X)):
        x = X[j]
        s = np.sqrt(x @ S @ x + 0.3)
        vals = [mu @ (model.coef_ + S @ x * zq / s) for zq in z]
        score.append(sum(w * div[int(np.argmax(vv))] for w, vv in zip(wq, vals)))
        var.append(x @ S @ x)
    score = np.array(score)
    score[scored] = -np.inf
    assert score.max() > 0  # some trajectory can change the policy
    best = np.flatnonzero(score >= score.max() - 1e-12)
    assert pick == best[int(np.argmax(np.array(var)[best]))]


@pytest.mark.parametrize("name", sorted(STRATEGIES))
def test_every_strategy_follows_the_protocol(name):
    mdp, pool, v, _, _ = _small_world(5)
    scored = np.array([3, 7, 11])
    model = BayesianDMIRL().fit(pool.psi[scored], v[scored])
    strat = make_strategy(name)
    for m in (model, None):
        idx = strat.select(pool, scored, m, 4, rng=0)
        assert idx.shape == (4,) and idx.dtype.kind == "i"
        assert len(set(idx)) == 4 and not set(idx) & set(scored)
        assert np.all((idx >= 0) & (idx < len(pool)))
    np.testing.assert_array_equal(strat.select(pool, scored, model, 2, rng=5),
                                  strat.select(pool, scored, model, 2, rng=5))


def test_multiplicative_model_makes_max_variance_depend_on_the_scores():
    _, pool, v, _, _ = _small_world(6)
    X, scored = pool.psi, np.arange(5)
    picks = set()
    for scale in (1.0, 30.0, -5.0):
        y = v[scored] * np.array([1, scale, 1, 1, 1])
        model = BayesianDMIRL(prior_var=1.0, noise_var=0.1, noise="multiplicative").fit(
            X[scored], y)
        picks.add(tuple(MaxVariance().select(pool, scored, model, 3)))
    assert len(picks) > 1


def test_protocol_errors_are_named():
    mdp, pool, v, _, _ = _small_world()
    with pytest.raises(ValueError, match="b: asked for 50 candidates but only 39"):
        RandomSelection().select(pool, [0], None, 50)
    with pytest.raises(ValueError, match="scored: indices must lie in"):
        DOptimal().select(pool, [100], None, 1)
    with pytest.raises(ValueError, match="b: must be a positive integer"):
        DOptimal().select(pool, [], None, 0)
    with pytest.raises(ValueError, match="needs a CandidatePool"):
        IDRL().select(pool.psi, [], None, 1)
    with pytest.raises(ValueError, match="strategy: must be one of"):
        make_strategy("greedy")
    with pytest.raises(ValueError, match="pool.mdp: has 4 features"):
        CandidatePool(pool.psi[:, :2], mdp)
    # plain arrays work for the rules that do not need the MDP
    assert DOptimal().select(pool.psi, [0], None, 2).shape == (2,)


def test_gram_features_reproduce_the_posterior_of_a_wide_pool():
    rng = np.random.default_rng(0)
    Phi = rng.random((30, 400)).astype(np.float32)
    L = gram_features(Phi)
    assert L.shape[0] == 30 and L.shape[1] <= 30
    np.testing.assert_allclose(L @ L.T, Phi.astype(float) @ Phi.astype(float).T, rtol=1e-6)
    mdp = dmirl.grid_mdp(5, 6, np.asarray(Phi, dtype=float), gamma=0.9)
    Z = dmirl.discounted_visitation(dmirl.rollout(mdp, "random", 12, 10, rng=1), 30, 0.9)
    v = np.asarray(Z @ rng.normal(size=30)).ravel()
    a = BayesianDMIRL(prior_var=0.1, noise_var=0.2).fit(Z @ Phi.astype(float), v)
    b = BayesianDMIRL(prior_var=0.1, noise_var=0.2).fit(Z @ L, v)
    np.testing.assert_allclose(a.reward(Phi.astype(float)), b.reward(L), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(a.reward_std(Phi.astype(float)), b.reward_std(L), rtol=1e-5)
    e1 = BayesianDMIRL().fit(Z @ Phi.astype(float), v)
    e2 = BayesianDMIRL().fit(Z @ L, v)
    assert e1.prior_var_ == pytest.approx(e2.prior_var_, rel=1e-4)


def test_candidate_pool_stacks_random_and_proposed_rollouts():
    rng = np.random.default_rng(0)
    Phi = rng.random((30, 3))
    mdp = dmirl.grid_mdp(5, 6, Phi, gamma=0.9)
    pool = candidate_pool(mdp, 10, 8, n_policies=2, per_policy=3, rng=0)
    assert len(pool) == 16
    assert list(pool.source[:10]) == ["random"] * 10 and pool.source[-1] == "policy 1"
    np.testing.assert_allclose(pool.psi, dmirl.discounted_feature_sums(pool.trajectories,
                                                                       Phi, 0.9))
    again = candidate_pool(mdp, 10, 8, n_policies=2, per_policy=3, rng=0)
    np.testing.assert_array_equal(pool.psi, again.psi)
    other = pool.with_features(Phi[:, :2])
    assert other.psi.shape == (16, 2) and other.mdp.n_features == 2
