"""Sampling successors: exact inverse CDFs, also for tiny probabilities."""

import numpy as np
import pytest
import scipy.sparse as sp

import dmirl
from dmirl.mdp import random_mdp, sample_next_states

from .helpers import dense_P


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


def test_sample_next_states_inverts_each_rows_cumulative_distribution():
    mdp = random_mdp(40, 3, 1, gamma=0.9, branching=5, rng=6)
    rng = np.random.default_rng(7)
    states = rng.integers(0, 40, size=500)
    actions = rng.integers(0, 3, size=500)
    u = rng.random(500)
    got = sample_next_states(mdp, states, actions, u)
    # independent reference: the first successor whose dense cumulative sum exceeds u
    cum = np.cumsum(dense_P(mdp)[actions, states], axis=1)
    expected = np.argmax(cum > (u * cum[:, -1])[:, None], axis=1)
    np.testing.assert_array_equal(got, expected)
    assert got.dtype == np.int64
    det = random_mdp(40, 3, 1, gamma=0.9, deterministic=True, rng=6)
    np.testing.assert_array_equal(sample_next_states(det, states, actions, u),
                                  det.next_state[actions, states])
