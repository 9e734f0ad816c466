import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import dmirl
from dmirl.ratings import SyntheticJudge, gaussian_noise, multiplicative_noise, quantise

scores = arrays(np.float64, st.integers(1, 40), elements=st.floats(-1e3, 1e3))


@given(scores, st.sampled_from([0, 0.25, 0.5, 1, 2]), st.integers(0, 2**31))
def test_multiplicative_noise_stays_within_half_eta_times_value(v, eta, seed):
    noisy = multiplicative_noise(v, eta, rng=seed)
    assert np.all(np.abs(noisy - v) <= 0.5 * eta * np.abs(v) + 1e-9)


def test_multiplicative_noise_spreads_over_the_whole_band():
    v = np.full(20_000, 10.0)
    rel = (multiplicative_noise(v, 2.0, rng=0) - v) / (0.5 * v)
    assert rel.min() < -1.95 and rel.max() > 1.95
    assert abs(rel.mean()) < 0.05


@given(scores, st.integers(1, 200))
def test_quantisation_error_is_at_most_half_a_bin(v, bins):
    q = quantise(v, bins)
    width = (v.max() - v.min()) / bins
    assert np.all(np.abs(q - v) <= width / 2 + 1e-9 * (1 + np.abs(v).max()))
    assert len(np.unique(q)) <= bins


def test_quantisation_returns_bin_centres_and_clips_outside():
    q = quantise(np.array([0.0, 0.24, 0.26, 1.0, 5.0, -3.0]), 2, low=0.0, high=1.0)
    np.testing.assert_allclose(q, [0.25, 0.25, 0.25, 0.75, 0.75, 0.25])


def test_gaussian_noise_has_the_requested_spread():
    d = gaussian_noise(np.zeros(50_000), 2.0, rng=1)
    assert abs(d.std() - 2.0) < 0.03


def test_true_scores_are_discounted_reward_sums():
    R = np.array([1.0, -2.0, 4.0])
    v = dmirl.true_scores([[0, 1, 2], [2]], R, 0.5)
    np.testing.assert_allclose(v, [1 - 1 + 1, 4])


def test_judge_is_seeded_and_quantises_after_noise():
    """Scores are quantise(v_true + 0.5 U v_true) with U from the judge's rng: noise first."""
    R = np.linspace(-1, 1, 9)
    trajs = np.random.default_rng(0).integers(0, 9, size=(30, 10))
    j = SyntheticJudge(R, 0.9, eta=1.0, bins=40, low=-10, high=10)
    a, b = j.score(trajs, rng=5), j.score(trajs, rng=5)
    np.testing.assert_array_equal(a, b)
    # independent reference: discounted sums by hand, the same uniform draws
    v_true = (R[trajs] * 0.9 ** np.arange(10)).sum(axis=1)
    U = np.random.default_rng(5).uniform(-1.0, 1.0, size=30)
    noisy = v_true + 0.5 * U * v_true
    want = -10 + (np.clip(np.floor((noisy + 10) / 0.5), 0, 39) + 0.5) * 0.5
    np.testing.assert_allclose(a, want)
    # eta matters: the noise-free judge puts most trajectories in other bins
    calm = SyntheticJudge(R, 0.9, bins=40, low=-10, high=10).score(trajs)
    assert np.mean(a != calm) > 0.5


def test_judge_validates_bins_and_range_at_construction():
    R = np.ones(3)
    for bad in (0, -2, 2.5, True):
        with pytest.raises(ValueError, match="bins: must be a positive integer"):
            SyntheticJudge(R, 0.9, bins=bad)
    with pytest.raises(ValueError, match="low, high: need low <= high"):
        SyntheticJudge(R, 0.9, bins=3, low=2.0, high=1.0)
    with pytest.raises(ValueError, match="high: must be a finite number"):
        SyntheticJudge(R, 0.9, bins=3, low=0.0, high=np.inf)
    SyntheticJudge(R, 0.9, bins=3, low=1.0, high=1.0)  # a degenerate range is allowed


def test_a_short_reward_is_blamed_on_the_reward():
    mdp = dmirl.grid_mdp(30, 50, np.eye(1500), 0.9)
    trajs = dmirl.rollout(mdp, "random", 5, 20, rng=0)
    R = np.zeros(1500)
    with pytest.raises(ValueError, match=r"reward: has 10 entries .* visit state \d+"):
        SyntheticJudge(R[:10], 0.9).score(trajs)
    with pytest.raises(ValueError, match=r"reward: has 10 entries"):
        dmirl.true_scores(trajs, R[:10], 0.9)


def test_judges_compare_by_identity_and_hash():
    a = SyntheticJudge(np.ones(3), 0.9)
    b = SyntheticJudge(np.ones(3), 0.9)
    assert a == a and a != b
    assert len({a, b}) == 2


def test_judge_rejects_bad_settings():
    with pytest.raises(ValueError, match="eta"):
        SyntheticJudge(np.ones(3), 0.9, eta=-1)
    with pytest.raises(ValueError, match="bins"):
        quantise(np.ones(3), 0)
    with pytest.raises(ValueError, match="scores: 1 value is not finite"):
        multiplicative_noise(np.array([1.0, np.nan]), 1.0)
