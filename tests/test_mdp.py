import warnings

import mdptoolbox.mdp as mdptoolbox
import numpy as np
import pytest
import scipy.sparse as sp

import dmirl
from dmirl import _fast
from dmirl.mdp import (
    GRID_ACTIONS,
    SolverConvergenceWarning,
    _ell_stack,
    discounted_occupancy,
    grid_next_states,
    random_mdp,
    stacked_transitions,
)


@pytest.fixture(autouse=True, params=["compiled", "numpy"])
def solver_path(request, monkeypatch):
    """Run every test here on both solver paths: numba kernels and pure numpy.

    The compiled path is switched off by monkeypatching ``_fast.available``;
    outside the tests, ``DMIRL_NO_NUMBA=1`` in the environment does the same.
    """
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


# ---------------------------------------------------------------------------
# ties: the lowest action index among near-optimal actions, on every path


def _tie_tol(R, gamma):
    scale = np.abs(R).max() / (1 - gamma)
    return 1e-12 * (scale if scale > 0 else 1.0)


def _canonical_from_values(mdp, R, V):
    """Lowest action whose dense Q is within the documented tolerance of the best."""
    Q = R[None] + mdp.gamma * (_dense_P(mdp) @ V)
    return np.argmax(Q >= Q.max(axis=0) - _tie_tol(R, mdp.gamma), axis=0)


def _brute_force_optimum(mdp, R):
    """Oracle for tiny MDPs: every deterministic policy evaluated by a dense solve.

    V* is the elementwise maximum over all A^S policies (an optimal policy
    dominates every other in every state).
    """
    import itertools

    P = _dense_P(mdp)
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


def _slippery_grid(H, W, features, gamma, p_slip=0.5):
    """The intended move w.p. 1 - p_slip, else one of the 4 moves or staying, uniformly."""
    nxt = grid_next_states(H, W)
    S = H * W
    succ = np.vstack([nxt, np.arange(S)])  # (5, S)
    mats = []
    for a in range(4):
        cols = np.vstack([nxt[a][None], succ]).T.ravel()
        vals = np.tile([1 - p_slip] + [p_slip / 5] * 5, S)
        mats.append(sp.csr_matrix((vals, (np.repeat(np.arange(S), 6), cols)), shape=(S, S)))
    return dmirl.TabularMDP(mats, features, gamma)


def test_issue_tie_reproduction_takes_action_zero():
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
def test_issue_learning_score_reproduction_is_one_on_every_path(stochastic_form):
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
    mdp = (_slippery_grid(H, W, Phi, 0.95) if slippery else dmirl.grid_mdp(H, W, Phi, 0.95))
    V, pol = dmirl.solve(mdp, R)
    n_ties = 0
    for j in range(n_rewards):
        Vo = _value_iteration_to_machine_precision(mdp, R[:, j])
        po = _canonical_from_values(mdp, R[:, j], Vo)
        np.testing.assert_allclose(V[:, j], Vo, atol=1e-10 * np.abs(Vo).max())
        np.testing.assert_array_equal(pol[:, j], po)
        Q = R[None, :, j] + 0.95 * (_dense_P(mdp) @ Vo)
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
    mdp = _slippery_grid(H, W, Phi, 0.9) if slippery else dmirl.grid_mdp(H, W, Phi, 0.9)
    with pytest.warns(SolverConvergenceWarning, match="max_iter=1"):
        V, pol = dmirl.solve(mdp, np.column_stack([R, np.ones(H * W)]), max_iter=1)
    assert np.all(np.isfinite(V))
    P = _dense_P(mdp)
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


# ---------------------------------------------------------------------------
# sampling successors


class _FixedUniforms(np.random.Generator):
    """A Generator whose ``random`` returns prescribed numbers (to probe inverse CDFs)."""

    def __init__(self, u):
        super().__init__(np.random.PCG64(0))
        self.u = np.asarray(u, dtype=float)

    def random(self, size=None, dtype=np.float64, out=None):
        assert size == self.u.shape[0]
        return self.u


def test_rollout_keeps_tiny_probabilities_exact_in_a_million_row_mdp(solver_path):
    if solver_path == "compiled":
        pytest.skip("sampling does not depend on the solver path; run once")
    # 4 x 250,000 = 10^6 (s, a) rows; the probed row comes last, where one
    # cumulative sum over the whole stacked matrix is near 10^6.
    S = 250_000
    eye = sp.identity(S, format="csr")
    last = sp.lil_matrix((S, S))
    last.setdiag(1.0)
    p = np.array([1e-9, 2e-9, 3e-9, 1 - 6e-9])
    last[S - 1, S - 1] = 0.0
    last[S - 1, [0, 1, 2, 3]] = p
    mdp = dmirl.TabularMDP([eye, eye, eye, sp.csr_matrix(last)], np.ones((S, 1)), 0.9)
    start = np.full(1, S - 1)
    pol = np.full(S, 3)

    def successor(u):
        g = _FixedUniforms(u)
        u = np.atleast_1d(u)
        traj = dmirl.rollout(mdp, pol, u.size, 2, rng=g,
                             start_states=np.repeat(start, u.size))
        return traj.to_padded()[:, 1]

    # bisect for the three boundaries u_j where the successor moves past state j
    lo, hi = np.zeros(3), np.ones(3)
    for _ in range(64):
        mid = (lo + hi) / 2
        past = successor(mid) > np.arange(3)
        hi = np.where(past, mid, hi)
        lo = np.where(past, lo, mid)
    widths = np.diff(np.concatenate([[0.0], hi]))
    np.testing.assert_allclose(widths, p[:3], rtol=1e-6)


def test_rollout_successor_frequencies_pass_a_chi_square_test():
    from scipy.stats import chisquare

    mdp = random_mdp(30, 3, 1, gamma=0.9, branching=6, rng=4)
    s0, a0 = 17, 2
    pol = np.full(30, a0)
    n = 200_000
    traj = dmirl.rollout(mdp, pol, n, 2, rng=5, start_states=np.full(n, s0))
    counts = np.bincount(traj.to_padded()[:, 1], minlength=30)
    prob = mdp.P[a0][s0].toarray().ravel()
    assert np.all(counts[prob == 0] == 0)
    stat = chisquare(counts[prob > 0], n * prob[prob > 0])
    assert stat.pvalue > 1e-3


# ---------------------------------------------------------------------------
# constructor rules


def test_start_accepts_a_state_a_list_of_states_or_a_distribution():
    nxt = grid_next_states(2, 3)
    Phi = np.ones((6, 1))
    np.testing.assert_array_equal(dmirl.TabularMDP(nxt, Phi, 0.9, start=4).start,
                                  np.eye(6)[4])
    np.testing.assert_array_equal(dmirl.TabularMDP(nxt, Phi, 0.9, start=np.int32(0)).start,
                                  np.eye(6)[0])
    np.testing.assert_allclose(dmirl.TabularMDP(nxt, Phi, 0.9, start=[1, 5]).start,
                               [0, 0.5, 0, 0, 0, 0.5])
    d = np.array([0.1, 0.2, 0.3, 0.4, 0, 0])
    np.testing.assert_array_equal(dmirl.TabularMDP(nxt, Phi, 0.9, start=d).start, d)
    uniform = dmirl.TabularMDP(nxt, Phi, 0.9).start
    np.testing.assert_allclose(uniform, np.full(6, 1 / 6))


@pytest.mark.parametrize("start, error, match", [
    (6, ValueError, r"start: state 6 is outside \[0, 6\)"),
    (-1, ValueError, r"start: state -1 is outside"),
    ([0, 7], ValueError, r"start: state indices must lie in \[0, 6\)"),
    ([0, 0, 1, 0, 0, 0], ValueError, "repeat; pass a float"),
    ([], ValueError, "start: state indices must be a non-empty"),
    (True, TypeError, "start: .*bool"),
    (np.ones(6, dtype=bool), TypeError, "boolean mask"),
    (np.ones(5) / 5, ValueError, "start"),
    (np.full(6, 0.5), ValueError, "start: must sum to 1"),
])
def test_bad_start_is_named(start, error, match):
    with pytest.raises(error, match=match):
        dmirl.TabularMDP(grid_next_states(2, 3), np.ones((6, 1)), 0.9, start=start)


def test_integral_floats_and_nested_lists_are_deterministic_next_states():
    nxt = grid_next_states(3, 3)
    Phi = np.ones((9, 1))
    ref = dmirl.TabularMDP(nxt, Phi, 0.9)
    for form in (nxt.astype(float), nxt.tolist(), nxt.astype(np.int32)):
        mdp = dmirl.TabularMDP(form, Phi, 0.9)
        assert mdp.is_deterministic
        np.testing.assert_array_equal(mdp.next_state, ref.next_state)
    # a 3-D array or nested lists of matrices are the stochastic form
    dense = np.stack([P.toarray() for P in ref.P])
    for form in (dense, dense.tolist(), list(dense)):
        mdp = dmirl.TabularMDP(form, Phi, 0.9)
        assert not mdp.is_deterministic
        np.testing.assert_array_equal(_dense_P(mdp), dense)


def test_non_integral_two_d_transitions_are_rejected_clearly():
    bad = grid_next_states(2, 2).astype(float)
    bad[1, 2] = 0.5
    with pytest.raises(ValueError, match=r"transitions: a 2-D array is read as \(A, S\) "
                                         r"next states, but 1 of its values are not integers"):
        dmirl.TabularMDP(bad, np.ones((4, 1)), 0.9)
    with pytest.raises(TypeError, match="transitions: a single sparse matrix"):
        dmirl.TabularMDP(sp.identity(4, format="csr"), np.ones((4, 1)), 0.9)
    with pytest.raises(ValueError, match=r"transitions: expected an \(A, S\) array"):
        dmirl.TabularMDP(np.zeros(4, dtype=int), np.ones((4, 1)), 0.9)


def test_stacked_transitions_rows_are_action_major():
    mdp = random_mdp(7, 3, 1, rng=2)
    P = stacked_transitions(mdp)
    assert P.shape == (21, 7)
    dense = _dense_P(mdp)
    for a in range(3):
        np.testing.assert_array_equal(P[a * 7:(a + 1) * 7].toarray(), dense[a])
    assert mdp._stacked_P() is P  # the old private name still works


# ---------------------------------------------------------------------------
# stochastic MDPs: certified iterative solves (issue 14)


def _relative_certificate(mdp, R, V, pol):
    """(greedy gap, policy-evaluation residual), dense, relative to max|R| / (1 - gamma)."""
    P = _dense_P(mdp)
    S = mdp.n_states
    Q = R[None] + mdp.gamma * P @ V
    gap = np.max(Q.max(axis=0) - Q[pol, np.arange(S)])
    res = np.max(np.abs(R + mdp.gamma * P[pol, np.arange(S)] @ V - V))
    scale = np.abs(R).max() / (1 - mdp.gamma)
    return gap / scale, res / scale


@pytest.mark.parametrize("gamma", [0.5, 0.9, 0.99])
@pytest.mark.parametrize("seed", range(3))
def test_stochastic_solve_is_exact_against_dense_linear_algebra(gamma, seed):
    mdp = random_mdp(60, 4, 2, gamma=gamma, branching=5, rng=seed)
    R = np.random.default_rng(seed).normal(size=(60, 3))
    V, pol = dmirl.solve(mdp, R)
    for j in range(3):
        np.testing.assert_allclose(V[:, j], _exact_optimal_values(mdp, R[:, j]),
                                   atol=1e-10 * np.abs(R[:, j]).max() / (1 - gamma))
        gap, res = _relative_certificate(mdp, R[:, j], V[:, j], pol[:, j])
        assert gap < 1e-10 and res < 1e-10


@pytest.mark.parametrize("kind", ["slippery grid", "random"])
def test_stochastic_solve_matches_pymdptoolbox_policy_iteration(kind):
    rng = np.random.default_rng(11)
    if kind == "random":
        mdp = random_mdp(400, 4, 3, gamma=0.95, branching=5, rng=12)
    else:
        mdp = _slippery_grid(20, 25, rng.dirichlet(np.ones(5) * 0.3, size=500), 0.95)
    R = np.asarray(mdp.features) @ np.array([10.0, 1.0, -5.0, 0.0, -10.0][:mdp.n_features])
    V, pol = dmirl.solve(mdp, R)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pi = mdptoolbox.PolicyIteration(list(mdp.P), R, 0.95, eval_type=0)
        pi.run()
    scale = np.abs(R).max() / 0.05
    np.testing.assert_allclose(V, np.array(pi.V), atol=1e-10 * scale)
    gap, res = _relative_certificate(mdp, R, V, pol)
    assert gap < 1e-10 and res < 1e-10


def test_stochastic_policy_values_and_occupancy_match_dense_solves():
    mdp = _slippery_grid(9, 11, np.random.default_rng(0).random((99, 3)), 0.97)
    pi = np.random.default_rng(1).dirichlet(np.ones(4), size=99)
    P = _dense_P(mdp)
    Ppi = np.einsum("sa,ast->st", pi, P)
    R = np.random.default_rng(2).normal(size=(99, 2))
    np.testing.assert_allclose(dmirl.policy_values(mdp, pi, R),
                               np.linalg.solve(np.eye(99) - 0.97 * Ppi, R),
                               atol=1e-11 * np.abs(R).max() / 0.03)
    x = discounted_occupancy(mdp, pi)
    np.testing.assert_allclose(x, np.linalg.solve((np.eye(99) - 0.97 * Ppi).T, mdp.start),
                               atol=1e-12 / 0.03)
    mu = dmirl.feature_expectations(mdp, pi)
    np.testing.assert_allclose(mu, mdp.features.T @ np.linalg.solve(
        (np.eye(99) - 0.97 * Ppi).T, mdp.start), rtol=1e-11)


def _mdp_with_teleport_rows(S=80, seed=3, gamma=0.93):
    """A random stochastic MDP where two state-actions reach every state.

    Their rows are far longer than twice the mean row length, so the compiled
    path's padded layout puts most of their entries in its overflow part.
    """
    rng = np.random.default_rng(seed)
    base = random_mdp(S, 3, 2, gamma=gamma, branching=3, rng=seed)
    mats = [P.tolil() for P in base.P]
    for a, s in ((1, 5), (2, 40)):
        mats[a][s] = rng.dirichlet(np.ones(S))
    return dmirl.TabularMDP([sp.csr_matrix(m) for m in mats], base.features, gamma,
                            start=rng.dirichlet(np.ones(S)))


def test_padded_layout_with_overflow_reproduces_the_stacked_matrix(solver_path):
    mdp = _mdp_with_teleport_rows()
    S, A = mdp.n_states, mdp.n_actions
    if solver_path != "compiled":
        pytest.skip("the padded layout belongs to the compiled path")
    E = _ell_stack(mdp)
    assert E.ix.shape[1] < S and E.oix.size > 0  # the long rows did overflow
    dense = np.zeros((S * A, S))
    np.add.at(dense, (np.repeat(np.arange(S * A), E.ix.shape[1]), E.ix.ravel()),
              E.d.ravel())
    over_rows = np.repeat(np.arange(S * A), np.diff(E.oip))
    np.add.at(dense, (over_rows, E.oix), E.od)
    state_major = _dense_P(mdp).transpose(1, 0, 2).reshape(S * A, S)  # row s * A + a
    np.testing.assert_array_equal(dense, state_major)


def test_solve_values_and_occupancy_are_exact_with_overflowing_rows():
    mdp = _mdp_with_teleport_rows()
    S = mdp.n_states
    R = np.random.default_rng(4).normal(size=(S, 2))
    # make teleporting the best action at states 5 and 40: it leads mostly to
    # the high-numbered states (the part of its row in the overflow), which
    # pay well; the other actions lead to poor states
    P = _dense_P(mdp)
    R[S // 4:] += 5.0
    for a_tp, s_tp in ((1, 5), (2, 40)):
        for a in range(mdp.n_actions):
            if a != a_tp:
                R[np.flatnonzero(P[a, s_tp]), :] = -3.0
    V, pol = dmirl.solve(mdp, R)
    assert pol[5, 0] == 1 and pol[40, 0] == 2
    for j in range(2):
        np.testing.assert_allclose(V[:, j], _exact_optimal_values(mdp, R[:, j]),
                                   atol=1e-10 * np.abs(R[:, j]).max() / (1 - mdp.gamma))
        gap, res = _relative_certificate(mdp, R[:, j], V[:, j], pol[:, j])
        assert gap < 1e-10 and res < 1e-10
    # a deterministic policy through the teleport rows: values and the adjoint
    det = pol[:, 0].copy()
    det[5], det[40] = 1, 2
    M = np.eye(S) - mdp.gamma * _dense_P(mdp)[det, np.arange(S)]
    np.testing.assert_allclose(dmirl.policy_values(mdp, det, R), np.linalg.solve(M, R),
                               atol=1e-12 * np.abs(R).max() / (1 - mdp.gamma))
    np.testing.assert_allclose(discounted_occupancy(mdp, det),
                               np.linalg.solve(M.T, mdp.start), atol=1e-12 / (1 - mdp.gamma))


def test_occupancy_is_certified_iteratively_where_mass_piles_up(monkeypatch):
    # every state drifts to state 0, which keeps itself: x[0] ~ 1 / (1 - gamma)
    # while D = 1 / S; an inf-norm certificate relative to max D sat below the
    # residual's round-off floor there and always fell back to sparse LU
    S, gamma = 300, 0.99
    rng = np.random.default_rng(5)
    mats = []
    for _ in range(2):
        P = np.zeros((S, S))
        P[np.arange(1, S), np.arange(S - 1)] = 0.7  # one step towards 0
        P[np.arange(S), rng.integers(0, S, S)] += 0.3
        P[0] = 0.0
        P[0, 0] = 1.0
        mats.append(sp.csr_matrix(P / P.sum(axis=1, keepdims=True)))
    mdp = dmirl.TabularMDP(mats, np.eye(S)[:, :3], gamma)

    def no_lu(*args, **kwargs):
        raise AssertionError("the iterative solve was not certified")

    monkeypatch.setattr("dmirl.mdp.spla.splu", no_lu)
    pol = rng.integers(0, 2, S)
    x = discounted_occupancy(mdp, pol)
    M = np.eye(S) - gamma * _dense_P(mdp)[pol, np.arange(S)]
    exact = np.linalg.solve(M.T, mdp.start)
    assert exact[0] > 1000 * mdp.start.max()  # the mass did pile up
    certificate = max(1e-13, 16 * np.finfo(float).eps / (1 - gamma))  # the documented one
    assert np.abs(x - exact).sum() <= 2 * certificate / (1 - gamma)
    assert np.abs(mdp.start - M.T @ x).sum() <= 2 * certificate


def test_iterative_evaluations_that_run_out_of_products_fall_back_to_lu(monkeypatch):
    # four products cannot certify anything here: every evaluation must end in
    # the sparse LU fallback, and the answers must still be exact
    monkeypatch.setattr("dmirl.mdp._max_matvecs", lambda gamma: 4)
    mdp = random_mdp(50, 3, 2, gamma=0.97, branching=4, rng=8)
    R = np.random.default_rng(9).normal(size=(50, 2))
    V, pol = dmirl.solve(mdp, R)
    for j in range(2):
        np.testing.assert_allclose(V[:, j], _exact_optimal_values(mdp, R[:, j]),
                                   atol=1e-10 * np.abs(R[:, j]).max() / (1 - mdp.gamma))
    M = np.eye(50) - mdp.gamma * _dense_P(mdp)[pol[:, 0], np.arange(50)]
    np.testing.assert_allclose(dmirl.policy_values(mdp, pol[:, 0], R), np.linalg.solve(M, R),
                               atol=1e-12 * np.abs(R).max() / (1 - mdp.gamma))
    np.testing.assert_allclose(discounted_occupancy(mdp, pol[:, 0]),
                               np.linalg.solve(M.T, mdp.start), atol=1e-12 / (1 - mdp.gamma))


@pytest.mark.parametrize("n", [1, 3])
def test_numpy_bicgstab_meets_its_certificate_on_hard_nonsymmetric_systems(n):
    from dmirl.mdp import _bicgstab_rows

    rng = np.random.default_rng(n)
    S, gamma = 200, 0.999
    P = sp.random(S, S, density=0.03, random_state=n, format="csr") + sp.eye(S, k=1)
    P = sp.csr_matrix(P.multiply(1.0 / np.asarray(P.sum(axis=1))))
    B = rng.normal(size=(n, S))
    X = np.zeros((n, S))

    def op(Y):
        return Y - gamma * np.asarray(P @ Y.T).T

    for one_norm in (False, True):
        X[:] = 0.0
        tol = np.full(n, 1e-9)
        ok = _bicgstab_rows(op, B, X, tol, 20_000, one_norm)
        assert ok.all()
        resid = np.abs(B - op(X))
        assert np.all((resid.sum(axis=1) if one_norm else resid.max(axis=1)) <= tol)


def test_a_batch_spread_over_threads_gives_bit_identical_answers(monkeypatch, solver_path):
    if solver_path != "compiled":
        pytest.skip("threads are the compiled path's")
    mdp = random_mdp(2500, 3, 4, gamma=0.9, branching=4, rng=21)
    R = np.asarray(mdp.features) @ np.random.default_rng(22).normal(size=(4, 24))
    assert R.size >= _fast._THREAD_MIN_WORK  # big enough to be spread
    monkeypatch.setenv("DMIRL_SOLVER_THREADS", "1")
    V1, pol1 = dmirl.solve(mdp, R)
    X1 = dmirl.policy_values(mdp, pol1[:, 0], R)
    monkeypatch.setenv("DMIRL_SOLVER_THREADS", "3")
    V3, pol3 = dmirl.solve(mdp, R)
    X3 = dmirl.policy_values(mdp, pol1[:, 0], R)
    np.testing.assert_array_equal(pol1, pol3)
    np.testing.assert_array_equal(V1, V3)
    np.testing.assert_array_equal(X1, X3)


@pytest.mark.parametrize("value", ["0", "two", "-1"])
def test_solver_threads_setting_is_checked(monkeypatch, value, solver_path):
    monkeypatch.setenv("DMIRL_SOLVER_THREADS", value)
    with pytest.raises(ValueError, match="DMIRL_SOLVER_THREADS"):
        _fast.solver_threads()


def test_solver_threads_follow_the_settings(monkeypatch, solver_path):
    monkeypatch.delenv("DMIRL_SOLVER_THREADS", raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "1")  # what joblib gives its workers on 2 cores
    assert _fast.solver_threads() == 1
    monkeypatch.setenv("DMIRL_SOLVER_THREADS", "3")
    assert _fast.solver_threads() == 3


def test_worker_processes_share_the_solver_threads(monkeypatch, solver_path):
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    monkeypatch.setenv("DMIRL_SOLVER_THREADS", "4")
    assert [_fast.worker_solver_threads(j) for j in (1, 2, 3, 8, -1, -2)] == [4, 2, 1, 1, 1, 1]
    monkeypatch.delenv("DMIRL_SOLVER_THREADS")
    seen = _fast.call_with_solver_threads(2, lambda: _fast.solver_threads())
    assert seen == 2


@pytest.mark.parametrize("one_norm", [False, True])
def test_gauss_seidel_preconditioned_evaluation_certifies_on_its_own(one_norm, solver_path):
    # the compiled evaluations try the preconditioned method first and fall
    # back to the plain one; this checks the first one alone, so a broken
    # preconditioner cannot hide behind the fallback
    if solver_path != "compiled":
        pytest.skip("the preconditioned kernel is the compiled path's")
    from dmirl import _fast_kernels as fk

    mdp = _slippery_grid(12, 17, np.random.default_rng(0).random((204, 3)), 0.97)
    pi = np.random.default_rng(1).dirichlet(np.ones(4), size=204)
    S, gamma = 204, 0.97
    E = _fast.ell_from_csr([mdp.transition_matrix(pi)])
    split = fk.gs_split(E.ix, E.d, S, gamma)
    b = np.random.default_rng(2).normal(size=S)
    x = np.zeros(S)
    tol = 1e-12
    ok, products, res = fk.evaluate_eisenstat(*E.arrays, *split, S, gamma, b, x, tol, 400,
                                              one_norm)
    plain = fk.evaluate_stochastic(*E.arrays, S, gamma, b, np.zeros(S), tol, 400, one_norm)
    assert ok and res <= tol
    assert products < plain[1]  # fewer iterations than the plain method
    M = np.eye(S) - gamma * mdp.transition_matrix(pi).toarray()
    np.testing.assert_allclose(x, np.linalg.solve(M, b), atol=1e-10)
