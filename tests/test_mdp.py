import warnings

import mdptoolbox.mdp as mdptoolbox
import numpy as np
import pytest
import scipy.sparse as sp

import dmirl
from dmirl import _fast
from dmirl.mdp import GRID_ACTIONS, discounted_occupancy, grid_next_states, random_mdp


@pytest.fixture(autouse=True, params=["compiled", "numpy"])
def solver_path(request, monkeypatch):
    """Run every test here on both deterministic paths: numba kernels and pure numpy."""
    if request.param == "compiled":
        if not _fast.available():
            pytest.skip("numba is not installed (the 'fast' extra)")
    else:
        monkeypatch.setattr(_fast, "available", lambda: False)
    return request.param


def _dense_P(mdp):
    return np.stack([P.toarray() for P in mdp.P])


def _exact_optimal_values(mdp, R):
    """Independent reference: brute-force policy iteration with dense solves."""
    P = _dense_P(mdp)
    S = mdp.n_states
    pol = np.zeros(S, dtype=int)
    for _ in range(1000):
        Ppi = P[pol, np.arange(S)]
        V = np.linalg.solve(np.eye(S) - mdp.gamma * Ppi, R)
        Q = R[None] + mdp.gamma * P @ V
        new = Q.argmax(axis=0)
        if np.all(Q[new, np.arange(S)] <= V + 1e-12):
            return V
        pol = np.where(Q.max(axis=0) > V + 1e-12, new, pol)
    raise AssertionError("reference policy iteration did not converge")


@pytest.mark.parametrize("deterministic", [True, False])
@pytest.mark.parametrize("seed", range(4))
def test_solve_matches_exact_dense_policy_iteration(deterministic, seed):
    mdp = random_mdp(40, 3, 4, gamma=0.9, deterministic=deterministic, rng=seed)
    R = np.random.default_rng(seed).normal(size=40)
    V, pol = dmirl.solve(mdp, R)
    np.testing.assert_allclose(V, _exact_optimal_values(mdp, R), atol=1e-9)
    # the returned values are the exact values of the returned policy
    np.testing.assert_allclose(dmirl.policy_values(mdp, pol, R), V, atol=1e-9)


@pytest.mark.parametrize("deterministic", [True, False])
def test_solve_agrees_with_pymdptoolbox(deterministic):
    mdp = random_mdp(60, 4, 3, gamma=0.95, deterministic=deterministic, rng=7)
    R = np.random.default_rng(1).normal(size=60)
    V, pol = dmirl.solve(mdp, R)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        vi = mdptoolbox.ValueIteration(list(mdp.P), R, 0.95, epsilon=1e-13,
                                       max_iter=100_000)
        vi.run()
        pi = mdptoolbox.PolicyIteration(list(mdp.P), R, 0.95, eval_type=0)
        pi.run()
    np.testing.assert_allclose(V, np.array(vi.V), atol=1e-7)
    np.testing.assert_allclose(V, np.array(pi.V), atol=1e-9)


def test_policy_values_agrees_with_pymdptoolbox_and_dense_solve():
    mdp = random_mdp(50, 3, 2, gamma=0.8, rng=3)
    R = np.random.default_rng(0).normal(size=50)
    pol = np.random.default_rng(1).integers(0, 3, size=50)
    ev = mdptoolbox.PolicyIteration(list(mdp.P), R, 0.8, policy0=pol, eval_type=0)
    Vtb = np.array(ev._evalPolicyMatrix() or ev.V)
    P = _dense_P(mdp)[pol, np.arange(50)]
    Vd = np.linalg.solve(np.eye(50) - 0.8 * P, R)
    np.testing.assert_allclose(dmirl.policy_values(mdp, pol, R), Vd, atol=1e-10)
    np.testing.assert_allclose(Vtb, Vd, atol=1e-10)


def test_policy_values_stochastic_policy_is_mixture_of_dynamics():
    mdp = random_mdp(30, 2, 2, gamma=0.9, rng=5)
    pi = np.random.default_rng(2).dirichlet([1, 1], size=30)
    R = np.arange(30.0)
    P = _dense_P(mdp)
    Ppi = pi[:, 0, None] * P[0] + pi[:, 1, None] * P[1]
    np.testing.assert_allclose(dmirl.policy_values(mdp, pi, R),
                               np.linalg.solve(np.eye(30) - 0.9 * Ppi, R), atol=1e-10)


def test_deterministic_and_sparse_forms_give_the_same_answers():
    det = random_mdp(80, 4, 3, gamma=0.95, deterministic=True, rng=11)
    sto = dmirl.TabularMDP(list(det.P), det.features, det.gamma)
    R = np.random.default_rng(3).normal(size=80)
    Vd, pd = dmirl.solve(det, R)
    Vs, ps = dmirl.solve(sto, R)
    np.testing.assert_allclose(Vd, Vs, atol=1e-9)
    np.testing.assert_allclose(dmirl.feature_expectations(det, pd),
                               dmirl.feature_expectations(sto, ps), atol=1e-9)


def test_both_solver_paths_agree_exactly_on_grids():
    rng = np.random.default_rng(5)
    mdp = dmirl.grid_mdp(12, 17, rng.random((204, 4)), 0.97)
    R = rng.normal(size=(204, 6))
    R[:, 0] = 1.0  # all ties
    V1, p1 = dmirl.solve(mdp, R)
    from dmirl.mdp import _solve_deterministic
    scale = np.abs(R).max(axis=0) / 0.03
    V2, p2 = _solve_deterministic(mdp.next_state, R, 0.97, 1e-10 * scale, 1e-12 * scale,
                                  10_000)
    np.testing.assert_allclose(V1, V2, atol=1e-9)
    np.testing.assert_array_equal(p1, p2)


def test_batched_solve_equals_column_by_column():
    mdp = dmirl.grid_mdp(6, 7, np.random.default_rng(0).random((42, 3)), 0.9)
    R = np.random.default_rng(1).normal(size=(42, 9))
    V, pol = dmirl.solve(mdp, R)
    assert V.shape == (42, 9) and pol.shape == (42, 9)
    for j in range(9):
        Vj, pj = dmirl.solve(mdp, R[:, j])
        np.testing.assert_allclose(V[:, j], Vj, atol=1e-10)
        np.testing.assert_array_equal(pol[:, j], pj)


def test_feature_expectations_adjoint_equals_per_state_solve():
    mdp = random_mdp(25, 3, 6, gamma=0.9, rng=2)
    pol = np.random.default_rng(0).integers(0, 3, size=25)
    mu = dmirl.feature_expectations(mdp, pol)
    per = dmirl.feature_expectations(mdp, pol, per_state=True)
    P = _dense_P(mdp)[pol, np.arange(25)]
    ref = np.linalg.solve(np.eye(25) - 0.9 * P, mdp.features)
    np.testing.assert_allclose(per, ref, atol=1e-10)
    np.testing.assert_allclose(mu, mdp.start @ ref, atol=1e-10)


def test_feature_expectations_accepts_sparse_features():
    Phi = sp.random(30, 200, density=0.05, random_state=0, format="csr")
    mdp = dmirl.grid_mdp(5, 6, Phi, 0.9)
    pol = np.zeros(30, dtype=int)
    dense = mdp.with_features(Phi.toarray())
    np.testing.assert_allclose(dmirl.feature_expectations(mdp, pol),
                               dmirl.feature_expectations(dense, pol), atol=1e-12)


def test_occupancy_sums_to_horizon_and_matches_dense():
    mdp = random_mdp(20, 2, 1, gamma=0.7, deterministic=True, rng=9)
    pol = np.ones(20, dtype=int)
    x = discounted_occupancy(mdp, pol)
    assert x.sum() == pytest.approx(1 / 0.3)
    P = _dense_P(mdp)[pol, np.arange(20)]
    np.testing.assert_allclose(x, np.linalg.solve((np.eye(20) - 0.7 * P).T, mdp.start))


def test_grid_moves_are_row_major_clockwise_and_clamped():
    nxt = grid_next_states(3, 4)
    assert GRID_ACTIONS == ("up", "right", "down", "left")
    s = 1 * 4 + 2  # row 1, col 2
    assert list(nxt[:, s]) == [0 * 4 + 2, 1 * 4 + 3, 2 * 4 + 2, 1 * 4 + 1]
    assert list(nxt[:, 0]) == [0, 1, 4, 0]  # top-left corner stays put up and left
    assert list(nxt[:, 11]) == [7, 11, 11, 10]


def test_grid_optimal_policy_walks_to_the_best_cell():
    H, W = 5, 5
    R = np.zeros(25)
    R[2 * 5 + 4] = 1.0  # row 2, col 4
    mdp = dmirl.grid_mdp(H, W, np.eye(25), 0.9)
    V, pol = dmirl.solve(mdp, R)
    assert pol[2 * 5 + 0] == 1  # go right along the row
    assert pol[0 * 5 + 4] == 2  # go down the column
    assert V[2 * 5 + 4] == pytest.approx(1 / (1 - 0.9))


def test_constant_reward_breaks_ties_towards_action_zero():
    mdp = dmirl.grid_mdp(4, 4, np.ones((16, 1)), 0.9)
    _, pol = dmirl.solve(mdp, np.full(16, 3.0))
    assert np.all(pol == 0)


def test_mdp_is_immutable_and_inputs_are_not_mutated():
    nxt = grid_next_states(2, 2)
    before = nxt.copy()
    Phi = np.ones((4, 2))
    mdp = dmirl.TabularMDP(nxt, Phi, 0.5)
    nxt[0, 0] = 3
    Phi[0, 0] = 99
    assert mdp.next_state[0, 0] == before[0, 0] and mdp.features[0, 0] == 1
    with pytest.raises(ValueError):
        mdp.features[0, 0] = 5
    R = np.arange(4.0)
    R0 = R.copy()
    dmirl.solve(mdp, R)
    np.testing.assert_array_equal(R, R0)


@pytest.mark.parametrize("gamma", [1.0, -0.1, float("nan"), 1.5])
def test_gamma_out_of_range_is_rejected(gamma):
    with pytest.raises(ValueError, match="gamma"):
        dmirl.grid_mdp(2, 2, np.ones((4, 1)), gamma)


def test_bad_transitions_are_named():
    Phi = np.ones((3, 1))
    with pytest.raises(ValueError, match=r"transitions\[1\]: rows must sum to 1"):
        dmirl.TabularMDP([np.eye(3), np.full((3, 3), 0.5)], Phi, 0.9)
    with pytest.raises(ValueError, match="negative"):
        dmirl.TabularMDP([np.array([[1.5, -0.5, 0], [0, 1, 0], [0, 0, 1]])], Phi, 0.9)
    with pytest.raises(ValueError, match=r"next states must lie in \[0, 3\)"):
        dmirl.TabularMDP(np.array([[0, 1, 3]]), Phi, 0.9)
    with pytest.raises(ValueError, match="square"):
        dmirl.TabularMDP([np.ones((3, 2)) / 2], Phi, 0.9)


def test_bad_features_and_start_are_named():
    nxt = grid_next_states(2, 2)
    with pytest.raises(ValueError, match="features: 1 value is not finite"):
        dmirl.TabularMDP(nxt, np.array([[1.0], [np.nan], [0], [0]]), 0.9)
    with pytest.raises(ValueError, match="features: has 3 rows but the MDP has 4"):
        dmirl.TabularMDP(nxt, np.ones((3, 1)), 0.9)
    with pytest.raises(ValueError, match="start: must sum to 1"):
        dmirl.TabularMDP(nxt, np.ones((4, 1)), 0.9, start=np.ones(4))
    with pytest.raises(TypeError, match="features: expected numeric"):
        dmirl.TabularMDP(nxt, np.array([["a"], ["b"], ["c"], ["d"]]), 0.9)


def test_bad_rewards_and_policies_are_named():
    mdp = dmirl.grid_mdp(2, 2, np.ones((4, 1)), 0.9)
    with pytest.raises(ValueError, match="reward: has 3 rows"):
        dmirl.solve(mdp, np.ones(3))
    with pytest.raises(ValueError, match="reward: 1 value is not finite"):
        dmirl.solve(mdp, np.array([0, np.inf, 0, 0]))
    with pytest.raises(ValueError, match=r"policy: values must be < 4"):
        dmirl.policy_values(mdp, np.array([0, 1, 2, 4]), np.ones(4))
    with pytest.raises(ValueError, match="rows of a stochastic"):
        dmirl.policy_values(mdp, np.full((4, 4), 0.3), np.ones(4))
