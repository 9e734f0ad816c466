"""The recommended defaults of the doors (docs/experiments.md, "Defaults of dmirl learn")."""

import numpy as np
import pytest

from dmirl import DMIRL, DMIRLCV
from dmirl.estimators import recommend, recommended_estimator


@pytest.mark.parametrize("k, r, method, cv", [
    (63056, 30, "ridge", True),   # the expanded pool: ridge, alpha by leave-one-out
    (31, 30, "ridge", True),
    (30, 30, "l2", False),        # as many scores as features: least squares
    (5, 30, "l2", False),
    (63056, 2, "l2", False),      # too few scores to cross-validate
])
def test_auto_follows_the_pool_size(k, r, method, cv):
    rec = recommend(k, r)
    assert (rec.method, rec.cv, rec.feature_scale) == (method, cv, "std")


@pytest.mark.parametrize("method, scale", [("lasso", "max"), ("ridge", "std"),
                                           ("enet", "std"), ("l2", "std"), ("linf", "std")])
def test_named_method_gets_its_best_ranked_scaling_and_no_cv(method, scale):
    rec = recommend(63056, 30, method)
    assert rec.feature_scale == scale and rec.cv is False


@pytest.mark.parametrize("kwargs, message", [
    (dict(method="l2", cv=True), "cv: chooses the penalty"),
    (dict(method="auto", cv=False), "cv: False needs a named method"),
    (dict(method="ols"), "method: must be one of"),
    (dict(feature_scale="mean"), "feature_scale: must be 'auto' or one of"),
])
def test_recommend_refuses_bad_combinations(kwargs, message):
    with pytest.raises(ValueError, match=message):
        recommend(100, 30, **kwargs)


def test_auto_with_cv_on_a_small_pool_says_there_is_no_penalty():
    with pytest.raises(ValueError, match="default method for these data is 'l2'"):
        recommend(5, 30, cv=True)


def test_estimator_carries_the_scale_measured_on_phi_states():
    rng = np.random.default_rng(0)
    Phi = rng.random((40, 60)) * np.arange(1, 61)
    est = recommended_estimator(Phi, 10)
    assert isinstance(est, DMIRLCV) and est.method == "ridge" and est.cv is None
    np.testing.assert_allclose(est.feature_scale, Phi.std(axis=0))
    states = np.arange(0, 40, 3)
    est = recommended_estimator(Phi, 10, "lasso", states=states, alpha=0.1)
    assert isinstance(est, DMIRL) and est.alpha == 0.1
    np.testing.assert_allclose(est.feature_scale, np.abs(Phi[states]).max(axis=0))
    assert recommended_estimator(Phi, 10, "l2", feature_scale="none").feature_scale == "none"


@pytest.mark.parametrize("kwargs, message", [
    (dict(alpha=0.1), "alpha: only for a named ridge"),
    (dict(method="ridge", cv=True, alpha=0.1), "alpha: only for a named ridge"),
    (dict(method="ridge", alphas=[1.0]), "alphas, folds: only with cross-validation"),
    (dict(method="lasso", cv=True, folds=1), "folds: must be an integer >= 2"),
])
def test_estimator_refuses_options_it_would_ignore(kwargs, message):
    Phi = np.random.default_rng(0).random((40, 60))
    with pytest.raises(ValueError, match=message):
        recommended_estimator(Phi, 10, **kwargs)
