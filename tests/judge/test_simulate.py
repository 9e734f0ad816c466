"""``dmirl judge simulate`` completes a study through a real server, and the export fits.

A terrain study and a FrozenLake episode study, each served by ``dmirl judge serve``;
synthetic judges join, consent, answer the practice and score over HTTP; then
``dmirl judge export`` writes files that ``dmirl learn`` and ``DMIRL().fit(psi, v)``
take unchanged, and the two fits agree.
"""

from __future__ import annotations

import csv
import re
import warnings

import numpy as np
import pytest

from dmirl import DMIRL
from dmirl.cli import main
from dmirl.judge.storage import Storage

from .conftest import Server

pytestmark = pytest.mark.slow


def _study_gamma(db) -> float:
    from dmirl.judge.study import Study

    st = Storage(db)
    try:
        return Study(st).gamma
    finally:
        st.close()


def _scores(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _simulate_export_learn(tmp_path, capsys, db, server, k, judges, gamma):
    # k=2 with "can't judge" at 10 %: an item passed by judges - 1 of them can never
    # get its two scores (with 4 judges CI met it: three passes on one item), so the
    # studies have 6 judges; the judges run one after another, and the last ones only
    # see what is left, so the extra judges cost little
    assert main(["judge", "simulate", "--db", str(db), "--url", server.base, "--judges",
                 str(judges), "--noise", "0.2", "--bias", "0.05", "--seed", "1",
                 "--cant-judge-rate", "0.1"]) == 0
    out = capsys.readouterr().out
    assert "study complete" in out, out
    assert len(re.findall(r"^judge \d+ \(synthetic-\d+", out, re.M)) == judges
    scores, trajs = tmp_path / "scores.csv", tmp_path / "trajs.csv"
    phi, psi = tmp_path / "phi.npy", tmp_path / "psi.npy"
    assert main(["judge", "export", "--db", str(db), "--out", str(scores), "--trajectories",
                 str(trajs), "--features", str(phi), "--psi", str(psi)]) == 0
    rows = _scores(scores)
    st = Storage(db)
    n_ordinary = sum(g is None for g in st.trajectories()[2])
    st.close()
    assert sum(r["gold_reference"] == "" for r in rows) == k * n_ordinary
    assert {r["origin"] for r in rows} == {"random"}
    v = np.array([float(r["score"]) for r in rows])
    P = np.load(psi)
    assert P.shape[0] == v.size
    with warnings.catch_warnings():  # a few random toy-text episodes: rank-deficient M
        warnings.simplefilter("ignore")
        est = DMIRL().fit(P, v)  # psi and the scores, unchanged
    out_dir = tmp_path / "learned"
    assert main(["learn", "--trajectories", str(trajs), "--scores", str(scores), "--features",
                 str(phi), "--gamma", gamma,
                 "--out", str(out_dir)]) == 0
    return est, out_dir, capsys.readouterr().out


def test_simulate_completes_a_frozenlake_study_and_the_export_fits(tmp_path, capsys,
                                                                  tmp_log):
    pytest.importorskip("gymnasium")
    pytest.importorskip("pygame")
    db = tmp_path / "FrozenLake.sqlite"
    assert main(["judge", "init", "--env", "FrozenLake-v1", "--env-kwargs",
                 '{"is_slippery": false}', "--episodes", "10", "--gold", "1", "-k", "2",
                 "--practice", "1", "--judges", "0", "--min-view", "0", "--seed", "2",
                 "--db", str(db)]) == 0
    capsys.readouterr()
    server = Server(db, log=tmp_log).start()
    try:
        est, out_dir, _ = _simulate_export_learn(tmp_path, capsys, db, server, k=2, judges=6,
                                                    gamma="0.99")
    finally:
        server.stop()
    # dmirl learn's weights (from the trajectories and Phi) are the fit on the exported psi
    w = np.loadtxt(out_dir / "weights.csv", delimiter=",", skiprows=1, usecols=1)
    np.testing.assert_allclose(w, est.coef_, atol=1e-8)


def test_simulate_completes_a_terrain_study_and_the_export_fits(tmp_path, capsys, tmp_log):
    db = tmp_path / "terrain.sqlite"
    assert main(["judge", "init", "--terrain", "yell-road", "--trajectories", "8", "-k", "2",
                 "--length", "15", "--judges", "0", "--min-view", "0", "--practice", "1",
                 "--db", str(db)]) == 0
    capsys.readouterr()
    server = Server(db, log=tmp_log).start()
    try:
        est, out_dir, _ = _simulate_export_learn(tmp_path, capsys, db, server, k=2, judges=6,
                                                    gamma=str(_study_gamma(db)))
    finally:
        server.stop()
    assert np.all(np.isfinite(est.coef_)) and est.coef_.shape == (5,)
    w = np.loadtxt(out_dir / "weights.csv", delimiter=",", skiprows=1, usecols=1)
    np.testing.assert_allclose(w, est.coef_, atol=1e-8)


def test_simulate_completes_a_cartpole_study_and_psi_fits(tmp_path, capsys, tmp_log):
    pytest.importorskip("gymnasium")
    pytest.importorskip("pygame")
    db = tmp_path / "cartpole.sqlite"
    assert main(["judge", "init", "--env", "CartPole-v1", "--episodes", "8", "--max-steps",
                 "40", "--features", "dmirl.integrations.episodes:raw_features", "-k", "1",
                 "--judges", "0", "--min-view", "0", "--db", str(db)]) == 0
    capsys.readouterr()
    server = Server(db, log=tmp_log).start()
    try:
        assert main(["judge", "simulate", "--db", str(db), "--url", server.base, "--judges",
                     "2", "--noise", "0", "--seed", "0"]) == 0
    finally:
        server.stop()
    assert "study complete" in capsys.readouterr().out
    scores, psi = tmp_path / "scores.csv", tmp_path / "psi.npy"
    assert main(["judge", "export", "--db", str(db), "--out", str(scores), "--psi",
                 str(psi)]) == 0
    rows = _scores(scores)
    v, P = np.array([float(r["score"]) for r in rows]), np.load(psi)
    assert P.shape == (8, 4) and v.shape == (8,)
    # psi is the episodes' own discounted sum of observations, recomputed here
    import gymnasium as gym

    from dmirl.integrations.episodes import raw_features
    from dmirl.integrations.gym import collect

    eps = collect(gym.make("CartPole-v1"), "random", 8, raw_features, 0.99, rng=0,
                  max_steps=40)
    by_id = {f"e{i:04d}": eps.psi[i] for i in range(8)}
    np.testing.assert_allclose(P, np.stack([by_id[r["trajectory_id"]] for r in rows]))
    assert np.all(np.isfinite(DMIRL().fit(P, v).coef_))


def test_a_synthetic_judge_waits_only_while_something_can_change(tmp_path):
    """An empty pool ends a synthetic judge at once when no claim is held and no loop
    round is owed; a claim held by anyone, or a round owed, keeps it asking."""
    import time

    from dmirl.judge.loop import SPEC_KEY
    from dmirl.judge.simulate import _settled

    from .conftest import make_study

    st = make_study(tmp_path / "s.sqlite", n=3, k=1, length=5)
    assert _settled(st)
    jid, _ = st.add_judge("other")
    claim = st.try_claim(jid, 0, time.time(), 60.0)
    assert claim is not None and not _settled(st)  # its answer or release may free a task
    assert st.submit_score(jid, 0, 5.0, "c1", time.time()) is not None
    assert _settled(st)
    st.set_state(SPEC_KEY, "every=1,add=1,source=learned,epsilon=0.1")
    assert not _settled(st)  # one score, no round done: the loop is about to add items
    st.close()
