"""MaxEnt IRL: soft values, gradient and Hessian, a hand-solved case, recovery."""

import numpy as np
import pytest
import scipy.sparse as sp

import dmirl
from dmirl.baselines import MaxEntIRL, ScoreFilteredMaxEnt, demonstration_statistics, soft_values
from dmirl.baselines.maxent import _Objective


def _dense_soft_vi(mdp, R, sweeps=3000):
    """Plain soft value iteration with dense matrices (independent of the module)."""
    P = [np.asarray(Pa.toarray()) for Pa in mdp.P]
    V = np.zeros(mdp.n_states)
    for _ in range(sweeps):
        Q = np.stack([R + mdp.gamma * Pa @ V for Pa in P])  # (A, S)
        m = Q.max(axis=0)
        V = m + np.log(np.exp(Q - m).sum(axis=0))
    pi = np.exp(Q - V).T
    return V, pi


@pytest.mark.parametrize("deterministic", [True, False])
def test_soft_values_match_dense_soft_value_iteration(deterministic):
    mdp = dmirl.random_mdp(15, 3, 4, gamma=0.9, deterministic=deterministic, rng=4)
    R = np.random.default_rng(5).normal(size=15)
    V, pi = soft_values(mdp, R)
    V_ref, pi_ref = _dense_soft_vi(mdp, R)
    np.testing.assert_allclose(V, V_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(pi, pi_ref, rtol=0, atol=1e-10)


def _three_state_mdp(gamma):
    # state 0: action 0 -> state 1, action 1 -> state 2; 1 and 2 absorbing
    nxt = np.array([[1, 1, 2], [2, 1, 2]])
    return dmirl.TabularMDP(nxt, np.eye(3), gamma)


def test_soft_values_of_the_three_state_case_in_closed_form():
    gamma = 0.8
    mdp = _three_state_mdp(gamma)
    R = np.array([0.3, 1.0, -0.5])
    V, pi = soft_values(mdp, R)
    V1 = (R[1] + np.log(2)) / (1 - gamma)
    V2 = (R[2] + np.log(2)) / (1 - gamma)
    V0 = R[0] + np.logaddexp(gamma * V1, gamma * V2)
    np.testing.assert_allclose(V, [V0, V1, V2], rtol=1e-12)
    np.testing.assert_allclose(pi[0, 0], 1 / (1 + np.exp(-gamma * (V1 - V2))), rtol=1e-12)
    np.testing.assert_allclose(pi[1:], 0.5)


@pytest.mark.parametrize("with_actions", [True, False])
def test_maxent_fixed_point_of_the_three_state_case(with_actions):
    """Demos from state 0 go to state 1 with frequency p. Only d = r1 - r2 moves
    the likelihood, L(d) = p log s(kd) + (1 - p) log s(-kd) with k = gamma / (1 - gamma):
    without penalty the MLE has pi(a=0|0) = p, d = logit(p) / k; with the
    penalty (alpha / 2)|theta|^2 the optimum is r0 = 0, r1 = -r2 = d / 2 with
    k (p - s(kd)) = alpha d / 2 (solved here by a scalar root finder)."""
    from scipy.optimize import brentq
    from scipy.special import expit
    gamma = 0.8
    kappa = gamma / (1 - gamma)
    mdp = _three_state_mdp(gamma)
    n1, n2 = 7, 3
    p = n1 / (n1 + n2)
    seqs = [[0, 1, 1, 1]] * n1 + [[0, 2, 2, 2]] * n2
    acts = [[0, 0, 1, 0]] * n1 + [[1, 1, 0, 0]] * n2
    traj = dmirl.TrajectorySet.from_sequences(seqs, acts if with_actions else None, 3)
    est = MaxEntIRL(mdp, alpha=0.0, tol=1e-10).fit(traj)
    assert est.converged_
    np.testing.assert_allclose(est.coef_[1] - est.coef_[2], np.log(p / (1 - p)) / kappa,
                               rtol=1e-7)
    np.testing.assert_allclose(est.policy_[0, 0], p, rtol=1e-7)
    np.testing.assert_allclose(est.start_distribution_, [1, 0, 0])
    alpha = 0.05
    d = brentq(lambda d: kappa * (p - expit(kappa * d)) - alpha * d / 2, 0.0, 10.0, xtol=1e-14)
    est = MaxEntIRL(mdp, alpha=alpha, tol=1e-11).fit(traj)
    np.testing.assert_allclose(est.coef_, [0.0, d / 2, -d / 2], atol=1e-8)


@pytest.mark.parametrize("deterministic,actions", [(True, True), (True, False), (False, True)])
def test_gradient_and_hessian_match_finite_differences(deterministic, actions):
    mdp = dmirl.random_mdp(12, 3, 4, gamma=0.9, deterministic=deterministic, rng=1)
    traj = dmirl.rollout(mdp, "random", n=7, length=6, rng=2)
    if not actions:
        traj = dmirl.TrajectorySet(traj.states, traj.offsets, None, traj.n_states)
    z, u, pairs, _ = demonstration_statistics(mdp, traj)
    obj = _Objective(mdp, np.asarray(mdp.features), z, u, pairs, 0.1)
    theta = np.random.default_rng(3).normal(size=4)
    g = obj.jac(theta).copy()
    H = obj.hess(theta).copy()
    eps = 1e-5
    E = np.eye(4)
    g_fd = np.array([(obj.fun(theta + eps * e) - obj.fun(theta - eps * e)) / (2 * eps)
                     for e in E])
    H_fd = np.array([(obj.jac(theta + eps * e) - obj.jac(theta - eps * e)) / (2 * eps)
                     for e in E])
    np.testing.assert_allclose(g, g_fd, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(H, H_fd, rtol=1e-4, atol=1e-6)
    # the objective is the discounted log-likelihood of the pairs, computed directly
    s, a, w, logmult = pairs
    _, pi = _dense_soft_vi(mdp, np.asarray(mdp.features) @ theta)
    J = np.sum(w * (np.log(pi[s, a]) + logmult)) - 0.05 * theta @ theta
    np.testing.assert_allclose(-obj.fun(theta), J, rtol=1e-8)


def test_objective_is_invariant_to_a_constant_reward_offset():
    """The truncation term makes J depend on the policy only (constant features)."""
    mdp = dmirl.random_mdp(10, 3, 2, gamma=0.9, deterministic=True, rng=7)
    Phi = np.column_stack([np.ones(10), np.asarray(mdp.features)])
    traj = dmirl.rollout(mdp, "random", n=5, length=8, rng=8)
    obj = _Objective(mdp, Phi, *demonstration_statistics(mdp, traj)[:3], 0.0)
    theta = np.array([0.0, 0.4, -0.7])
    f0 = obj.fun(theta)
    f1 = obj.fun(theta + np.array([3.0, 0, 0]))
    assert abs(f1 - f0) < 1e-9
    assert abs(obj.jac(theta)[0]) < 1e-9


def test_maxent_recovers_the_reward_of_soft_optimal_demonstrations():
    rng = np.random.default_rng(11)
    mdp = dmirl.random_mdp(20, 3, 4, gamma=0.85, deterministic=False, branching=3, rng=12)
    Phi = np.asarray(mdp.features)
    theta_true = np.array([2.0, -1.5, 0.5, 1.0])
    _, pi = soft_values(mdp, Phi @ theta_true)
    traj = dmirl.rollout(mdp, pi, n=3000, length=30, rng=rng)
    est = MaxEntIRL(mdp, alpha=0.0).fit(traj)
    assert est.converged_
    # identifiable up to a constant reward offset (the policy ignores it)
    ones = np.linalg.lstsq(Phi, np.ones(20), rcond=None)[0]
    resid = Phi @ ones - 1.0
    assert np.abs(resid).max() > 0.1  # no exact constant direction in these features
    np.testing.assert_allclose(est.coef_, theta_true, atol=0.15)
    R_hat, R_true = est.reward(Phi), Phi @ theta_true
    c = np.corrcoef(R_hat - R_hat.mean(), R_true - R_true.mean())[0, 1]
    assert c > 0.995
    np.testing.assert_allclose(est.policy_, pi, atol=0.03)


def test_maxent_on_a_grid_prefers_the_demonstrated_goal():
    # 1 x 6 corridor; demos walk right to the end and stay; feature = one-hot
    mdp = dmirl.grid_mdp(1, 6, np.eye(6), gamma=0.9)
    _, pol = dmirl.solve(mdp, np.arange(6.0))
    traj = dmirl.rollout(mdp, pol, n=20, length=12, rng=0)
    est = MaxEntIRL(mdp, alpha=1e-2).fit(traj)
    R = est.reward(np.eye(6))
    assert np.argmax(R) == 5
    assert dmirl.learning_score(mdp, np.arange(6.0), R) == pytest.approx(1.0)


def test_score_filtered_maxent_keeps_the_top_fraction_with_ties():
    mdp = dmirl.grid_mdp(2, 3, np.eye(6), gamma=0.9)
    traj = dmirl.rollout(mdp, "random", n=6, length=5, rng=1)
    scores = np.array([1.0, 5.0, 3.0, 5.0, 3.0, 0.0])
    est = ScoreFilteredMaxEnt(mdp, top_fraction=0.5).fit(traj, scores)
    assert sorted(est.kept_.tolist()) == [1, 2, 3, 4]  # 3rd best ties with the 4th
    ref = MaxEntIRL(mdp).fit(traj.subset(est.kept_))
    np.testing.assert_allclose(est.coef_, ref.coef_)
    est = ScoreFilteredMaxEnt(mdp, top_fraction=1 / 3).fit(traj, scores)
    assert sorted(est.kept_.tolist()) == [1, 3]


def test_lbfgs_and_newton_agree():
    mdp = dmirl.random_mdp(15, 3, 3, gamma=0.9, deterministic=True, rng=2)
    traj = dmirl.rollout(mdp, "random", n=20, length=10, rng=3)
    a = MaxEntIRL(mdp, alpha=0.1, solver="newton").fit(traj)
    b = MaxEntIRL(mdp, alpha=0.1, solver="lbfgs", tol=1e-9).fit(traj)
    np.testing.assert_allclose(a.coef_, b.coef_, atol=1e-5)


def test_feature_scaling_std_reports_original_units():
    mdp = dmirl.random_mdp(15, 3, 3, gamma=0.9, deterministic=True, rng=2)
    traj = dmirl.rollout(mdp, "random", n=20, length=10, rng=3)
    Phi = np.asarray(mdp.features)
    a = MaxEntIRL(mdp, alpha=0.0, feature_scale="std").fit(traj)
    b = MaxEntIRL(mdp, alpha=0.0).fit(traj)
    np.testing.assert_allclose(a.reward(Phi), b.reward(Phi), atol=1e-5)


def test_features_override_and_sparse_features():
    mdp = dmirl.random_mdp(10, 2, 2, gamma=0.9, deterministic=True, rng=2)
    traj = dmirl.rollout(mdp, "random", n=10, length=10, rng=3)
    Phi = np.random.default_rng(0).random((10, 3))
    a = MaxEntIRL(mdp, features=Phi).fit(traj)
    b = MaxEntIRL(mdp.with_features(sp.csr_matrix(Phi))).fit(traj)
    assert a.coef_.shape == (3,)
    np.testing.assert_allclose(a.coef_, b.coef_)


def test_bad_inputs_give_one_line_errors():
    mdp = dmirl.random_mdp(5, 2, 2, gamma=0.9, deterministic=False, rng=0)
    with pytest.raises(TypeError, match="mdp"):
        MaxEntIRL("grid").fit([[0, 1]])
    with pytest.raises(ValueError, match="alpha"):
        MaxEntIRL(mdp, alpha=-1).fit([[0, 1]])
    with pytest.raises(ValueError, match="needs the demonstrated actions"):
        MaxEntIRL(mdp).fit([[0, 1, 2]])
    det = dmirl.TabularMDP(np.array([[1, 2, 0], [0, 1, 2]]), np.eye(3), 0.9)
    with pytest.raises(ValueError, match="impossible in the learner's MDP"):
        MaxEntIRL(det).fit([[0, 2]])
    with pytest.raises(ValueError, match="out of range"):
        MaxEntIRL(det).fit([[0, 7]])
    with pytest.raises(ValueError, match="top_fraction"):
        ScoreFilteredMaxEnt(det, top_fraction=0).fit([[0, 1]], [1.0])
    with pytest.raises(ValueError, match="scores"):
        ScoreFilteredMaxEnt(det).fit([[0, 1], [1, 2]], [1.0])


def test_warm_start_reaches_the_same_optimum():
    mdp = dmirl.random_mdp(15, 3, 3, gamma=0.9, deterministic=True, rng=2)
    traj = dmirl.rollout(mdp, "random", n=20, length=10, rng=3)
    warm = MaxEntIRL(mdp, alpha=0.1, warm_start=True)
    warm.fit(traj.subset(np.arange(10)))
    warm.fit(traj)
    cold = MaxEntIRL(mdp, alpha=0.1).fit(traj)
    np.testing.assert_allclose(warm.coef_, cold.coef_, atol=1e-6)
