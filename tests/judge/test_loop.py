"""The live loop (``dmirl judge serve --loop``): the option's parser, a round in process,
and a real server whose pool grows by K after M scores."""

from __future__ import annotations

import csv
import warnings

import numpy as np
import pytest

from dmirl import DMIRL
from dmirl.judge.assignment import Assigner
from dmirl.judge.loop import (
    ROUNDS_KEY,
    SPEC_KEY,
    LiveLoop,
    LoopSpec,
    check_loop_study,
    parse_loop,
    round_due,
)
from dmirl.judge.snapshot import Snapshot
from dmirl.judge.storage import Storage
from dmirl.judge.study import Study

from .conftest import Server, make_study


def test_parse_loop_reads_every_part():
    assert parse_loop("every=5,add=3") == LoopSpec(5, 3, "learned", 0.1)
    assert parse_loop(" every=10 , add=2, source=both,epsilon=0.3") == \
        LoopSpec(10, 2, "both", 0.3)
    spec = parse_loop("every=4,add=1,source=proposed")
    assert parse_loop(spec.to_text()) == spec


@pytest.mark.parametrize("text, part", [
    ("", "expected every=M"),
    ("every=5", "add missing"),
    ("add=2", "every missing"),
    ("every=0,add=2", "every=0"),
    ("every=5,add=two", "add=two"),
    ("every=2.5,add=2", "every=2.5"),
    ("every=5,add=2,source=oracle", "source=oracle"),
    ("every=5,add=2,epsilon=1.5", "epsilon=1.5"),
    ("every=5,add=2,epsilon=x", "epsilon=x"),
    ("every=5,add=2,speed=3", "unknown part 'speed=3'"),
    ("every=5,add", "'add' is not key=value"),
    ("every=5,every=6,add=1", "every is given twice"),
])
def test_parse_loop_names_the_bad_part(text, part):
    with pytest.raises(ValueError, match="--loop") as err:
        parse_loop(text)
    assert part in str(err.value)


def test_the_loop_refuses_box_episode_studies():
    with pytest.raises(ValueError, match="CartPole-v1 has Box observations"):
        check_loop_study({"kind": "episodes", "observations": "box", "env_id": "CartPole-v1"})
    check_loop_study({"kind": "terrain"})
    check_loop_study({"kind": "episodes", "observations": "discrete"})


def test_round_due_reads_the_served_spec_and_the_rounds_done(tmp_path):
    st = make_study(tmp_path / "s.sqlite", n=4, k=1, length=5)
    assert not round_due(st, 100)  # no spec recorded: the server runs no loop
    st.set_state(SPEC_KEY, parse_loop("every=5,add=2").to_text())
    assert not round_due(st, 4)
    assert round_due(st, 5)
    st.set_state(ROUNDS_KEY, "1")
    assert not round_due(st, 9) and round_due(st, 10)
    st.set_state(SPEC_KEY, "")  # served again without --loop
    assert not round_due(st, 10)
    st.close()


def _snap(ids, values):
    n = len(ids)
    return Snapshot(np.zeros(n, dtype=np.int64), np.asarray(ids, dtype=np.int64),
                    np.asarray(values, dtype=np.float64), np.full(n, np.nan), n)


@pytest.mark.parametrize("source, origins", [("learned", {"learned": 3}),
                                             ("proposed", {"proposed": 3}),
                                             ("both", {"learned": 2, "proposed": 1})])
def test_a_round_adds_k_items_with_origin_and_fit_id(sqlite_url, source, origins):
    st = make_study(sqlite_url, n=8, k=2, length=10)
    study = Study(st)
    assigner = Assigner(st, study.psi, 600.0, study.quota())
    assert assigner.quota == 16  # 8 items x k = 2, no judges yet
    live = LiveLoop(st, study, f"every=5,add=3,source={source}", assigner, seed=1)
    ids = [0, 1, 2, 3]
    model = DMIRL().fit(study.psi[ids], [1.0, 4.0, 2.0, 8.0])
    assert live.after_fit(_snap(ids, [1, 4, 2, 8]), 1, model) == 0  # 4 < M scores
    ids5 = ids + [4]
    assert live.after_fit(_snap(ids5, [1, 4, 2, 8, 5]), 2, model) == 3
    assert st.state(ROUNDS_KEY) == "1"
    assert len(study.sequences) == 11 and study.psi.shape[0] == 11  # reloaded
    assert assigner.psi.shape[0] == 11 and assigner.quota == 22  # the strategy sees them
    got = {}
    for tid, (origin, fit_id) in _origins(st).items():
        if tid >= 8:
            got[origin] = got.get(origin, 0) + 1
            assert fit_id == 2
            assert len(study.sequences[tid]) == 10
        else:
            assert origin == "random" and fit_id is None
    assert got == origins
    # k slots each, as every ordinary item
    assert len(st.claimable(99, 0.0)[0]) == 11
    # the same scores again: the round is done
    assert live.after_fit(_snap(ids5, [1, 4, 2, 8, 5]), 3, model) == 0
    # 11 scores: past two more multiples of M at once -> K per multiple
    ids11 = list(range(11))
    assert live.after_fit(_snap(ids11, np.arange(11.0)), 4, model) == 3
    assert st.state(ROUNDS_KEY) == "2"


def test_the_learned_walks_follow_the_learned_reward(sqlite_url):
    st = make_study(sqlite_url, n=8, k=1, length=10)
    study = Study(st)
    live = LiveLoop(st, study, "every=1,add=20,epsilon=0", seed=0)
    ids = list(range(8))
    model = DMIRL().fit(study.psi[ids], study.psi[ids] @ np.array([10.0, 1.0, -5.0, -10.0]))
    live.after_fit(_snap(ids[:1], [1.0]), 1, model)
    R = model.reward(study.mdp.features)
    new = np.mean([R[s].mean() for s in study.sequences[8:]])
    # greedy walks gather much more of the learned reward than random ones (about the
    # state average), at least half way from the average to the best state
    assert new > R.mean() + 0.5 * (R.max() - R.mean())


def _origins(st):
    from dmirl.judge.episode_store import EpisodeRecords

    return EpisodeRecords(st).origins()


@pytest.mark.slow
def test_a_served_loop_grows_the_pool_by_k_after_m_scores(tmp_path, tmp_log):
    """A real server with --loop every=5,add=3: one synthetic judge scores the 6 items;
    after the 5th score the pool grows by 3 items from the learned reward, which the
    judge then scores too, and the export names their origin and fit."""
    from dmirl.cli import main
    from dmirl.judge.simulate import simulate_judges

    db = tmp_path / "study.sqlite"
    # the judge's share is the 6 items and the 3 the loop adds after 5 scores
    make_study(str(db), n=6, k=1, length=10, tasks_per_judge=9).close()
    server = Server(db, log=tmp_log, args=["--loop", "every=5,add=3,source=both",
                                           "--seed", "3"]).start()
    try:
        st = Storage(str(db))
        rep = simulate_judges(st, server.base, n_judges=1, eta=0.1, rng=0, log=lambda _: None,
                              max_waits=900)  # 3 min: a refit and its round under load
    finally:
        server.stop()
    assert rep["errors"] == [], rep
    ext, seqs, _ = st.trajectories()
    assert len(seqs) == 9, (rep, tmp_log.read_text()[-3000:])  # 6 + K; 9 < 2 M: one round
    assert rep["n_scores"] == 9 and rep["complete"]
    origins = _origins(st)
    added = {t: origins[t] for t in range(6, 9)}
    assert sorted(o for o, _ in added.values()) == ["learned", "learned", "proposed"]
    assert all(f is not None and f >= 1 for _, f in added.values())
    out = tmp_path / "scores.csv"
    assert main(["judge", "export", "--db", str(db), "--out", str(out)]) == 0
    rows = list(csv.DictReader(open(out)))
    by_id = {r["trajectory_id"]: r for r in rows}
    for t, (o, f) in added.items():
        assert by_id[ext[t]]["origin"] == o and by_id[ext[t]]["fit_id"] == str(f)
    assert by_id[ext[0]]["origin"] == "random" and by_id[ext[0]]["fit_id"] == ""
    st.close()


def test_serve_refuses_a_bad_loop_and_an_episode_study(sqlite_url, tmp_path, capsys):
    from dmirl.cli import main

    make_study(sqlite_url).close()
    assert main(["judge", "serve", "--db", sqlite_url, "--loop", "every=5,add=0"]) != 0
    assert "--loop: add=0" in capsys.readouterr().err
    db = str(tmp_path / "episodes.sqlite")
    make_study(db, extra={"kind": "episodes", "observations": "box",
                          "env_id": "CartPole-v1"}).close()
    assert main(["judge", "serve", "--db", db, "--loop", "every=5,add=2"]) != 0
    assert "CartPole-v1 has Box observations" in capsys.readouterr().err


def _frozenlake(tmp_path, capsys, n=6, k=1, extra=()):
    pytest.importorskip("gymnasium")
    pytest.importorskip("pygame")
    from dmirl.cli import main

    db = tmp_path / "lake.sqlite"
    assert main(["judge", "init", "--env", "FrozenLake-v1", "--env-kwargs",
                 '{"is_slippery": false}', "--episodes", str(n), "-k", str(k),
                 "--judges", "0", "--min-view", "0", "--seed", "2", "--max-steps", "30",
                 "--db", str(db), *extra]) == 0
    capsys.readouterr()
    return db


def test_a_round_adds_recorded_episodes_to_a_frozenlake_study(tmp_path, capsys):
    from dmirl.judge.episode_store import EpisodeRecords

    db = _frozenlake(tmp_path, capsys)
    st = Storage(str(db))
    study = Study(st)
    live = LiveLoop(st, study, "every=2,add=3,source=both", seed=0)
    ids = [0, 1, 2]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # 3 scores for 16 features: rank-deficient, fine here
        model = DMIRL().fit(study.psi[ids], [0.0, 1.0, 0.5])
    assert live.after_fit(_snap(ids, [0.0, 1.0, 0.5]), 4, model) == 3
    assert len(study.sequences) == 9
    origins = _origins(st)
    assert sorted(origins[t][0] for t in range(6, 9)) == ["learned", "learned", "proposed"]
    assert {origins[t][1] for t in range(6, 9)} == {4}
    eps = EpisodeRecords(st)
    returns = eps.returns()
    for t in range(6, 9):
        assert returns[t] is not None  # the environment's return, for simulated judges
        assert eps.frames_of_trajectory(t)  # what the player plays
        assert study.sequences[t][0] == 0  # FrozenLake starts in state 0
    st.close()


@pytest.mark.slow
def test_a_served_loop_grows_a_frozenlake_study(tmp_path, capsys, tmp_log):
    """The same on FrozenLake: the loop's items are recorded episodes that the synthetic
    judge (who scores by the environment's return) scores through the server."""
    from dmirl.judge.simulate import simulate_judges

    db = _frozenlake(tmp_path, capsys, extra=("--tasks-per-judge", "9"))
    server = Server(db, log=tmp_log, args=["--loop", "every=5,add=3"]).start()
    try:
        st = Storage(str(db))
        rep = simulate_judges(st, server.base, n_judges=1, eta=0.1, rng=0, log=lambda _: None,
                              max_waits=900)  # 3 min: a refit and its round under load
    finally:
        server.stop()
    assert rep["errors"] == [], rep
    assert len(st.trajectories()[1]) == 9, (rep, tmp_log.read_text()[-3000:])
    assert rep["n_scores"] == 9 and rep["complete"]
    origins = _origins(st)
    assert [origins[t][0] for t in range(6, 9)] == ["learned"] * 3
    st.close()


@pytest.mark.slow
def test_with_two_workers_each_round_happens_once(db_url, tmp_log):
    """--workers 2: the scores are counted in the database and the round runs under the
    refit lease, so 10 scores with every=4 make two rounds of 2 items, not more."""
    from dmirl.judge.simulate import simulate_judges

    make_study(db_url, n=6, k=1, length=10, tasks_per_judge=10).close()
    server = Server(db_url, log=tmp_log, args=["--workers", "2", "--loop",
                                               "every=4,add=2"]).start()
    try:
        st = Storage(db_url)
        rep = simulate_judges(st, server.base, n_judges=1, eta=0.1, rng=0, log=lambda _: None,
                              max_waits=900)  # 3 min: a refit and its round under load
    finally:
        server.stop()
    assert rep["errors"] == [], rep
    origins = _origins(st)
    assert len(origins) == 10, (rep, tmp_log.read_text()[-3000:])
    assert rep["n_scores"] == 10 and rep["complete"]
    fits = [origins[t][1] for t in range(6, 10)]
    assert fits[0] == fits[1] < fits[2] == fits[3]  # two rounds, each from its own fit
    st.close()


def test_a_failed_proposal_falls_back_to_learned_walks(sqlite_url, monkeypatch):
    import dmirl.active

    def fail(*a, **kw):
        raise RuntimeError("target_policy: the occupancy LP failed")

    monkeypatch.setattr(dmirl.active, "propose_policies", fail)
    st = make_study(sqlite_url, n=8, k=1, length=10)
    study = Study(st)
    live = LiveLoop(st, study, "every=2,add=2,source=proposed")
    ids = [0, 1, 2, 3, 4]
    model = DMIRL().fit(study.psi[ids], [1.0, 3.0, 2.0, 5.0, 4.0])
    assert live.after_fit(_snap(ids[:2], [1.0, 3.0]), 1, model) == 2
    assert [_origins(st)[t][0] for t in (8, 9)] == ["learned", "learned"]
