"""Simulated raters: each failure mode against its definition, seeded determinism."""

import numpy as np
import pytest
from scipy import stats

import dmirl
from dmirl.ratings import SimulatedRater, affine_panel, ecdf_rating, rate_panel, true_scores


@pytest.fixture
def task():
    rng = np.random.default_rng(0)
    S, r, T = 20, 400, 6
    reward = rng.normal(size=S)
    traj = rng.integers(0, S, size=(r, T))
    return reward, traj, 0.9


def test_a_plain_rater_gives_the_true_scores(task):
    reward, traj, g = task
    v = SimulatedRater(reward, g).score(traj, rng=0)
    np.testing.assert_allclose(v, true_scores(traj, reward, g))


def test_affine_bias_is_offset_plus_scale_times_the_true_score(task):
    reward, traj, g = task
    v = SimulatedRater(reward, g, offset=2.0, scale=0.5).score(traj, rng=0)
    np.testing.assert_allclose(v, 2.0 + 0.5 * true_scores(traj, reward, g))


def test_myopic_rater_discounts_with_its_own_gamma(task):
    reward, traj, g = task
    v0 = SimulatedRater(reward, g, rater_gamma=0.0).score(traj)
    np.testing.assert_allclose(v0, reward[traj[:, 0]])  # sees the first state only
    v = SimulatedRater(reward, g, rater_gamma=0.5).score(traj)
    np.testing.assert_allclose(v, true_scores(traj, reward, 0.5))
    # B-Pref's recency: the last state only
    v_end = SimulatedRater(reward, g, rater_gamma=0.0, recency=True).score(traj)
    np.testing.assert_allclose(v_end, reward[traj[:, -1]])
    w = 0.5 ** np.arange(traj.shape[1])[::-1]
    np.testing.assert_allclose(
        SimulatedRater(reward, g, rater_gamma=0.5, recency=True).score(traj),
        reward[traj] @ w)


def test_gaussian_noise_has_its_sd(task):
    reward, traj, g = task
    v = SimulatedRater(reward, g, noise_sd=0.3).score(traj, rng=1)
    resid = v - true_scores(traj, reward, g)
    assert stats.kstest(resid / 0.3, "norm").pvalue > 1e-3


def test_mistakes_are_uniform_random_scores_at_their_rate(task):
    reward, traj, g = task
    true = true_scores(traj, reward, g)
    v = SimulatedRater(reward, g, mistake_prob=1.0, low=-1.0, high=3.0).score(traj, rng=2)
    assert stats.kstest((v + 1.0) / 4.0, "uniform").pvalue > 1e-3
    v = SimulatedRater(reward, g, mistake_prob=0.25).score(traj, rng=3)
    changed = np.mean(~np.isclose(v, true, rtol=1e-12, atol=1e-12))
    assert stats.binomtest(int(round(changed * v.size)), v.size, 0.25).pvalue > 1e-3


def test_skips_are_nan_at_their_rate_or_below_the_threshold(task):
    reward, traj, g = task
    v = SimulatedRater(reward, g, skip_prob=0.3).score(traj, rng=4)
    assert stats.binomtest(int(np.isnan(v).sum()), v.size, 0.3).pvalue > 1e-3
    true = true_scores(traj, reward, g)
    rater = SimulatedRater(reward, g, skip_below=float(np.sort(true)[100]))
    v = rater.score(traj, rng=4)
    assert np.isnan(v).sum() == 100  # the 100 below the 101st, not the 101st itself
    np.testing.assert_array_equal(np.isnan(v), rater.true_scores(traj) < rater.skip_below)


def test_ecdf_rating_worked_case_and_uniform_on_its_reference():
    ref = np.array([1.0, 2.0, 3.0, 4.0])
    # F = 0, .25, .5, .75, 1 -> ceil(2 F) clipped to [1, 2]
    np.testing.assert_array_equal(ecdf_rating([0.0, 1.0, 2.5, 3.5, 9.0], ref, 2),
                                  [1, 1, 1, 2, 2])
    x = np.random.default_rng(5).normal(size=1000)
    counts = np.bincount(ecdf_rating(x, x, 5).astype(int), minlength=6)[1:]
    np.testing.assert_array_equal(counts, 200)


def test_ecdf_rater_rates_on_levels(task):
    reward, traj, g = task
    v = SimulatedRater(reward, g, ecdf_levels=4).score(traj)
    assert set(np.unique(v)) == {1.0, 2.0, 3.0, 4.0}
    true = true_scores(traj, reward, g)
    assert stats.spearmanr(v, true).statistic > 0.9
    with pytest.raises(ValueError, match="bins, ecdf_levels: give one of them"):
        SimulatedRater(reward, g, ecdf_levels=4, bins=3)


def test_quantising_rater_uses_its_bins(task):
    reward, traj, g = task
    v = SimulatedRater(reward, g, bins=3, low=-5.0, high=5.0).score(traj)
    np.testing.assert_allclose(np.unique(v), [-5 + 5 / 3, 0.0, 5 - 5 / 3], atol=1e-12)


def test_panel_gives_each_item_k_distinct_raters_and_is_seeded(task):
    reward, traj, g = task
    raters = affine_panel(reward, g, 5, rng=0)
    items, judges, scores = rate_panel(traj, raters, k=3, rng=7)
    assert items.size == judges.size == scores.size == 3 * len(traj)
    for i in range(10):
        assert len(set(judges[items == i])) == 3
    # each score is its rater's affine map of the true score
    true = true_scores(traj, reward, g)
    a = np.array([r.offset for r in raters])
    b = np.array([r.scale for r in raters])
    np.testing.assert_allclose(scores, a[judges] + b[judges] * true[items])
    again = rate_panel(traj, affine_panel(reward, g, 5, rng=0), k=3, rng=7)
    for x, y in zip((items, judges, scores), again):
        np.testing.assert_array_equal(x, y)
    other = rate_panel(traj, raters, k=3, rng=8)
    assert not np.array_equal(judges, other[1])
    # raters used about equally (k / n of the items each)
    counts = np.bincount(judges, minlength=5)
    assert stats.chisquare(counts).pvalue > 1e-3
    with pytest.raises(ValueError, match="k: 6 raters per item, but the panel has 5"):
        rate_panel(traj, raters, k=6)


def test_panel_drops_skipped_scores(task):
    reward, traj, g = task
    raters = affine_panel(reward, g, 3, rng=0, skip_prob=0.5)
    items, judges, scores = rate_panel(traj, raters, k=2, rng=1)
    assert np.all(np.isfinite(scores))
    assert 0.4 * 2 * len(traj) < scores.size < 0.6 * 2 * len(traj)


def test_affine_panel_draws_offsets_and_log_uniform_scales():
    raters = affine_panel(np.zeros(3), 0.9, 2000, offset_sd=1.0, scale_range=(0.5, 2.0),
                          rng=3)
    a = np.array([r.offset for r in raters])
    b = np.array([r.scale for r in raters])
    assert stats.kstest(a, "norm").pvalue > 1e-3
    assert stats.kstest((np.log(b) - np.log(0.5)) / np.log(4.0), "uniform").pvalue > 1e-3


def test_seeded_scores_repeat_and_bad_settings_are_named(task):
    reward, traj, g = task
    rater = SimulatedRater(reward, g, noise_sd=1.0, mistake_prob=0.2, skip_prob=0.2)
    np.testing.assert_array_equal(rater.score(traj, rng=9), rater.score(traj, rng=9))
    assert not np.array_equal(rater.score(traj, rng=9), rater.score(traj, rng=10),
                              equal_nan=True)
    with pytest.raises(ValueError, match="scale: must be a number > 0"):
        SimulatedRater(reward, g, scale=0.0)
    with pytest.raises(ValueError, match="mistake_prob: must be a probability"):
        SimulatedRater(reward, g, mistake_prob=1.5)
    with pytest.raises(ValueError, match="noise_sd: must be a number >= 0"):
        SimulatedRater(reward, g, noise_sd=-1.0)
    assert dmirl.SimulatedRater is SimulatedRater
