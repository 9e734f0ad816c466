"""The layer every estimator shares: one validator, declared parameters, one ``reward``."""

import warnings

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.model_selection import GridSearchCV, KFold
from sklearn.utils.estimator_checks import check_estimator

import dmirl
from dmirl._validation import InvalidParameterError
from dmirl.baselines import (
    BradleyTerry,
    MaxEntIRL,
    OrdinalRegression,
    RankingLoss,
    RatingRL,
    ScoreFilteredMaxEnt,
    pairwise_comparisons,
)
from dmirl.estimators import DMIRL, DMIRLCV, BayesianDMIRL, RaterDMIRL, RewardMixin

# every estimator regressing scores on M, with parameters quick to fit
SCORED = [DMIRL(), DMIRL(method="lasso", alpha=1e-2), DMIRLCV(alphas=4), BayesianDMIRL(),
          BradleyTerry(), OrdinalRegression(n_classes=3), RaterDMIRL(max_iter=50),
          RatingRL(n_classes=3), RankingLoss(n_classes=3)]


def _ids(ests):
    return [type(e).__name__ + ("" if not hasattr(e, "method") else f"-{e.method}")
            for e in ests]


def _data(seed=0, r=24, k=4):
    rng = np.random.default_rng(seed)
    Phi = rng.random((30, k))
    Z = rng.random((r, 30))
    M = Z @ Phi
    v = M @ rng.normal(size=k) + 0.05 * rng.normal(size=r)
    return Phi, M, v


def _mdp_and_trajectories():
    rng = np.random.default_rng(0)
    Phi = rng.random((12, 3))
    mdp = dmirl.grid_mdp(3, 4, Phi, 0.9)
    traj = dmirl.rollout(mdp, "random", 10, 8, rng=1)
    v = dmirl.true_scores(traj, Phi @ np.array([1.0, -1.0, 0.5]), 0.9)
    return mdp, traj, v


# -- one validator ----------------------------------------------------------------------


@pytest.mark.parametrize("est", SCORED, ids=_ids(SCORED))
@pytest.mark.parametrize("X, y, kind, start", [
    (np.arange(5.0), np.arange(5.0), ValueError, "M: expected a 2-D array (r trajectories"),
    (np.ones((3, 2)) * 1j, np.ones(3), ValueError, "M: Complex data not supported"),
    (np.array([["1", "2"], ["3", "4"]]), np.ones(2), TypeError, "M: expected numeric values"),
    (np.ones((3, 2)), np.array(["1", "2", "3"]), TypeError, "scores: expected numeric"),
    (np.ones((4, 2)), np.ones(3), ValueError, "scores: got 3 scores for 4 trajectories"),
    (np.ones((3, 2)), np.array([1.0, np.nan, 2.0]), ValueError,
     "scores: 1 value is not finite (NaN or inf) (at 1)"),
    (np.array([[1.0, np.inf], [0, 1], [1, 1]]), np.ones(3), ValueError,
     "M: 1 value is not finite (NaN or inf) (at (0, 1))"),
])
def test_every_score_estimator_gives_the_same_one_line_message(est, X, y, kind, start):
    with pytest.raises(kind) as info:
        clone(est).fit(X, y)
    msg = str(info.value)
    assert msg.startswith(start) and "\n" not in msg


@pytest.mark.parametrize("est", SCORED, ids=_ids(SCORED))
def test_scores_are_required_and_named_with_the_estimator(est):
    with pytest.raises(ValueError, match=f"^scores: {type(est).__name__} requires y"):
        clone(est).fit(np.ones((3, 2)), None)


def test_functions_on_M_and_scores_use_the_same_rule():
    with pytest.raises(ValueError, match=r"^scores: got 2 scores for 3 trajectories"):
        pairwise_comparisons(np.ones((3, 2)), [1.0, 2.0])
    with pytest.raises(TypeError, match="^M: expected numeric values"):
        pairwise_comparisons(np.array([["a", "b"]]), [1.0])
    with pytest.raises(ValueError, match="^scores: required"):
        pairwise_comparisons(np.ones((3, 2)), None)


@pytest.mark.parametrize("est", SCORED, ids=_ids(SCORED))
def test_predict_checks_the_fitted_features(est):
    _, M, v = _data()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fitted = clone(est).fit(M, v)
    with pytest.raises(ValueError, match="^M: X has 3 features, but .* is expecting 4"):
        fitted.predict(M[:, :3])


# -- one reward --------------------------------------------------------------------------


REWARDED = [DMIRL, DMIRLCV, BayesianDMIRL, BradleyTerry, OrdinalRegression, MaxEntIRL,
            ScoreFilteredMaxEnt, RaterDMIRL, RatingRL, RankingLoss]


@pytest.mark.parametrize("cls", REWARDED, ids=lambda c: c.__name__)
def test_every_estimator_with_a_reward_inherits_the_one_reward(cls):
    assert issubclass(cls, RewardMixin) and cls.reward is RewardMixin.reward


@pytest.mark.parametrize("est", SCORED, ids=_ids(SCORED))
def test_reward_is_phi_times_coef_on_dense_float32_and_sparse_features(est):
    import scipy.sparse as sp

    Phi, M, v = _data()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fitted = clone(est).fit(M, v)
    by_hand = Phi @ fitted.coef_
    np.testing.assert_allclose(fitted.reward(Phi), by_hand, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fitted.reward(sp.csr_matrix(Phi)), by_hand, rtol=1e-12,
                               atol=1e-12)
    P32 = Phi.astype(np.float32)
    np.testing.assert_allclose(fitted.reward(P32), P32.astype(float) @ fitted.coef_,
                               rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match=f"features: has 3 columns, but {type(est).__name__} "
                                         "was fitted with 4 features"):
        fitted.reward(Phi[:, :3])


def test_maxent_reward_is_the_same_reward():
    mdp, traj, _ = _mdp_and_trajectories()
    est = MaxEntIRL(mdp, alpha=0.1).fit(traj)
    np.testing.assert_allclose(est.reward(mdp.features), mdp.features @ est.coef_)
    with pytest.raises(ValueError, match="features: has 2 columns, but MaxEntIRL was"):
        est.reward(mdp.features[:, :2])


# -- declared parameters -------------------------------------------------------------------


ALL = SCORED + [MaxEntIRL(), ScoreFilteredMaxEnt()]


@pytest.mark.parametrize("est", ALL, ids=_ids(ALL))
def test_every_parameter_has_a_declared_constraint(est):
    assert set(est._parameter_constraints) == set(est.get_params(deep=False))


@pytest.mark.parametrize("est, name, bad, words", [
    (DMIRL(), "method", "l1", "method: must be one of ('l2', 'linf', 'lasso', 'ridge', "
                              "'enet'), got 'l1'"),
    (DMIRL(), "alpha", -1, "alpha: must be a finite number >= 0, got -1"),
    (DMIRL(), "alpha", np.inf, "alpha: must be a finite number >= 0, got inf"),
    (DMIRL(), "alpha", True, "alpha: must be a finite number >= 0, got True"),
    (DMIRL(), "tol", 0, "tol: must be a finite number > 0, got 0"),
    (DMIRL(), "max_iter", 2.0, "max_iter: must be an integer >= 1, got 2.0"),
    (DMIRL(), "warn_rank", "yes", "warn_rank: must be True or False, got 'yes'"),
    (DMIRL(), "feature_scale", "std", "feature_scale: must be one of ('auto', 'max', "
                                      "'none') or an array or a fitted FeatureScaler or None"),
    (DMIRL(), "column_scaling", "std", "column_scaling: must be one of ('auto', 'max', "
                                       "'none'), got 'std'"),
    (DMIRLCV(), "method", "l2", "method: must be one of ('lasso', 'ridge', 'enet'), got 'l2'"),
    (DMIRLCV(), "cv", 1, "cv: must be an integer >= 2 or None, got 1"),
    (DMIRLCV(), "alphas", 0, "alphas: must be an integer >= 1 or an array, got 0"),
    (DMIRLCV(), "alpha_ratio", 1.0, "alpha_ratio: must be a number in (0, 1), got 1.0"),
    (BayesianDMIRL(), "prior_var", 0.0, "prior_var: must be a finite number > 0 or "
                                        "'evidence', got 0.0"),
    (BayesianDMIRL(), "noise", "gauss", "noise: must be one of ('homoscedastic', "
                                        "'multiplicative'), got 'gauss'"),
    (BradleyTerry(), "alpha", 0, "alpha: must be a finite number > 0, got 0"),
    (BradleyTerry(), "C", -1.0, "C: must be a finite number > 0, got -1.0"),
    (OrdinalRegression(), "n_classes", 1, "n_classes: must be None or an integer >= 2, got 1"),
])
def test_a_bad_parameter_is_refused_by_fit_with_its_name(est, name, bad, words):
    _, M, v = _data()
    est = clone(est).set_params(**{name: bad})  # neither set_params nor clone checks
    clone(est)
    with pytest.raises(InvalidParameterError) as info:
        est.fit(M, v)
    assert str(info.value).startswith(words)
    assert isinstance(info.value, ValueError) and isinstance(info.value, TypeError)


def test_maxent_parameters_are_declared_too():
    mdp, traj, v = _mdp_and_trajectories()
    with pytest.raises(TypeError, match=r"^mdp: must be a dmirl.TabularMDP \(the learner's "
                                        r"MDP\), got 'grid'"):
        MaxEntIRL("grid").fit(traj)
    with pytest.raises(ValueError, match=r"^top_fraction: must be a number in \(0, 1\], got 0"):
        ScoreFilteredMaxEnt(mdp, top_fraction=0).fit(traj, v)
    with pytest.raises(ValueError, match="^use_actions: must be one of"):
        MaxEntIRL(mdp, use_actions=1).fit(traj)


# -- the scikit-learn contract -----------------------------------------------------------


@pytest.mark.parametrize("est", SCORED, ids=_ids(SCORED))
def test_clone_get_params_and_grid_search_work(est):
    _, M, v = _data()
    params = est.get_params()
    assert clone(est).get_params() == params
    name = "alpha" if "alpha" in params else "prior_var"
    grid = {"alpha": [1e-3, 1e-2]} if "alpha" in params else {"prior_var": [0.1, 10.0]}
    if isinstance(est, (RatingRL, RankingLoss)):
        name, grid = "n_classes", {"n_classes": [2, 3]}
    if isinstance(est, DMIRLCV):
        name, grid = "alpha_ratio", {"alpha_ratio": [1e-4, 1e-2]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gs = GridSearchCV(est, grid, cv=KFold(3)).fit(M, v)
        ref = clone(est).set_params(**gs.best_params_).fit(M, v)
    assert gs.best_params_[name] in grid[name]
    np.testing.assert_array_equal(gs.best_estimator_.coef_, ref.coef_)


@pytest.mark.parametrize("est", [BayesianDMIRL(), BradleyTerry(), OrdinalRegression(n_classes=3),
                                 RaterDMIRL(max_iter=30), RatingRL(n_classes=3),
                                 RankingLoss(n_classes=3)],
                         ids=["BayesianDMIRL", "BradleyTerry", "OrdinalRegression", "RaterDMIRL",
                              "RatingRL", "RankingLoss"])
def test_passes_scikit_learn_estimator_checks(est):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_estimator(est)


# -- renamed parameters ----------------------------------------------------------------


def _maxent(**kw):
    mdp, traj, _ = _mdp_and_trajectories()
    return MaxEntIRL(mdp, **kw).fit(traj).coef_


def _scored(cls, **kw):
    _, M, v = _data()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", dmirl.RankDeficiencyWarning)
        return cls(**kw).fit(M, v).coef_


@pytest.mark.parametrize("fit, old, new", [
    (lambda **kw: _scored(DMIRL, method="lasso", **kw), {"column_scaling": "none"},
     {"feature_scale": "none"}),
    (lambda **kw: _scored(DMIRL, method="lasso", **kw), {"column_scaling": "auto"}, {}),
    (lambda **kw: _scored(DMIRLCV, method="lasso", alphas=3, **kw),
     {"column_scaling": "max"}, {"feature_scale": "max"}),
    (lambda **kw: _maxent(**kw), {"l2": 0.3}, {"alpha": 0.3}),
    (lambda **kw: _maxent(**kw), {"feature_scaling": "std"}, {"feature_scale": "std"}),
    (lambda **kw: _scored(BradleyTerry, **kw), {"C": 0.5}, {"alpha": 2.0}),
])
def test_a_former_parameter_name_warns_and_gives_identical_results(fit, old, new):
    (name,) = old
    with pytest.warns(FutureWarning, match=f"^{name}: renamed "):
        by_old = fit(**old)
    with warnings.catch_warnings():
        warnings.simplefilter("error", FutureWarning)
        by_new = fit(**new)
    np.testing.assert_array_equal(by_old, by_new)


@pytest.mark.parametrize("est, both", [
    (DMIRL(), {"column_scaling": "max", "feature_scale": "none"}),
    (MaxEntIRL(), {"l2": 0.1, "alpha": 0.2}),
    (BradleyTerry(), {"C": 0.5, "alpha": 3.0}),
])
def test_old_and_new_name_together_are_refused(est, both):
    mdp, traj, v = _mdp_and_trajectories()
    _, M, s = _data()
    est = clone(est).set_params(**both)
    if isinstance(est, MaxEntIRL):
        est.set_params(mdp=mdp)
    with pytest.raises(ValueError, match="not both"), pytest.warns(FutureWarning):
        est.fit(traj) if isinstance(est, MaxEntIRL) else est.fit(M, s)


def test_former_names_stay_parameters_defaulting_to_deprecated():
    assert DMIRL().get_params()["column_scaling"] == "deprecated"
    assert DMIRLCV().get_params()["column_scaling"] == "deprecated"
    assert MaxEntIRL().get_params()["l2"] == MaxEntIRL().get_params()["feature_scaling"] \
        == "deprecated"
    assert BradleyTerry().get_params()["C"] == "deprecated"
    est = clone(BradleyTerry(C=0.5))
    assert est.get_params()["C"] == 0.5
    with warnings.catch_warnings():
        warnings.simplefilter("error", FutureWarning)
        _scored(DMIRL)  # the defaults never warn
        _scored(BradleyTerry)
        _maxent()
