"""solve: optimal values and canonical policies on every path, iteration caps, fallbacks."""

import warnings

import mdptoolbox.mdp as mdptoolbox
import numpy as np
import pytest
import scipy.sparse as sp

import dmirl
from dmirl.mdp import SolverConvergenceWarning, discounted_occupancy, random_mdp

from .helpers import (
    dense_P,
    exact_optimal_values,
    mdp_with_teleport_rows,
    relative_certificate,
    slippery_grid,
)


@pytest.mark.parametrize("deterministic", [True, False])
@pytest.mark.parametrize("seed", range(4))
def test_solve_matches_exact_dense_policy_iteration(deterministic, seed):
    mdp = random_mdp(40, 3, 4, gamma=0.9, deterministic=deterministic, rng=seed)
    R = np.random.default_rng(seed).normal(size=40)
    V, pol = dmirl.solve(mdp, R)
    np.testing.assert_allclose(V, exact_optimal_values(mdp, R), atol=1e-9)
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


def test_deterministic_and_sparse_forms_give_the_same_answers():
    det = random_mdp(80, 4, 3, gamma=0.95, deterministic=True, rng=11)
    sto = dmirl.TabularMDP(list(det.P), det.features, det.gamma)
    R = np.random.default_rng(3).normal(size=80)
    Vd, pd = dmirl.solve(det, R)
    Vs, ps = dmirl.solve(sto, R)
    np.testing.assert_allclose(Vd, Vs, atol=1e-9)
    np.testing.assert_allclose(dmirl.feature_expectations(det, pd),
                               dmirl.feature_expectations(sto, ps), atol=1e-9)


def test_batched_solve_equals_column_by_column():
    mdp = dmirl.grid_mdp(6, 7, np.random.default_rng(0).random((42, 3)), 0.9)
    R = np.random.default_rng(1).normal(size=(42, 9))
    V, pol = dmirl.solve(mdp, R)
    assert V.shape == (42, 9) and pol.shape == (42, 9)
    for j in range(9):
        Vj, pj = dmirl.solve(mdp, R[:, j])
        np.testing.assert_allclose(V[:, j], Vj, atol=1e-10)
        np.testing.assert_array_equal(pol[:, j], pj)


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


# ---------------------------------------------------------------------------
# ties: the lowest action index among near-optimal actions, on every path



def _tie_tol(R, gamma):
    scale = np.abs(R).max() / (1 - gamma)
    return 1e-12 * (scale if scale > 0 else 1.0)


def _canonical_from_values(mdp, R, V):
    """Lowest action whose dense Q is within the documented tolerance of the best."""
    Q = R[None] + mdp.gamma * (dense_P(mdp) @ V)
    return np.argmax(Q >= Q.max(axis=0) - _tie_tol(R, mdp.gamma), axis=0)


def _brute_force_optimum(mdp, R):
    """Oracle for tiny MDPs: every deterministic policy evaluated by a dense solve.

    V* is the elementwise maximum over all A^S policies (an optimal policy
    dominates every other in every state).
    """
    import itertools

    P = dense_P(mdp)
    S, A = mdp.n_states, mdp.n_actions
    best = np.full(S, -np.inf)
    for pol in itertools.product(range(A), repeat=S):
        Ppi = P[list(pol), np.arange(S)]
        best = np.maximum(best, np.linalg.solve(np.eye(S) - mdp.gamma * Ppi, R))
    return best, _canonical_from_values(mdp, R, best)


def _value_iteration_to_machine_precision(mdp, R):
    """Oracle for larger MDPs: plain value iteration until V stops changing."""
    mats = [sp.csr_matrix(P) for P in mdp.P]
    V = R.copy()
    for _ in range(100_000):
        Vn = R + mdp.gamma * np.max([P @ V for P in mats], axis=0)
        if np.max(np.abs(Vn - V)) <= 1e-15 * max(1.0, np.abs(Vn).max()):
            return Vn
        V = Vn
    raise AssertionError("oracle value iteration did not settle")


@pytest.mark.parametrize("seed", range(3))
def test_the_four_action_greedy_step_agrees_with_the_general_one(seed):
    # grids take an unrolled greedy step (four actions); a copy of action 3
    # as a fifth action takes the general one and can never win a tie
    rng = np.random.default_rng(seed)
    H, W = 9, 11
    R = np.round(rng.normal(size=H * W), 1)  # rounded: many exact ties
    mdp = dmirl.grid_mdp(H, W, np.ones((H * W, 1)), 0.9)
    five = dmirl.TabularMDP(np.vstack([mdp.next_state, mdp.next_state[3]]),
                            np.ones((H * W, 1)), 0.9)
    V4, p4 = dmirl.solve(mdp, R)
    V5, p5 = dmirl.solve(five, R)
    np.testing.assert_array_equal(p4, p5)
    np.testing.assert_array_equal(V4, V5)
    np.testing.assert_array_equal(p4, _canonical_from_values(mdp, R, V4))


def test_an_exact_tie_takes_action_zero():
    mdp = dmirl.TabularMDP(np.array([[2, 4, 3, 3, 4], [1, 4, 3, 3, 4]]), np.eye(5), 0.5)
    R = np.array([0, 1, 0, 1, 0.0])
    # V(2) = 0.5 * V(3) = 1 = V(1): actions 0 and 1 tie exactly in state 0
    V, pol = dmirl.solve(mdp, R)
    assert pol[0] == 0
    np.testing.assert_allclose(V, [0.5, 1, 1, 2, 0], atol=1e-14)
    Vs, ps = dmirl.solve(dmirl.TabularMDP(list(mdp.P), np.eye(5), 0.5), R)
    assert ps[0] == 0
    np.testing.assert_allclose(Vs, V, atol=1e-14)


@pytest.mark.parametrize("stochastic_form", [False, True])
def test_a_learned_reward_with_ties_scores_one_on_every_path(stochastic_form):
    nxt = np.array([[2, 4, 3, 3, 4], [1, 4, 3, 3, 4]])
    trans = list(dmirl.TabularMDP(nxt, np.eye(5), 0.1).P) if stochastic_form else nxt
    mdp = dmirl.TabularMDP(trans, np.eye(5), 0.1, start=0)
    # the learned reward ties both actions in state 0 (0.1 * 1 either way); the
    # lowest index walks 0 -> 2 -> 3, the true optimum, so f = 1 exactly
    f = dmirl.learning_score(mdp, np.eye(5)[3], np.array([0, 1, 0, 9, 0.0]))
    assert f == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("deterministic", [True, False])
@pytest.mark.parametrize("seed", range(6))
def test_solve_matches_brute_force_on_tie_rich_tiny_mdps(deterministic, seed):
    rng = np.random.default_rng(100 + seed)
    S, A = 6, 3
    if deterministic:
        trans = rng.integers(0, S, size=(A, S))
    else:  # probabilities in halves, so that ties are exact
        trans = []
        for _ in range(A):
            P = np.zeros((S, S))
            for s in range(S):
                i, j = rng.integers(0, S, size=2)
                P[s, i] += 0.5
                P[s, j] += 0.5
            trans.append(P)
    mdp = dmirl.TabularMDP(trans, np.eye(S), 0.5)
    R = rng.integers(0, 3, size=(S, 4)).astype(float)
    R[:, 0] = 1.0  # a constant reward: every action ties everywhere
    V, pol = dmirl.solve(mdp, R)
    for j in range(R.shape[1]):
        Vb, pb = _brute_force_optimum(mdp, R[:, j])
        np.testing.assert_allclose(V[:, j], Vb, atol=1e-12)
        np.testing.assert_array_equal(pol[:, j], pb)
    assert np.all(pol[:, 0] == 0)


@pytest.mark.parametrize("slippery", [False, True])
def test_solve_matches_value_iteration_on_one_hot_class_grids(slippery):
    H, W, k = 30, 45, 4
    rng = np.random.default_rng(7 if slippery else 3)
    n_rewards = 3 if slippery else 4
    labels = rng.integers(0, k, size=(H * W, n_rewards))
    if slippery:
        # classes by row: mirror-symmetric, so left and right tie in the middle column
        labels[:, :2] = (np.arange(H * W) // W % k)[:, None]
    W_int = rng.integers(-2, 3, size=(k, n_rewards)).astype(float)
    W_int[:, 1] = 2.0  # a constant reward: every action ties everywhere
    R = W_int[labels, np.arange(n_rewards)]  # one-hot class features @ integer weights
    Phi = np.eye(k)[labels[:, 0]]
    mdp = (slippery_grid(H, W, Phi, 0.95) if slippery else dmirl.grid_mdp(H, W, Phi, 0.95))
    V, pol = dmirl.solve(mdp, R)
    n_ties = 0
    for j in range(n_rewards):
        Vo = _value_iteration_to_machine_precision(mdp, R[:, j])
        po = _canonical_from_values(mdp, R[:, j], Vo)
        np.testing.assert_allclose(V[:, j], Vo, atol=1e-10 * np.abs(Vo).max())
        np.testing.assert_array_equal(pol[:, j], po)
        Q = R[None, :, j] + 0.95 * (dense_P(mdp) @ Vo)
        n_ties += int(np.sum(np.sum(Q >= Q.max(axis=0) - _tie_tol(R[:, j], 0.95), axis=0) > 1))
    assert n_ties > 50  # the case is tie-rich, so the rule is exercised


# ---------------------------------------------------------------------------
# iteration caps


@pytest.mark.parametrize("slippery", [False, True])
def test_iteration_cap_warns_and_returns_exact_values_of_the_policy(slippery):
    H, W = 8, 9
    R = np.zeros(H * W)
    R[-1] = 1.0  # one far goal: one policy-iteration step cannot reach the optimum
    Phi = np.ones((H * W, 1))
    mdp = slippery_grid(H, W, Phi, 0.9) if slippery else dmirl.grid_mdp(H, W, Phi, 0.9)
    with pytest.warns(SolverConvergenceWarning, match="max_iter=1"):
        V, pol = dmirl.solve(mdp, np.column_stack([R, np.ones(H * W)]), max_iter=1)
    assert np.all(np.isfinite(V))
    P = dense_P(mdp)
    for j in range(2):
        Ppi = P[pol[:, j], np.arange(H * W)]
        exact = np.linalg.solve(np.eye(H * W) - 0.9 * Ppi, [R, np.ones(H * W)][j])
        np.testing.assert_allclose(V[:, j], exact, atol=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("error", SolverConvergenceWarning)
        V2, _ = dmirl.solve(mdp, R)
    assert V2[0] > V[0, 0] + 1e-9  # the capped policy is not optimal


def test_max_iter_is_validated():
    mdp = dmirl.grid_mdp(2, 2, np.ones((4, 1)), 0.9)
    with pytest.raises(ValueError, match="max_iter: must be a positive integer"):
        dmirl.solve(mdp, np.ones(4), max_iter=0)


def _corridor(length):
    """States 0 .. length-1 in a row; action 0 stays, action 1 moves right (the end stays)."""
    stay = np.arange(length)
    right = np.minimum(stay + 1, length - 1)
    return dmirl.TabularMDP(np.stack([stay, right]), np.ones((length, 1)), 0.9)


@pytest.mark.parametrize("length", [4, 12])
def test_iteration_cap_allows_exactly_max_iter_evaluations(length, solver_path):
    # The reward is at the corridor's right end. The start policy moves right
    # in the states next to the end: one on the compiled path (greedy for the
    # successor's reward), two on the numpy path (greedy after one sweep of
    # value iteration, where tol=1 stops its warm start). Each Howard step turns
    # one more state to the right, and a last evaluation finds nothing to improve.
    R = np.zeros(length)
    R[-1] = 1.0
    mdp = _corridor(length)
    needed = length - 1 if solver_path == "compiled" else length - 2
    with warnings.catch_warnings():
        warnings.simplefilter("error", SolverConvergenceWarning)
        V, pol = dmirl.solve(mdp, R, tol=1.0, max_iter=needed)
    assert np.all(pol[:-1] == 1)
    np.testing.assert_allclose(V, exact_optimal_values(mdp, R), atol=1e-12)
    with pytest.warns(SolverConvergenceWarning, match=f"max_iter={needed - 1} "):
        dmirl.solve(mdp, R, tol=1.0, max_iter=needed - 1)


# ---------------------------------------------------------------------------
# stochastic MDPs: certified iterative solves


@pytest.mark.parametrize("gamma", [0.5, 0.9, 0.99])
@pytest.mark.parametrize("seed", range(3))
def test_stochastic_solve_is_exact_against_dense_linear_algebra(gamma, seed):
    mdp = random_mdp(60, 4, 2, gamma=gamma, branching=5, rng=seed)
    R = np.random.default_rng(seed).normal(size=(60, 3))
    V, pol = dmirl.solve(mdp, R)
    for j in range(3):
        np.testing.assert_allclose(V[:, j], exact_optimal_values(mdp, R[:, j]),
                                   atol=1e-10 * np.abs(R[:, j]).max() / (1 - gamma))
        gap, res = relative_certificate(mdp, R[:, j], V[:, j], pol[:, j])
        assert gap < 1e-10 and res < 1e-10


@pytest.mark.parametrize("kind", ["slippery grid", "random"])
def test_stochastic_solve_matches_pymdptoolbox_policy_iteration(kind):
    rng = np.random.default_rng(11)
    if kind == "random":
        mdp = random_mdp(400, 4, 3, gamma=0.95, branching=5, rng=12)
    else:
        mdp = slippery_grid(20, 25, rng.dirichlet(np.ones(5) * 0.3, size=500), 0.95)
    R = np.asarray(mdp.features) @ np.array([10.0, 1.0, -5.0, 0.0, -10.0][:mdp.n_features])
    V, pol = dmirl.solve(mdp, R)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pi = mdptoolbox.PolicyIteration(list(mdp.P), R, 0.95, eval_type=0)
        pi.run()
    scale = np.abs(R).max() / 0.05
    np.testing.assert_allclose(V, np.array(pi.V), atol=1e-10 * scale)
    gap, res = relative_certificate(mdp, R, V, pol)
    assert gap < 1e-10 and res < 1e-10


def test_solve_values_and_occupancy_are_exact_with_overflowing_rows():
    mdp = mdp_with_teleport_rows()
    S = mdp.n_states
    R = np.random.default_rng(4).normal(size=(S, 2))
    # make teleporting the best action at states 5 and 40: it leads mostly to
    # the high-numbered states (the part of its row in the overflow), which
    # pay well; the other actions lead to poor states
    P = dense_P(mdp)
    R[S // 4:] += 5.0
    for a_tp, s_tp in ((1, 5), (2, 40)):
        for a in range(mdp.n_actions):
            if a != a_tp:
                R[np.flatnonzero(P[a, s_tp]), :] = -3.0
    V, pol = dmirl.solve(mdp, R)
    assert pol[5, 0] == 1 and pol[40, 0] == 2
    for j in range(2):
        np.testing.assert_allclose(V[:, j], exact_optimal_values(mdp, R[:, j]),
                                   atol=1e-10 * np.abs(R[:, j]).max() / (1 - mdp.gamma))
        gap, res = relative_certificate(mdp, R[:, j], V[:, j], pol[:, j])
        assert gap < 1e-10 and res < 1e-10
    # a deterministic policy through the teleport rows: values and the adjoint
    det = pol[:, 0].copy()
    det[5], det[40] = 1, 2
    M = np.eye(S) - mdp.gamma * dense_P(mdp)[det, np.arange(S)]
    np.testing.assert_allclose(dmirl.policy_values(mdp, det, R), np.linalg.solve(M, R),
                               atol=1e-12 * np.abs(R).max() / (1 - mdp.gamma))
    np.testing.assert_allclose(discounted_occupancy(mdp, det),
                               np.linalg.solve(M.T, mdp.start), atol=1e-12 / (1 - mdp.gamma))


def test_iterative_evaluations_that_run_out_of_products_fall_back_to_lu(monkeypatch):
    # four products cannot certify anything here: every evaluation must end in
    # the sparse LU fallback, and the answers must still be exact
    monkeypatch.setattr("dmirl.mdp.evaluation.max_matvecs", lambda gamma: 4)
    monkeypatch.setattr("dmirl.mdp.control.max_matvecs", lambda gamma: 4)
    mdp = random_mdp(50, 3, 2, gamma=0.97, branching=4, rng=8)
    R = np.random.default_rng(9).normal(size=(50, 2))
    V, pol = dmirl.solve(mdp, R)
    for j in range(2):
        np.testing.assert_allclose(V[:, j], exact_optimal_values(mdp, R[:, j]),
                                   atol=1e-10 * np.abs(R[:, j]).max() / (1 - mdp.gamma))
    M = np.eye(50) - mdp.gamma * dense_P(mdp)[pol[:, 0], np.arange(50)]
    np.testing.assert_allclose(dmirl.policy_values(mdp, pol[:, 0], R), np.linalg.solve(M, R),
                               atol=1e-12 * np.abs(R).max() / (1 - mdp.gamma))
    np.testing.assert_allclose(discounted_occupancy(mdp, pol[:, 0]),
                               np.linalg.solve(M.T, mdp.start), atol=1e-12 / (1 - mdp.gamma))
