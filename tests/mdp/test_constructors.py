"""The grid and random MDP constructors."""

import numpy as np
import pytest

from dmirl.mdp import GRID_ACTIONS, grid_next_states, random_mdp


def test_grid_moves_are_row_major_clockwise_and_clamped():
    nxt = grid_next_states(3, 4)
    assert GRID_ACTIONS == ("up", "right", "down", "left")
    s = 1 * 4 + 2  # row 1, col 2
    assert list(nxt[:, s]) == [0 * 4 + 2, 1 * 4 + 3, 2 * 4 + 2, 1 * 4 + 1]
    assert list(nxt[:, 0]) == [0, 1, 4, 0]  # top-left corner stays put up and left
    assert list(nxt[:, 11]) == [7, 11, 11, 10]


@pytest.mark.parametrize("height, width", [(0, 3), (2, -1), (2.0, 3), (True, 3)])
def test_grid_sizes_must_be_positive_integers(height, width):
    with pytest.raises(ValueError, match="must be a positive integer"):
        grid_next_states(height, width)


def test_random_mdp_has_branching_successors_and_is_reproducible():
    mdp = random_mdp(50, 3, 4, gamma=0.8, branching=3, rng=9)
    assert (mdp.n_states, mdp.n_actions, mdp.n_features, mdp.gamma) == (50, 3, 4, 0.8)
    for P in mdp.P:
        assert np.diff(P.indptr).max() <= 3  # duplicate draws merge
        np.testing.assert_allclose(P.sum(axis=1), 1.0, atol=1e-12)
    assert np.all((mdp.features >= 0) & (mdp.features < 1))
    again = random_mdp(50, 3, 4, gamma=0.8, branching=3, rng=9)
    np.testing.assert_array_equal(again.features, mdp.features)
    assert all((a != b).nnz == 0 for a, b in zip(again.P, mdp.P))
    det = random_mdp(50, 3, 4, deterministic=True, rng=9)
    assert det.is_deterministic and det.next_state.shape == (3, 50)
