"""Every worker process serves the latest fit: two apps on one database stand for two
``serve --workers`` processes; one fits, the other's results page and model-based
assignment use that fit (:mod:`dmirl.judge.fitted`, :class:`dmirl.judge.results.Refitter`)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from dmirl.estimators import DMIRL, BayesianDMIRL
from dmirl.judge.app import create_app
from dmirl.judge.fitted import model_from_text, model_to_text

from .conftest import make_study


@pytest.mark.parametrize("cls", [DMIRL, BayesianDMIRL])
def test_a_stored_estimator_predicts_like_the_fitted_one(cls):
    rng = np.random.default_rng(0)
    M, v = rng.random((30, 4)), rng.random(30)
    est = cls().fit(M, v)
    back = model_from_text(model_to_text(est))
    assert type(back) is cls and back is not est
    X = rng.random((7, 4))
    np.testing.assert_array_equal(back.predict(X), est.predict(X))
    np.testing.assert_array_equal(back.coef_, est.coef_)
    assert back.get_params() == est.get_params()


def test_a_stored_model_names_only_dmirl_estimators():
    text = model_to_text(DMIRL().fit(np.eye(3), np.ones(3)))
    with pytest.raises(ValueError, match="not a dmirl estimator"):
        model_from_text(text.replace('"DMIRL"', '"os.system"'))
    assert model_to_text(None) is None and model_from_text("") is None


class Recorder:
    """An assignment strategy that keeps the model it is handed (random order)."""

    def __init__(self):
        self.models = []

    def select(self, pool, scored, model, b, rng):
        self.models.append(model)
        return np.random.default_rng(0).permutation(len(pool))[:b]


def _score(st, jid, tids, base):
    for i, t in enumerate(tids):
        c = st.try_claim(jid, t, time.time(), 600)
        st.submit_score(jid, c.trajectory_id, float((t * 7) % 11) * 0.5, f"{base}{i}",
                        time.time())


def test_the_process_that_did_not_fit_serves_the_latest_fit(db_url):
    st = make_study(db_url, n=12, k=1)
    jid, _ = st.add_judge("ada")
    other, _ = st.add_judge("bob")
    _score(st, jid, range(6), "a")
    fitter = create_app(db_url, refit=False).state.refitter  # process 1
    strategy = Recorder()
    app = create_app(db_url, refit=False, strategy=strategy)  # process 2, never fits
    server = app.state.refitter
    try:
        assert fitter.refit_now()
        first = fitter.latest_model
        assert first is not None
        assert server.summary()["fit_no"] == fitter.summary()["fit_no"] == 1
        np.testing.assert_array_equal(server.model().coef_, first.coef_)
        # model-based assignment in process 2 gets the fit made by process 1
        claim = app.state.assigner.next_claim(other, time.time()).claim
        assert claim is not None
        np.testing.assert_array_equal(strategy.models[-1].coef_, first.coef_)
        # a newer fit replaces it everywhere
        _score(st, jid, [t for t in range(6, 12) if t != claim.trajectory_id][:4], "b")
        assert fitter.refit_now()
        second = fitter.latest_model
        assert not np.array_equal(second.coef_, first.coef_)
        assert server.summary()["fit_no"] == 2
        np.testing.assert_array_equal(server.model().coef_, second.coef_)
        assert server.png() == fitter.png()
    finally:
        st.close()


def test_the_default_refit_model_round_trips_through_the_database_text():
    # the refit's default is DMIRLCV (ridge, alpha by leave-one-out) with a feature
    # scale measured on Phi: an array parameter; what is shared is its chosen refit
    from dmirl.estimators import recommended_estimator
    from dmirl.judge.fitted import model_from_text, model_to_text

    rng = np.random.default_rng(0)
    Phi = rng.random((30, 50))
    M, v = rng.random((12, 50)), rng.random(12)
    est = recommended_estimator(Phi, 12).fit(M, v)
    assert type(est).__name__ == "DMIRLCV"
    back = model_from_text(model_to_text(est))
    assert type(back).__name__ == "DMIRL"
    np.testing.assert_array_equal(back.coef_, est.coef_)
    np.testing.assert_allclose(back.predict(M), est.predict(M), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(back.feature_scale, est.best_estimator_.feature_scale)
