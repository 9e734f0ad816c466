"""REML ICC of the crossed model against ANOVA, pingouin, statsmodels and brute force."""

import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import optimize

from dmirl.ratings.agreement import FewItemsWarning, icc
from dmirl.ratings.crossed import icc_reml, reml_deviance

nan = np.nan


def _crossed(rng, nj, ni, s_item=1.5, s_judge=0.8, s_resid=1.0, p_missing=0.0):
    X = (rng.normal(0, s_item, size=ni)[None] + rng.normal(0, s_judge, size=(nj, 1))
         + rng.normal(0, s_resid, size=(nj, ni)) + 5.0)
    X[rng.random((nj, ni)) < p_missing] = nan
    return X


def _quiet(fn, *args, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FewItemsWarning)
        return fn(*args, **kw)


def _long(X):
    import pandas as pd

    jj, ii = np.nonzero(np.isfinite(X))
    return pd.DataFrame({"y": X[jj, ii], "item": ii, "judge": jj, "g": 0})


@pytest.mark.parametrize("seed", range(6))
def test_reml_equals_anova_on_a_complete_design(seed):
    rng = np.random.default_rng(seed)
    nj, ni = int(rng.integers(3, 7)), int(rng.integers(10, 30))
    X = _crossed(rng, nj, ni)
    block = icc(X)
    s2a, s2b = (block.msr - block.mse) / nj, (block.msc - block.mse) / ni
    if min(s2a, s2b) <= 0:  # REML is the ANOVA estimate only inside the parameter space
        pytest.skip("an ANOVA estimate is negative")
    m = icc_reml(X)
    assert m.s2_item == pytest.approx(s2a, rel=1e-6)
    assert m.s2_judge == pytest.approx(s2b, rel=1e-5)
    assert m.s2_resid == pytest.approx(block.mse, rel=1e-6)
    assert m.icc_a1 == pytest.approx(block.icc2_1, rel=1e-6)
    assert m.icc_c1 == pytest.approx(block.icc3_1, rel=1e-6)
    assert m.icc_ak == pytest.approx(block.icc2_k, rel=1e-6)
    assert m.icc_ck == pytest.approx(block.icc3_k, rel=1e-6)
    assert m.mean == pytest.approx(np.mean(X), rel=1e-9)  # balanced: GLS mean = grand mean


@pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::FutureWarning")
@pytest.mark.parametrize("seed", range(3))
def test_reml_icc_equals_pingouin_on_a_complete_design(seed):
    pg = pytest.importorskip("pingouin")
    rng = np.random.default_rng(10 + seed)
    X = _crossed(rng, 4, 20, s_judge=1.0)
    df = _long(X)
    ref = pg.intraclass_corr(df, targets="item", raters="judge",
                             ratings="y").set_index("Type")
    m = icc_reml(X)
    assert m.icc_a1 == pytest.approx(ref.loc["ICC(A,1)", "ICC"], rel=1e-6)
    assert m.icc_c1 == pytest.approx(ref.loc["ICC(C,1)", "ICC"], rel=1e-6)


def _statsmodels_fit(X):
    smf = pytest.importorskip("statsmodels.formula.api")
    model = smf.mixedlm("y ~ 1", _long(X), groups="g", re_formula="0",
                        vc_formula={"item": "0 + C(item)", "judge": "0 + C(judge)"})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = model.fit(reml=True, method=["lbfgs"])
    vc = dict(zip(res.model.exog_vc.names, res.vcomp))
    return vc["item"], vc["judge"], res.scale, res.llf


@pytest.mark.parametrize("seed, p_missing", [(0, 0.0), (1, 0.5), (2, 0.6), (3, 0.7)])
def test_reml_matches_statsmodels_mixedlm_with_crossed_variance_components(seed, p_missing):
    rng = np.random.default_rng(seed)
    X = _crossed(rng, 6, 30, p_missing=p_missing)
    s2a, s2b, s2e, llf = _statsmodels_fit(X)
    m = icc_reml(X)
    # same optimum, and a restricted likelihood at least as high as statsmodels'
    assert m.s2_item == pytest.approx(s2a, rel=1e-3)
    assert m.s2_judge == pytest.approx(s2b, rel=1e-3)
    assert m.s2_resid == pytest.approx(s2e, rel=1e-3)
    ours = -0.5 * reml_deviance(X, m.s2_item, m.s2_judge, m.s2_resid)
    assert ours >= llf - 1e-7
    assert ours == pytest.approx(llf, abs=1e-4)


def test_reml_deviance_is_statsmodels_restricted_likelihood():
    # the dense formula used below as the brute-force reference is the textbook one
    X = _crossed(np.random.default_rng(4), 5, 20, p_missing=0.4)
    s2a, s2b, s2e, llf = _statsmodels_fit(X)
    assert -0.5 * reml_deviance(X, s2a, s2b, s2e) == pytest.approx(llf, rel=1e-10)


@pytest.mark.parametrize("seed", range(2))
def test_reml_optimum_equals_brute_force_maximisation_on_a_tiny_design(seed):
    rng = np.random.default_rng(20 + seed)
    X = _crossed(rng, 4, 8, p_missing=0.45)
    X[:2, :2] = [[1.0, 3.0], [2.0, 5.0]]  # some overlap whatever the draw

    def dev(logs):
        return reml_deviance(X, *np.exp(logs))

    best = min((optimize.minimize(dev, start, method="Nelder-Mead",
                                  options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 20000})
                for start in ([0, 0, 0], [1, -2, -1], [-2, 1, 0], [0, -6, 0])),
               key=lambda r: r.fun)
    m = _quiet(icc_reml, X)
    ours = reml_deviance(X, max(m.s2_item, 1e-300), max(m.s2_judge, 1e-300), m.s2_resid)
    assert ours <= best.fun + 1e-7  # nothing beats it
    s2a, s2b, s2e = np.exp(best.x)
    if best.fun - ours < 1e-6 and min(s2a, s2b) > 1e-3:  # an inner optimum: the same point
        assert m.s2_item == pytest.approx(s2a, rel=1e-3)
        assert m.s2_judge == pytest.approx(s2b, rel=1e-3)
        assert m.s2_resid == pytest.approx(s2e, rel=1e-3)


def test_boundary_optimum_no_judge_effect():
    # judges identical up to noise and shifts exactly removed: s2_judge -> 0
    rng = np.random.default_rng(7)
    X = _crossed(rng, 5, 40, s_judge=0.0, p_missing=0.3)
    X -= np.nanmean(X, axis=1, keepdims=True) - np.nanmean(X)
    m = icc_reml(X)
    assert m.s2_judge < 1e-6 * m.s2_resid
    assert m.icc_a1 == pytest.approx(m.icc_c1, abs=1e-6)


def test_interval_contains_the_estimate_and_narrows_with_more_items():
    rng = np.random.default_rng(3)
    small = icc_reml(_crossed(rng, 6, 15, p_missing=0.5))
    large = icc_reml(_crossed(rng, 6, 200, p_missing=0.5))
    for m in (small, large):
        for est, (lo, hi) in ((m.icc_a1, m.icc_a1_ci), (m.icc_c1, m.icc_c1_ci),
                              (m.icc_ak, m.icc_ak_ci)):
            assert 0.0 <= lo <= est <= hi <= 1.0
    # the consistency ICC narrows with items; ICC(A,1) also needs more judges (its
    # judge variance rests on 6 of them)
    assert large.icc_c1_ci[1] - large.icc_c1_ci[0] < 0.6 * (small.icc_c1_ci[1]
                                                            - small.icc_c1_ci[0])


def test_interval_endpoints_are_where_the_profile_crosses_the_chi2_quantile():
    from scipy import stats

    X = _crossed(np.random.default_rng(5), 5, 25, p_missing=0.4)
    m = icc_reml(X)
    q = stats.chi2.ppf(0.95, 1)
    d_min = reml_deviance(X, m.s2_item, m.s2_judge, m.s2_resid)

    def profile(rho):  # brute force: minimise the dense deviance with icc_a1 held at rho
        def dev(x):
            c, log_t = 1 / (1 + np.exp(-x[0])), x[1]
            tot = np.exp(log_t)
            return reml_deviance(X, rho * tot, (1 - rho) * c * tot, (1 - rho) * (1 - c) * tot)
        return min(optimize.minimize(dev, s, method="Nelder-Mead",
                                     options={"xatol": 1e-9, "fatol": 1e-10}).fun
                   for s in ([0.0, 1.0], [-3.0, 1.0], [2.0, 0.5]))

    for end in m.icc_a1_ci:
        if 0.0 < end < 1.0:
            assert profile(end) - d_min == pytest.approx(q, abs=2e-3)


@pytest.mark.slow
def test_profile_interval_covers_the_true_icc_at_about_the_nominal_rate():
    # 120 studies of 40 items, 8 judges, 3 random judges per item (an incomplete design)
    rng = np.random.default_rng(2024)
    s2a, s2b, s2e = 1.0, 0.3, 1.0
    truth = s2a / (s2a + s2b + s2e)
    hits, reps = 0, 120
    for _ in range(reps):
        X = _crossed(rng, 8, 40, *np.sqrt([s2a, s2b, s2e]))
        keep = np.zeros_like(X, dtype=bool)
        for i in range(40):
            keep[rng.choice(8, 3, replace=False), i] = True
        X[~keep] = nan
        lo, hi = icc_reml(X, confidence=0.9).icc_a1_ci
        hits += lo <= truth <= hi
    # nominal 0.90; the binomial sd over 120 studies is 0.027
    assert 0.82 <= hits / reps <= 0.97


def test_few_items_warn_and_enough_do_not():
    rng = np.random.default_rng(0)
    X = _crossed(rng, 3, 30)
    X[:, 9:] = nan
    X[0, 9:] = 1.0 + np.arange(21)  # items 9.. have one score each
    with pytest.warns(FewItemsWarning, match="9 items with 2\\+ scores"):
        icc_reml(X)
    X[1, 9] = 3.0
    with warnings.catch_warnings():
        warnings.simplefilter("error", FewItemsWarning)
        icc_reml(X)


@pytest.mark.parametrize("X, note", [
    (np.array([[1.0, 2.0, 3.0]]), "one judge"),
    (np.array([[1.0, nan, 4.0], [nan, 2.0, nan]]), "no overlap"),
    (np.full((3, 12), 4.0), "all scores are equal"),
    (np.array([[1.0], [2.0]]), "one item"),
])
def test_undefined_designs_give_nan_and_say_why(X, note):
    m = _quiet(icc_reml, X)
    assert math.isnan(m.icc_a1) and math.isnan(m.icc_a1_ci[0]) and note in m.note


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="confidence"):
        icc_reml(np.ones((2, 2)), confidence=1.5)
    with pytest.raises(ValueError, match="infinite"):
        icc_reml(np.array([[1.0, np.inf], [1.0, 2.0]]))
    with pytest.raises(ValueError, match="ratings: expected an"):
        icc_reml(np.ones(4))


@st.composite
def _designs(draw):
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    nj, ni = draw(st.integers(3, 6)), draw(st.integers(10, 25))
    X = _crossed(rng, nj, ni, p_missing=draw(st.floats(0.0, 0.5)))
    X[:2, :] = _crossed(rng, 2, ni)[:, :]  # every item pairable
    return X, rng


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_designs(), st.floats(-50, 50), st.floats(0.1, 10))
def test_icc_is_invariant_to_relabelling_and_affine_rescaling(design, shift, stretch):
    X, rng = design
    base = icc_reml(X, interval=False)
    perm = X[rng.permutation(X.shape[0])][:, rng.permutation(X.shape[1])]
    for Y in (perm, X * stretch + shift):
        other = icc_reml(Y, interval=False)
        assert other.icc_a1 == pytest.approx(base.icc_a1, abs=1e-6)
        assert other.icc_c1 == pytest.approx(base.icc_c1, abs=1e-6)
    assert icc_reml(X * stretch, interval=False).s2_resid == pytest.approx(stretch**2 * base.s2_resid,
                                                           rel=1e-5)


@pytest.mark.parametrize("nj, ni", [(5, 20), (25, 6)])  # items eliminated, then judges
def test_profiled_deviance_equals_the_dense_restricted_likelihood(nj, ni):
    from dmirl.ratings.crossed import _Design

    rng = np.random.default_rng(nj)
    X = _crossed(rng, nj, ni, p_missing=0.5)
    jj, ii = np.nonzero(np.isfinite(X))
    design = _Design(jj, ii, X[jj, ii], nj, ni)
    assert design.items_big == (ni >= nj)
    for t_item2, t_judge2 in [(0.3, 2.0), (4.0, 0.01), (1.0, 0.0), (0.0, 0.5)]:
        dev, s2e, _ = design.deviance(t_item2, t_judge2, parts=True)
        ref = reml_deviance(X, t_item2 * s2e, t_judge2 * s2e, s2e)
        assert dev == pytest.approx(ref, rel=1e-10)


def test_sparse_and_dense_designs_give_the_same_deviance():
    from dmirl.ratings.crossed import _Design

    rng = np.random.default_rng(0)
    nj, ni = 40, 1200  # 48000 cells: the sparse path
    X = np.full((nj, ni), nan)
    for i in range(ni):
        X[rng.choice(nj, 2, replace=False), i] = rng.normal(size=2)
    jj, ii = np.nonzero(np.isfinite(X))
    sparse_design = _Design(jj, ii, X[jj, ii], nj, ni)
    dense_design = _Design(jj, ii, X[jj, ii], nj, ni)
    dense_design.dense, dense_design.cross = True, dense_design.cross.toarray()
    assert not sparse_design.dense
    for theta in [(0.5, 0.2), (3.0, 1.0)]:
        assert sparse_design.deviance(*theta) == pytest.approx(dense_design.deviance(*theta),
                                                               rel=1e-12)


def test_a_sparse_study_recovers_the_true_icc():
    # 21 judges, 349 trajectories, 3 random judges each: the design whose largest crossed
    # block was 2 judges x a handful of items
    rng = np.random.default_rng(21)
    nj, ni = 21, 349
    s2a, s2b, s2e = 2.0, 0.5, 1.0
    X = np.full((nj, ni), nan)
    a, b = rng.normal(0, np.sqrt(s2a), ni), rng.normal(0, np.sqrt(s2b), nj)
    for i in range(ni):
        js = rng.choice(nj, 3, replace=False)
        X[js, i] = 5 + a[i] + b[js] + rng.normal(0, np.sqrt(s2e), 3)
    m = icc_reml(X)
    truth = s2a / (s2a + s2b + s2e)
    assert m.icc_a1_ci[0] <= truth <= m.icc_a1_ci[1] and abs(m.icc_a1 - truth) < 0.08
    assert m.icc_c1_ci[0] <= s2a / (s2a + s2e) <= m.icc_c1_ci[1]


@pytest.mark.parametrize("case", ["perfect", "judges only", "noise"])
def test_extreme_designs_give_valid_estimates_and_intervals(case):
    rng = np.random.default_rng(0)
    a = rng.normal(0, 1, 20)
    if case == "perfect":  # residual 1e-7 of the item spread: ICC 1 to working precision
        X = np.tile(a, (4, 1)) + rng.normal(0, 1e-7, (4, 20))
        X[rng.random(X.shape) < 0.3] = nan
    elif case == "judges only":  # no item effect, huge judge shifts
        X = rng.normal(size=(5, 30)) + 100 * np.arange(5)[:, None]
    else:
        X = rng.normal(size=(5, 30))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        m = icc_reml(X)
    for est, (lo, hi) in ((m.icc_a1, m.icc_a1_ci), (m.icc_c1, m.icc_c1_ci)):
        assert 0.0 <= lo <= est <= hi <= 1.0
    if case == "perfect":
        assert m.icc_a1 > 1 - 1e-6 and m.icc_a1_ci[1] == 1.0
    elif case == "judges only":
        assert m.icc_a1 < 1e-3 and m.s2_judge > 1e4
    else:
        assert m.icc_a1_ci[0] == 0.0 and m.icc_a1_ci[1] < 0.5
