import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import dmirl
from dmirl.mdp import random_mdp
from dmirl.trajectories import TrajectorySet, as_trajectory_set, discounted_visitation


def _loop_psi(trajs, Phi, gamma):
    """Independent reference: the definition of psi, one state at a time."""
    return np.array([sum(gamma ** t * Phi[s] for t, s in enumerate(tr)) for tr in trajs])


def test_psi_matches_definition_on_ragged_trajectories():
    rng = np.random.default_rng(0)
    Phi = rng.normal(size=(12, 4))
    trajs = [rng.integers(0, 12, size=n) for n in (1, 5, 17, 3)]
    M = dmirl.discounted_feature_sums(trajs, Phi, 0.9)
    np.testing.assert_allclose(M, _loop_psi(trajs, Phi, 0.9), atol=1e-12)


def test_psi_accepts_set_array_and_list_alike():
    rng = np.random.default_rng(1)
    Phi = rng.random((10, 3))
    arr = rng.integers(0, 10, size=(6, 8))
    a = dmirl.discounted_feature_sums(arr, Phi, 0.8)
    b = dmirl.discounted_feature_sums(list(arr), Phi, 0.8)
    c = dmirl.discounted_feature_sums(TrajectorySet.from_array(arr), Phi, 0.8)
    d = dmirl.discounted_feature_sums(arr, sp.csr_matrix(Phi), 0.8)
    for x in (b, c, d):
        np.testing.assert_allclose(a, x, atol=1e-13)


@given(
    arrays(np.float64, (7, 3), elements=st.floats(-5, 5)),
    arrays(np.float64, (7, 3), elements=st.floats(-5, 5)),
    st.floats(-3, 3), st.floats(0.0, 0.99),
    st.lists(st.lists(st.integers(0, 6), min_size=1, max_size=12), min_size=1, max_size=5),
)
def test_psi_is_linear_in_phi(P1, P2, c, gamma, trajs):
    lhs = dmirl.discounted_feature_sums(trajs, P1 + c * P2, gamma)
    rhs = (dmirl.discounted_feature_sums(trajs, P1, gamma)
           + c * dmirl.discounted_feature_sums(trajs, P2, gamma))
    np.testing.assert_allclose(lhs, rhs, atol=1e-9)


@given(st.lists(st.integers(0, 4), min_size=2, max_size=20), st.floats(0.01, 0.99))
def test_psi_discounting_shifts_by_gamma(traj, gamma):
    # psi(s_0 s_1 ...) = phi(s_0) + gamma * psi(s_1 ...)
    Phi = np.arange(10.0).reshape(5, 2) ** 1.5
    full = dmirl.discounted_feature_sums([traj], Phi, gamma)[0]
    tail = dmirl.discounted_feature_sums([traj[1:]], Phi, gamma)[0]
    np.testing.assert_allclose(full, Phi[traj[0]] + gamma * tail, rtol=1e-12, atol=1e-12)


def test_visitation_weights_sum_to_truncated_horizon():
    Z = discounted_visitation(np.zeros((3, 10), dtype=int), 4, 0.5)
    np.testing.assert_allclose(np.asarray(Z.sum(axis=1)).ravel(), (1 - 0.5 ** 10) / 0.5)


def test_trajectory_set_is_frozen_and_copies_input():
    states = np.array([0, 1, 2, 3])
    ts = TrajectorySet(states, np.array([0, 2, 4]))
    states[0] = 9
    assert ts[0][0] == 0
    with pytest.raises(ValueError):
        ts.states[0] = 1
    with pytest.raises(AttributeError):
        ts.states = np.zeros(4)


def test_subset_and_padding_round_trip():
    ts = TrajectorySet.from_sequences([[0, 1, 2], [3], [4, 5]], n_states=6)
    sub = ts.subset([2, 0])
    assert [list(t) for t in sub] == [[4, 5], [0, 1, 2]]
    np.testing.assert_array_equal(ts.to_padded(), [[0, 1, 2], [3, -1, -1], [4, 5, -1]])
    assert [list(t) for t in ts[1:]] == [[3], [4, 5]]


def test_bad_trajectories_are_named():
    with pytest.raises(ValueError, match=r"trajectories\[1\]: is empty"):
        TrajectorySet.from_sequences([[1, 2], []])
    with pytest.raises(ValueError, match="out of range"):
        as_trajectory_set([[1, 2], [7]], n_states=5)
    with pytest.raises(TypeError, match="non-integral"):
        TrajectorySet.from_sequences([[1.5, 2]])
    with pytest.raises(ValueError, match="at least one"):
        TrajectorySet.from_sequences([])
    with pytest.raises(ValueError, match="out of range"):
        dmirl.discounted_feature_sums([[0, 5]], np.ones((5, 2)), 0.9)
    with pytest.raises(ValueError, match="below 0"):
        TrajectorySet.from_sequences([[0, -1]])


def test_rollout_shapes_starts_and_actions_follow_the_policy():
    mdp = dmirl.grid_mdp(4, 5, np.ones((20, 1)), 0.9)
    pol = np.full(20, 1)  # always right
    ts = dmirl.rollout(mdp, pol, n=50, length=6, rng=0)
    assert len(ts) == 50 and np.all(ts.lengths == 6)
    X = ts.to_padded()
    A = ts.actions.reshape(50, 6)
    assert np.all(A == 1)
    np.testing.assert_array_equal(X[:, 1:], mdp.next_state[A[:, :-1], X[:, :-1]])


def test_rollout_start_distribution_and_random_actions_are_uniform():
    mdp = dmirl.grid_mdp(3, 3, np.ones((9, 1)), 0.9)
    ts = dmirl.rollout(mdp, "random", n=90_000, length=2, rng=1)
    starts = ts.to_padded()[:, 0]
    freq = np.bincount(starts, minlength=9) / 90_000
    np.testing.assert_allclose(freq, 1 / 9, atol=0.01)
    afreq = np.bincount(ts.actions, minlength=4) / ts.actions.size
    np.testing.assert_allclose(afreq, 0.25, atol=0.01)


def test_rollout_samples_stochastic_dynamics_and_policies():
    mdp = random_mdp(4, 2, 1, rng=3, branching=3)
    pi = np.array([[0.2, 0.8]] * 4)
    ts = dmirl.rollout(mdp, pi, n=60_000, length=2, rng=2, start_states=np.zeros(60_000, int))
    X = ts.to_padded()
    a0 = ts.actions.reshape(-1, 2)[:, 0]
    assert abs((a0 == 1).mean() - 0.8) < 0.01
    for a in (0, 1):
        sel = a0 == a
        emp = np.bincount(X[sel, 1], minlength=4) / sel.sum()
        np.testing.assert_allclose(emp, mdp.P[a][0].toarray().ravel(), atol=0.015)


def test_rollout_is_reproducible_with_a_seed():
    mdp = random_mdp(10, 3, 2, rng=0)
    a = dmirl.rollout(mdp, "random", 5, 7, rng=42)
    b = dmirl.rollout(mdp, "random", 5, 7, rng=np.random.default_rng(42))
    np.testing.assert_array_equal(a.states, b.states)


def test_rollout_rejects_bad_arguments():
    mdp = dmirl.grid_mdp(2, 2, np.ones((4, 1)), 0.9)
    with pytest.raises(ValueError, match="length"):
        dmirl.rollout(mdp, "random", 3, 0)
    with pytest.raises(ValueError, match="policy"):
        dmirl.rollout(mdp, "greedy", 3, 2)
    with pytest.raises(ValueError, match="start_states"):
        dmirl.rollout(mdp, "random", 2, 2, start_states=[0, 9])
