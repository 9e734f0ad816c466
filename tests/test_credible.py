"""Tests of dmirl.credible and BoundReport.credible: the posterior counterpart of Theorems 1-2."""

import json

import numpy as np
import pytest

from dmirl import DMIRL, feature_expectations, grid_mdp, solve
from dmirl.bounds import BoundReport
from dmirl.credible import credible_bound, posterior_draws
from dmirl.estimators import BayesianDMIRL

TAU2, SIGMA2 = 4.0, 0.25


def _world(seed=0):
    """A 4 x 4 grid with 3 Gaussian features and 5 fixed feature sums (the design)."""
    rng = np.random.default_rng(seed)
    mdp = grid_mdp(4, 4, rng.normal(size=(16, 3)), 0.8)
    M = rng.normal(scale=3.0, size=(5, 3))
    return mdp, M


def _conjugate_draws(mdp, M, rng, n_samples=200):
    """Truth from the prior, scores from the likelihood, the exact posterior.

    Returns the posterior draws at the posterior-mean policy and the true quantities.
    """
    w_true = rng.normal(scale=np.sqrt(TAU2), size=M.shape[1])
    v = M @ w_true + rng.normal(scale=np.sqrt(SIGMA2), size=M.shape[0])
    post = BayesianDMIRL(prior_var=TAU2, noise_var=SIGMA2).fit(M, v)
    V, pol = solve(mdp, np.column_stack([mdp.features @ post.coef_,
                                         mdp.features @ w_true]))
    mu = feature_expectations(mdp, pol[:, 0])
    draws = posterior_draws(post, mdp, mu, post.coef_, n_samples, rng)
    truth = dict(evaluation=abs((w_true - post.coef_) @ mu),
                 suboptimality=float(mdp.start @ V[:, 1]) - w_true @ mu, value=w_true @ mu)
    return draws, truth


def test_coverage_is_nominal_when_the_posterior_is_exact():
    # Bayesian coverage: for a truth drawn from the prior, P(true <= bound) equals the
    # posterior probability of the bound. That is the level for the two closed forms;
    # the loss has an atom at 0 (the learned policy is often optimal), so its quantile
    # holds at least the level, exactly the posterior mass below it.
    mdp, M = _world()
    rng = np.random.default_rng(1)
    level, reps = 0.8, 250
    hits = dict(evaluation=0, suboptimality=0, value=0)
    mass = 0.0
    for _ in range(reps):
        draws, truth = _conjugate_draws(mdp, M, rng)
        c = credible_bound(draws, level)
        hits["evaluation"] += truth["evaluation"] <= c.evaluation_bound
        hits["suboptimality"] += truth["suboptimality"] <= c.suboptimality_bound + 1e-9
        hits["value"] += truth["value"] >= c.value_lower
        mass += np.mean(draws.loss <= c.suboptimality_bound + 1e-9) / reps
    cover = {k: h / reps for k, h in hits.items()}
    # standard error of a coverage near 0.8 over 250 problems: 0.025
    assert abs(cover["evaluation"] - level) < 0.075, cover
    assert abs(cover["value"] - level) < 0.075, cover
    assert mass >= level and abs(cover["suboptimality"] - mass) < 0.075, (cover, mass)


def test_closed_form_evaluation_bound_matches_posterior_samples():
    mdp, M = _world(2)
    est = DMIRL("l2").fit(M, M @ np.ones(3))  # another w_hat: the error has a mean
    post = BayesianDMIRL(prior_var=TAU2, noise_var=SIGMA2).fit(M, M @ np.ones(3) + 0.3)
    rep = BoundReport.from_fit(est, M, M @ np.ones(3), mdp, posterior=post, rng=4)
    W = post.sample_coef(50_000, rng=5)
    err = np.abs((W - est.coef_) @ rep.mu_hat)
    for level in (0.5, 0.9, 0.99):
        c = rep.credible(level)
        assert c.evaluation_bound == pytest.approx(np.quantile(err, level), rel=0.03)
        val = W @ rep.mu_hat
        assert c.value_lower == pytest.approx(np.quantile(val, 1 - level),
                                              abs=0.02 * val.std())


def test_loss_samples_are_the_value_loss_of_each_sample():
    mdp, M = _world(4)
    v = M @ np.array([1.0, -2.0, 0.5])
    post = BayesianDMIRL(prior_var=TAU2, noise_var=SIGMA2).fit(M, v)
    rep = BoundReport.from_fit(post, M, v, mdp, posterior=post, n_samples=5, rng=7)
    # brute force: each sample's optimal policy, evaluated on its own, minus the learned one
    W = post.sample_coef(5, rng=np.random.default_rng(7))
    losses = []
    for w in W:
        _, pol = solve(mdp, mdp.features @ w)
        losses.append(w @ feature_expectations(mdp, pol) - w @ rep.mu_hat)
    np.testing.assert_allclose(rep.posterior_draws.loss, np.sort(losses), atol=1e-9)
    assert np.all(rep.posterior_draws.loss >= 0)


def test_bounds_are_monotone_in_the_level_and_seeded():
    mdp, M = _world(5)
    v = M @ np.array([1.0, -2.0, 0.5])
    post = BayesianDMIRL(prior_var=TAU2, noise_var=SIGMA2).fit(M, v)
    rep = BoundReport.from_fit(post, M, v, mdp, posterior=post, n_samples=500, rng=0)
    cs = [rep.credible(lv) for lv in np.linspace(0.01, 0.99, 60)]
    for name in ("evaluation_bound", "suboptimality_bound"):
        x = np.array([getattr(c, name) for c in cs])
        assert np.all(np.diff(x) >= 0) and x[-1] > x[0], name
    low = np.array([c.value_lower for c in cs])
    assert np.all(np.diff(low) <= 0) and low[-1] < low[0]
    v = M @ np.ones(3)
    post = BayesianDMIRL().fit(M, v)
    a = BoundReport.from_fit(post, M, v, mdp, posterior=post, rng=11)
    b = BoundReport.from_fit(post, M, v, mdp, posterior=post, rng=11)
    assert a.credible(0.9) == b.credible(0.9)
    d = json.loads(json.dumps(a.to_dict()))
    assert d["credible"]["level"] == 0.95 and "posterior_draws" not in d
    assert "credible (posterior, 95 %" in a.to_text()


@pytest.mark.parametrize("level", [0, 0.0, 1, 1.0, -0.1, 1.5, float("nan"), float("inf"),
                                   True, "0.9", None])
def test_a_bad_level_is_named(level):
    mdp, M = _world()
    v = M @ np.ones(3)
    post = BayesianDMIRL().fit(M, v)
    rep = BoundReport.from_fit(post, M, v, mdp, posterior=post, n_samples=10, rng=0)
    with pytest.raises(ValueError, match="level: must be a number strictly between 0 and 1"):
        rep.credible(level)


def test_without_a_posterior_credible_says_how_to_get_one():
    mdp, M = _world()
    v = M @ np.ones(3)
    rep = BoundReport.from_fit(DMIRL("l2").fit(M, v), M, v, mdp)
    assert rep.posterior_draws is None and "credible" not in rep.to_dict()
    with pytest.raises(ValueError, match="no posterior"):
        rep.credible(0.9)
    with pytest.raises(ValueError, match="posterior: must be a fitted BayesianDMIRL"):
        BoundReport.from_fit(DMIRL("l2").fit(M, v), M, v, mdp, posterior=DMIRL("l2"))
    with pytest.raises(ValueError, match="n_samples"):
        BoundReport.from_fit(DMIRL("l2").fit(M, v), M, v, mdp,
                             posterior=BayesianDMIRL().fit(M, v), n_samples=0)


def test_the_coverage_example_runs_and_theorem_1_holds_in_its_linear_world():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / "credible_bounds.py"
    spec = importlib.util.spec_from_file_location("credible_bounds_example", path)
    ex = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ex)
    mdp, R, length = ex.linear_world(0)
    x = ex.one_run(mdp, R, length, 9, 0.5, np.random.default_rng(0), 0.95, 50)
    assert x["true_eval"] <= x["thm_eval"] + 1e-9 and x["true_sub"] <= x["thm_sub"] + 1e-9
    assert 0 < x["cred_eval"] < x["thm_eval"] and x["cred_value"] < x["best"]
    assert "linear: 1 runs" in ex.summarise("linear", [x], 0.95)[0]
