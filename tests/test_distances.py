"""EPIC: invariances of the canonical reward, an explicit loop, and the state-reward form."""

import itertools

import numpy as np
import pytest

from dmirl.distances import canonical_reward, epic_distance


def _shaped(R, Phi, gamma, scale=1.0, shift=0.0):
    """``scale * R(s, a, s') + gamma Phi(s') - Phi(s) + shift`` as an (S, A, S) array."""
    R3 = R if R.ndim == 3 else np.broadcast_to(R[:, None, None], (R.size, 2, R.size))
    return scale * R3 + gamma * Phi[None, None, :] - Phi[:, None, None] + shift


def test_canonical_reward_matches_an_explicit_loop():
    rng = np.random.default_rng(0)
    S, A, g = 3, 2, 0.9
    R = rng.normal(size=(S, A, S))
    ds, da = np.array([0.2, 0.5, 0.3]), np.array([0.6, 0.4])
    C = np.empty_like(R)
    for s, a, t in itertools.product(range(S), range(A), range(S)):
        e = 0.0
        for x, b, y in itertools.product(range(S), range(A), range(S)):  # S, A, S'
            p = ds[x] * da[b] * ds[y]
            e += p * (g * R[t, b, y] - R[s, b, y] - g * R[x, b, y])
        C[s, a, t] = R[s, a, t] + e
    np.testing.assert_allclose(canonical_reward(R, g, ds, da), C, rtol=1e-12)


def test_epic_ignores_shaping_scaling_and_shifts_and_tells_opposites():
    rng = np.random.default_rng(1)
    R = rng.normal(size=6)
    Phi = rng.normal(size=6)
    g = 0.95
    assert epic_distance(R, _shaped(R, Phi, g, scale=3.0, shift=-2.0), g) < 1e-7
    np.testing.assert_allclose(epic_distance(R, -R, g), 1.0)
    other = rng.normal(size=6)
    d = epic_distance(R, other, g)
    assert 0.0 < d < 1.0
    # shaping the other reward changes nothing either
    np.testing.assert_allclose(epic_distance(R, _shaped(other, Phi, g), g), d, rtol=1e-9)


def test_state_rewards_use_the_pearson_form_of_the_dense_one():
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=7), rng.normal(size=7)
    w = rng.random(7)
    w /= w.sum()
    dense = epic_distance(np.broadcast_to(a[:, None, None], (7, 3, 7)),
                          np.broadcast_to(b[:, None, None], (7, 3, 7)), 0.9, w)
    rho = np.cov(a, b, aweights=w, bias=True)
    rho = rho[0, 1] / np.sqrt(rho[0, 0] * rho[1, 1])
    np.testing.assert_allclose(epic_distance(a, b, 0.9, w), np.sqrt((1 - rho) / 2))
    np.testing.assert_allclose(dense, np.sqrt((1 - rho) / 2), rtol=1e-9)


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="reward_a, reward_b: 3 and 4 states"):
        epic_distance(np.ones(3), np.ones(4), 0.9)
    with pytest.raises(ValueError, match="state_dist: expected 3 non-negative"):
        epic_distance(np.arange(3.0), np.ones(3), 0.9, state_dist=[1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="gamma"):
        epic_distance(np.arange(3.0), np.ones(3), 1.5)
