"""TabularMDP: parsing and validation of its inputs, immutability, cached layouts."""

import numpy as np
import pytest
import scipy.sparse as sp

import dmirl
from dmirl.mdp import grid_next_states, random_mdp, stacked_transitions

from .helpers import dense_P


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
        np.testing.assert_array_equal(dense_P(mdp), dense)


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
    dense = dense_P(mdp)
    for a in range(3):
        np.testing.assert_array_equal(P[a * 7:(a + 1) * 7].toarray(), dense[a])


@pytest.mark.parametrize("deterministic", [True, False])
def test_layouts_are_built_once_and_kept_in_the_mdps_own_cache(deterministic):
    mdp = random_mdp(30, 3, 2, gamma=0.9, deterministic=deterministic, rng=4)
    attributes = dict(vars(mdp))
    P, stack = mdp.P, stacked_transitions(mdp)
    dmirl.solve(mdp, np.arange(30.0))
    dmirl.discounted_occupancy(mdp, np.full((30, 3), 1 / 3))  # a stochastic policy
    dmirl.rollout(mdp, "random", 5, 4, rng=0)
    assert mdp.P is P and stacked_transitions(mdp) is stack  # built once
    assert vars(mdp).keys() == attributes.keys()  # no attribute hung on the MDP
    assert all(vars(mdp)[k] is v for k, v in attributes.items())
    other = mdp.with_gamma(0.5)
    assert stacked_transitions(other) is not stack  # a new MDP, its own cache
    np.testing.assert_array_equal(stacked_transitions(other).toarray(), stack.toarray())
