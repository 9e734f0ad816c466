"""Krippendorff's alpha (interval, ordinal) and its bootstrap interval over items."""

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dmirl.ratings.agreement import FewItemsWarning
from dmirl.ratings.alpha import alpha_interval, krippendorff_alpha

nan = np.nan


def _discrete(rng, nj, ni, p_missing=0.4, levels=7):
    truth = rng.normal(0, 1.5, size=ni)
    X = np.clip(np.round(truth[None] + rng.normal(0, 1, size=(nj, ni)) + 3), 0, levels - 1)
    X[rng.random((nj, ni)) < p_missing] = nan
    X[:2, :3] = [[0.0, 2.0, 5.0], [1.0, 2.0, 6.0]]  # pairable items with spread, always
    return X


@pytest.mark.parametrize("level", ["interval", "ordinal"])
@pytest.mark.parametrize("seed", range(6))
def test_alpha_equals_the_krippendorff_package(seed, level):
    krippendorff = pytest.importorskip("krippendorff")
    rng = np.random.default_rng(seed)
    X = _discrete(rng, int(rng.integers(2, 7)), int(rng.integers(5, 60)),
                  levels=int(rng.integers(3, 12)))
    ref = krippendorff.alpha(reliability_data=X, level_of_measurement=level)
    assert krippendorff_alpha(X, level) == pytest.approx(ref, rel=1e-10, abs=1e-12)


def test_ordinal_alpha_of_the_published_example():
    # Krippendorff (2011), section C: the same data at the ordinal level: 0.815
    X = np.array([
        [1, 2, 3, 3, 2, 1, 4, 1, 2, nan, nan, nan],
        [1, 2, 3, 3, 2, 2, 4, 1, 2, 5, nan, 3],
        [nan, 3, 3, 3, 2, 3, 4, 2, 2, 5, 1, nan],
        [1, 2, 3, 3, 2, 4, 4, 1, 2, 5, 1, nan],
    ])
    assert krippendorff_alpha(X, "ordinal") == pytest.approx(0.815, abs=5e-4)


@pytest.mark.parametrize("level", ["interval", "ordinal"])
def test_bootstrap_equals_resampling_items_explicitly(level):
    rng = np.random.default_rng(1)
    X = _discrete(rng, 5, 40)
    res = alpha_interval(X, level, confidence=0.9, n_boot=200, rng=7)
    # the same draws, applied by copying columns, alpha computed from scratch
    pair = X[:, np.isfinite(X).sum(axis=0) >= 2]
    u = pair.shape[1]
    picks = np.random.default_rng(7).integers(0, u, size=(200, u))
    boots = [krippendorff_alpha(pair[:, idx], level) for idx in picks]
    lo, hi = np.quantile(boots, [0.05, 0.95])
    assert res.ci == pytest.approx((lo, hi), rel=1e-10)
    assert res.alpha == krippendorff_alpha(X, level) and res.n_pairable == u
    assert res.ci[0] < res.alpha < res.ci[1]


def test_bootstrap_is_seeded():
    X = _discrete(np.random.default_rng(2), 4, 30)
    a = alpha_interval(X, rng=3)
    assert alpha_interval(X, rng=3) == a
    assert alpha_interval(X, rng=4).ci != a.ci


def test_bootstrap_interval_covers_the_population_alpha():
    # a large population's alpha is the target; 60 studies of 40 items drawn from it
    rng = np.random.default_rng(11)
    pop = _discrete(rng, 4, 20000, p_missing=0.0)
    truth = krippendorff_alpha(pop, "interval")
    hits = 0
    for _ in range(60):
        cols = rng.choice(pop.shape[1], 40, replace=False)
        lo, hi = alpha_interval(pop[:, cols], n_boot=400, confidence=0.9, rng=rng).ci
        hits += lo <= truth <= hi
    assert 0.75 <= hits / 60 <= 1.0  # nominal 0.90 (percentile intervals run a bit short)


def test_few_items_warn():
    X = _discrete(np.random.default_rng(0), 3, 8, p_missing=0.0)
    with pytest.warns(FewItemsWarning, match="8 items with 2\\+ scores"):
        alpha_interval(X, n_boot=10)
    X = _discrete(np.random.default_rng(0), 3, 12, p_missing=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", FewItemsWarning)
        alpha_interval(X, n_boot=10)


def test_undefined_alpha_has_no_interval():
    with warnings.catch_warnings():
        warnings.simplefilter("error", FewItemsWarning)  # undefined: a note, not a warning
        res = alpha_interval(np.array([[1.0, nan], [nan, 2.0]]))
    assert math.isnan(res.alpha) and all(math.isnan(x) for x in res.ci)


@pytest.mark.parametrize("kw, match", [
    ({"level": "nominal"}, "level: must be one of"),
    ({"confidence": 0.0}, "confidence"),
    ({"n_boot": 0}, "n_boot"),
    ({"n_boot": 2.5}, "n_boot"),
])
def test_bad_arguments_are_named(kw, match):
    with pytest.raises(ValueError, match=match):
        alpha_interval(np.ones((2, 12)), **kw)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(-20, 20), st.sampled_from(["interval", "ordinal"]))
def test_alpha_is_invariant_to_relabelling_and_shifts(seed, shift, level):
    rng = np.random.default_rng(seed)
    X = _discrete(rng, int(rng.integers(2, 6)), int(rng.integers(4, 30)))
    a = krippendorff_alpha(X, level)
    perm = X[rng.permutation(X.shape[0])][:, rng.permutation(X.shape[1])]
    assert krippendorff_alpha(perm, level) == pytest.approx(a, rel=1e-9, abs=1e-12)
    assert krippendorff_alpha(X + shift, level) == pytest.approx(a, rel=1e-9, abs=1e-12)
    if level == "ordinal":  # only the order counts
        assert krippendorff_alpha(np.exp(X / 3.0), level) == pytest.approx(a, rel=1e-9,
                                                                            abs=1e-12)
