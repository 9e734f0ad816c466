"""The grid and random MDP constructors."""

from dmirl.mdp import GRID_ACTIONS, grid_next_states


def test_grid_moves_are_row_major_clockwise_and_clamped():
    nxt = grid_next_states(3, 4)
    assert GRID_ACTIONS == ("up", "right", "down", "left")
    s = 1 * 4 + 2  # row 1, col 2
    assert list(nxt[:, s]) == [0 * 4 + 2, 1 * 4 + 3, 2 * 4 + 2, 1 * 4 + 1]
    assert list(nxt[:, 0]) == [0, 1, 4, 0]  # top-left corner stays put up and left
    assert list(nxt[:, 11]) == [7, 11, 11, 10]
