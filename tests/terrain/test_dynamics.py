"""Transfer-experiment demonstrator dynamics (dmirl.terrain.dynamics), checked by simulation."""

import numpy as np
import pytest

from dmirl.terrain import dynamics as D

H, W = 4, 5
S = H * W
PHI = np.eye(S)[:, :3]
TREES = np.zeros(S, bool)
TREES[[6, 7, 13]] = True
MOVES = {0: (-1, 0), 1: (0, 1), 2: (1, 0), 3: (0, -1)}  # up, right, down, left


def step(s, a):
    r, c = divmod(s, W)
    dr, dc = MOVES[a]
    r2, c2 = r + dr, c + dc
    return r2 * W + c2 if 0 <= r2 < H and 0 <= c2 < W else s


def dense(mdp):
    return np.stack([mdp.P[a].toarray() for a in range(4)])


@pytest.mark.parametrize("make", [
    lambda: D.stuck_in_trees_mdp(H, W, TREES, PHI, 0.9),
    lambda: D.escape_trees_mdp(H, W, TREES, PHI, 0.9),
    lambda: D.random_moves_mdp(H, W, PHI, 0.9),
])
def test_rows_are_stochastic(make):
    P = dense(make())
    assert (P >= 0).all()
    np.testing.assert_allclose(P.sum(-1), 1)


def test_stuck_demonstrator_never_leaves_a_tree_cell():
    P = dense(D.stuck_in_trees_mdp(H, W, TREES, PHI, 0.9))
    for s in range(S):
        for a in range(4):
            want = s if TREES[s] else step(s, a)
            assert P[a, s, want] == 1


def exact(rule):
    """(A, S, S) transition matrices from a rule giving {next state: probability}."""
    out = np.zeros((4, S, S))
    for a in range(4):
        for s in range(S):
            for nxt, p in rule(s, a).items():
                out[a, s, nxt] += p
    return out


def test_escape_demonstrator_has_the_documented_transitions():
    """In a tree cell the move succeeds with probability 1/2, else the agent stays."""
    def rule(s, a):
        return {s: 0.5, step(s, a): 0.5} if TREES[s] else {step(s, a): 1.0}
    P = dense(D.escape_trees_mdp(H, W, TREES, PHI, 0.9))
    np.testing.assert_allclose(P, exact(rule), atol=1e-15)
    assert P[1, 6, 6] == 0.5 and P[1, 6, 7] == 0.5 and P[1, 0, 1] == 1


def test_random_move_demonstrator_has_the_documented_transitions():
    """With probability 1/2 the chosen move, else a uniformly random one of the four."""
    def rule(s, a):
        out = {}
        for b, p in [(a, 0.5)] + [(b, 0.125) for b in range(4)]:
            out[step(s, b)] = out.get(step(s, b), 0.0) + p
        return out
    P = dense(D.random_moves_mdp(H, W, PHI, 0.9))
    np.testing.assert_allclose(P, exact(rule), atol=1e-15)
    # Interior cell: 0.5 + 0.5/4 on the chosen move, 0.125 on each other.
    assert P[0, 7, 2] == pytest.approx(0.625) and P[0, 7, 8] == pytest.approx(0.125)


def test_noisy_policy_follows_or_turns_clockwise():
    pol = np.array([0, 1, 2, 3, 3])
    pi = D.noisy_policy(pol)
    np.testing.assert_allclose(pi.sum(1), 1)
    rng = np.random.default_rng(0)
    draws = np.array([rng.choice(4, size=4000, p=pi[s]) for s in range(5)])
    for s, a in enumerate(pol):
        assert abs((draws[s] == a).mean() - 0.75) < 0.03
        assert abs((draws[s] == (a + 1) % 4).mean() - 0.25) < 0.03


def test_tree_cells_are_majority_tree_cells():
    import dmirl.terrain as T
    lab = np.full((50, 50), 1)
    lab[:25, :13] = 4  # 13/25 of cell 0 is tree: majority
    lab[25:, :12] = 4  # 12/25 of cell 2: not
    t = T.build(np.random.default_rng(0).integers(0, 256, (50, 50, 3), dtype=np.uint8), labels=lab, cell=25)
    np.testing.assert_array_equal(D.tree_cells(t), [True, False, False, False])


def test_invalid_inputs_are_rejected():
    with pytest.raises(ValueError, match="trees"):
        D.stuck_in_trees_mdp(H, W, np.zeros(S), PHI, 0.9)
    with pytest.raises(ValueError, match="p_escape"):
        D.escape_trees_mdp(H, W, TREES, PHI, 0.9, p_escape=1.5)
    with pytest.raises(ValueError, match="policy"):
        D.noisy_policy(np.array([0, 4]))
