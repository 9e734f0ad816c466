"""Rater-aware DM-IRL: the plain posterior as a special case, a brute-force posterior,
the monotone bound, recovery of the judges and bad input."""

import warnings

import numpy as np
import pytest
from scipy.special import log_ndtr, logsumexp
from sklearn.base import clone

from dmirl import BayesianDMIRL, RaterDMIRL
from dmirl.estimators.raters import RaterConvergenceWarning, UnderdeterminedJudgeWarning


def _panel(n_items=30, k=5, offsets=(0.0, 1.0, -0.8, 0.4), scales=(1.0, 0.5, 1.8, 1.2),
           noise=0.1, seed=0):
    """Every judge scores every item: rows of M repeated, one per score."""
    rng = np.random.default_rng(seed)
    M = rng.random((n_items, k)) * 3
    w = rng.normal(size=k)
    f = M @ w
    X, y, judges = [], [], []
    for j, (a, b) in enumerate(zip(offsets, scales)):
        X.append(M)
        y.append(a + b * f + rng.normal(0, noise, n_items))
        judges += [j] * n_items
    return np.vstack(X), np.concatenate(y), np.array(judges), w


def test_one_reference_judge_reduces_to_the_plain_posterior():
    rng = np.random.default_rng(1)
    M = rng.random((12, 6)) * 4
    v = M @ rng.normal(size=6) + rng.normal(0, 0.5, 12)
    est = RaterDMIRL(prior_var=2.0, noise_var=0.25, reference="ann").fit(
        M, v, judges=["ann"] * 12)
    plain = BayesianDMIRL(prior_var=2.0, noise_var=0.25).fit(M, v)
    np.testing.assert_allclose(est.coef_, plain.coef_, rtol=1e-10, atol=1e-12)
    Phi = rng.random((20, 6))
    np.testing.assert_allclose(est.reward_std(Phi), plain.reward_std(Phi), rtol=1e-9)
    # q(w) is the exact posterior, so the bound is the log evidence
    np.testing.assert_allclose(est.elbo_, plain.log_evidence_, rtol=1e-10)
    np.testing.assert_array_equal(est.offset_, [0.0])
    np.testing.assert_array_equal(est.scale_, [1.0])
    # and with tau^2 by empirical Bayes, the same evidence maximum
    est = RaterDMIRL(noise_var=0.25, reference="ann").fit(M, v, judges=["ann"] * 12)
    plain = BayesianDMIRL(noise_var=0.25).fit(M, v)
    assert est.elbo_ >= plain.log_evidence_ - 1e-9  # BayesianDMIRL maximises on a grid
    np.testing.assert_allclose(est.prior_var_, plain.prior_var_, rtol=1e-2)
    np.testing.assert_allclose(est.coef_, plain.coef_, rtol=1e-2, atol=1e-6)


def _brute_force(psi0, v0, psi1, v1, tau2, s2, sa2, sb2, box, n=121, faces=True):
    """Posterior means of (w, a1, b1) and log p(v) on a grid over ``box``: judge 0
    fixed at a = 0, b = 1, judge 1 free, k = 1, known noise."""
    axes = [np.linspace(lo, hi, n) for lo, hi in box]
    w, a, b = np.meshgrid(*axes, indexing="ij")
    logp = -0.5 * w ** 2 / tau2 - 0.5 * np.log(2 * np.pi * tau2)
    logp = logp - 0.5 * a ** 2 / sa2 - 0.5 * np.log(2 * np.pi * sa2)
    logp = logp - 0.5 * (b - 1) ** 2 / sb2 - 0.5 * np.log(2 * np.pi * sb2) \
        - log_ndtr(1 / np.sqrt(sb2))
    for p, x in zip(psi0, v0):
        logp = logp - 0.5 * (x - w * p) ** 2 / s2 - 0.5 * np.log(2 * np.pi * s2)
    for p, x in zip(psi1, v1):
        logp = logp - 0.5 * (x - a - b * w * p) ** 2 / s2 - 0.5 * np.log(2 * np.pi * s2)
    cell = np.prod([ax[1] - ax[0] for ax in axes])
    log_z = logsumexp(logp) + np.log(cell)
    post = np.exp(logp - logsumexp(logp))
    # the box holds the posterior: no mass on its faces
    assert not faces or max(post[0].sum(), post[-1].sum(), post[:, 0].sum(), post[:, -1].sum(),
               post[:, :, 0].sum(), post[:, :, -1].sum()) < 1e-6
    return log_z, [float((post * g).sum()) for g in (w, a, b)]


def test_bound_and_means_match_a_brute_force_posterior_on_a_tiny_case():
    """A reference judge with 20 scores pins w; a second judge's offset and scale are
    then nearly independent of w, the mean-field bound is nearly tight and its means
    are the posterior's."""
    rng = np.random.default_rng(3)
    psi0, psi1 = rng.uniform(0.5, 2.0, 20), rng.uniform(0.5, 2.0, 8)
    v0 = 1.2 * psi0 + rng.normal(0, 0.1, 20)
    v1 = 0.7 + 0.6 * 1.2 * psi1 + rng.normal(0, 0.1, 8)
    X = np.concatenate([psi0, psi1])[:, None]
    y = np.concatenate([v0, v1])
    est = RaterDMIRL(prior_var=1.0, noise_var=0.01, reference=0, offset_prior_std=1.0,
                     scale_prior_std=0.5).fit(X, y, judges=[0] * 20 + [1] * 8)
    sa2 = float(np.mean(y ** 2))
    sd_w = float(est.predict(np.ones((1, 1)), return_std=True)[1][0])
    box = [(est.coef_[0] - 10 * sd_w, est.coef_[0] + 10 * sd_w),
           (est.offset_[1] - 10 * est.offset_std_[1], est.offset_[1] + 10 * est.offset_std_[1]),
           (est.scale_[1] - 10 * est.scale_std_[1], est.scale_[1] + 10 * est.scale_std_[1])]
    log_z, (mw, ma, mb) = _brute_force(psi0, v0, psi1, v1, 1.0, 0.01, sa2, 0.25, box)
    assert est.elbo_ <= log_z + 1e-6  # a lower bound
    assert log_z - est.elbo_ < 0.15  # and a close one here (0.10 nats: w and b1 correlate)
    np.testing.assert_allclose(est.coef_[0], mw, atol=0.1 * sd_w)
    np.testing.assert_allclose(est.offset_[1], ma, atol=0.1 * est.offset_std_[1])
    np.testing.assert_allclose(est.scale_[1], mb, atol=0.1 * est.scale_std_[1])


@pytest.mark.parametrize("prior_var", [0.5, "evidence"])
def test_the_bound_stays_below_the_brute_force_evidence_without_a_reference(prior_var):
    """One free judge, k = 1: only b w is well identified (the scale is the prior's), the
    parameter-expanded steps move along that ridge, and the bound stays a lower bound."""
    rng = np.random.default_rng(5)
    psi = rng.uniform(0.5, 2.0, 10)
    v = 0.4 + 0.9 * psi + rng.normal(0, 0.2, 10)
    est = RaterDMIRL(prior_var=prior_var, noise_var=0.04).fit(psi[:, None], v)
    sa2 = float(np.mean(v ** 2))
    log_z, _ = _brute_force([], [], psi, v, est.prior_var_, 0.04, sa2, 0.25,
                            [(-6, 6), (-4, 4), (1e-9, 4)], n=161, faces=False)
    assert est.elbo_ <= log_z + 1e-6
    assert log_z - est.elbo_ < 2.0  # mean field on the w-b ridge: 1.8 nats here


def test_expansion_step_gain_is_the_change_of_the_prior_terms():
    """The parameter-expanded step's gain against numerical integration of
    ``E_q[log p(b / c)] + H(b / c)`` under a truncated-normal q(b) per judge."""
    from scipy.integrate import quad
    from scipy.stats import truncnorm

    from dmirl.estimators.raters import _expansion

    sb2 = 0.25
    prior = truncnorm(-1 / 0.5, 100.0, loc=1.0, scale=0.5)  # upper bound: no mass
    qs = [truncnorm(-m / s, 100.0, loc=m, scale=s) for m, s in [(0.6, 0.2), (1.9, 0.3)]]
    Eb = np.array([q.mean() for q in qs])
    Eb2 = np.array([q.var() + q.mean() ** 2 for q in qs])

    def terms(c):
        total = 0.0
        for q in qs:
            # b' = b / c has density c q(c b'); E log p(b') + H(b')
            e_log_p = quad(lambda b, q=q: q.pdf(b) * prior.logpdf(b / c), 1e-12, 20.0,
                           limit=200)[0]
            total += e_log_p + q.entropy() - np.log(c)
        return total

    c, gain = _expansion(Eb, Eb2, sb2, None, 3)
    np.testing.assert_allclose(gain, terms(c) - terms(1.0), rtol=1e-6)
    for c2 in (0.9 * c, 1.1 * c):  # and c is the best rescaling
        assert terms(c2) < terms(c)
    c, gain = _expansion(Eb, Eb2, sb2, 2.5, 3)  # fixed tau^2: the prior of w moves too
    extra = 3 * np.log(c) - 0.5 * (c * c - 1) * 2.5
    np.testing.assert_allclose(gain, terms(c) - terms(1.0) + extra, rtol=1e-6)


@pytest.mark.parametrize("kw", [{}, {"prior_var": 1.0}, {"noise_var": 0.01},
                                {"reference": 0}])
def test_the_bound_never_decreases(kw):
    X, y, judges, _ = _panel(n_items=15, seed=2)
    est = RaterDMIRL(max_iter=60, **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RaterConvergenceWarning)
        est.fit(X, y, judges=judges)
    steps = np.diff(est.elbo_history_)
    assert est.n_iter_ >= 5
    assert steps.min() >= -1e-9 * abs(est.elbo_)


def test_recovers_offsets_scales_noise_and_the_reward_direction():
    offsets, scales = (0.0, 1.0, -0.8, 0.4), (1.0, 0.5, 1.8, 1.2)
    X, y, judges, w = _panel(offsets=offsets, scales=scales, noise=0.1)
    est = RaterDMIRL().fit(X, y, judges=judges)
    assert est.converged_
    assert est.judges_ == (0, 1, 2, 3)
    np.testing.assert_allclose(est.offset_, offsets, atol=0.15)
    # the scale of w against b is fixed by the prior only: compare ratios
    np.testing.assert_allclose(est.scale_ / est.scale_[0], np.array(scales) / scales[0],
                               rtol=0.05)
    np.testing.assert_allclose(np.sqrt(est.noise_), 0.1, rtol=0.5)
    assert np.corrcoef(est.coef_, w)[0, 1] > 0.999
    # pooling the judges' scores into one plain posterior does worse
    plain = BayesianDMIRL().fit(X, y)
    assert np.corrcoef(plain.coef_, w)[0, 1] < np.corrcoef(est.coef_, w)[0, 1]


def test_reference_judge_fixes_units_and_predict_judge_maps_them():
    X, y, judges, w = _panel(offsets=(0.0, 2.0), scales=(1.0, 3.0), noise=0.05)
    est = RaterDMIRL(reference=0).fit(X, y, judges=judges)
    np.testing.assert_allclose(est.scale_, [1.0, 3.0], rtol=0.05)
    np.testing.assert_allclose(est.offset_, [0.0, 2.0], atol=0.2)
    np.testing.assert_allclose(est.coef_, w, rtol=0.1, atol=0.05)
    pred = est.predict_judge(X[:3], [1, 1, 1])
    np.testing.assert_allclose(pred, 2.0 + 3.0 * (X[:3] @ w), atol=0.3)
    mean, std = est.predict(X[:3], return_std=True)
    assert mean.shape == std.shape == (3,)


def test_bad_input_is_named():
    X, y, judges, _ = _panel(n_items=5)
    with pytest.raises(ValueError, match="judges: got 19 labels for 20 scores"):
        RaterDMIRL().fit(X, y, judges=judges[:-1])
    yb = y.copy()
    yb[3] = np.nan
    with pytest.raises(ValueError, match="scores: 1 value is not finite"):
        RaterDMIRL().fit(X, yb, judges=judges)
    jb = judges.astype(float)
    jb[2] = np.nan
    with pytest.raises(ValueError, match="judges: 1 labels are NaN"):
        RaterDMIRL().fit(X, y, judges=jb)
    with pytest.raises(ValueError, match="reference: judge 'zed' gave no score"):
        RaterDMIRL(reference="zed").fit(X, y, judges=judges)
    with pytest.raises(ValueError, match="scale_prior_std"):
        RaterDMIRL(scale_prior_std=-1).fit(X, y, judges=judges)
    with pytest.raises(TypeError, match="judges: expected one label per score"):
        RaterDMIRL().fit(X, y, judges="abc")


def test_a_judge_with_one_score_warns():
    X, y, judges, _ = _panel(n_items=6, offsets=(0.0, 0.5), scales=(1.0, 1.0))
    X = np.vstack([X, X[:1]])
    y = np.append(y, 1.0)
    judges = np.append(judges, 7)
    with pytest.warns(UnderdeterminedJudgeWarning, match="1 judges gave fewer than 3 scores"):
        est = RaterDMIRL(max_iter=50).fit(X, y, judges=judges)
    assert est.n_scores_.tolist() == [6, 6, 1]


def test_clone_keeps_parameters():
    est = RaterDMIRL(reference="a", scale_prior_std=0.3)
    c = clone(est)
    assert c.get_params() == est.get_params()


def test_origin_ridge_is_crossed_with_a_constant_feature():
    """With a constant feature the judges' offsets and the reward's origin trade off;
    the expanded step along it keeps the bound monotone and the sweeps few."""
    X, y, judges, _ = _panel(n_items=20, k=3, seed=4)
    X = np.column_stack([X, np.ones(len(X))])
    est = RaterDMIRL(max_iter=300).fit(X, y, judges=judges)
    assert est.converged_ and est.n_iter_ < 100
    assert np.diff(est.elbo_history_).min() >= -1e-9 * abs(est.elbo_)
