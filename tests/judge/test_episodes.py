"""Episode studies: ``dmirl judge init --env``, ``import-episodes``, the frames, the export."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("pygame")

from dmirl.cli import main  # noqa: E402
from dmirl.judge.episode_store import EpisodeRecords  # noqa: E402
from dmirl.judge.frames import frame_sizes, pack_frames, unpack_frames  # noqa: E402
from dmirl.judge.storage import Storage  # noqa: E402
from dmirl.judge.study import Study  # noqa: E402


def _record(env_id, n, seed, feature_fn=None, gamma=0.99, **kw):
    import gymnasium as gym

    from dmirl.integrations.gym import record

    env = gym.make(env_id, render_mode="rgb_array", **kw)
    try:
        return record(env, "random", n, feature_fn, gamma, rng=seed)
    finally:
        env.close()


def test_frames_pack_and_unpack_exactly():
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, size=(3, 5, 7, 3), dtype=np.uint8)
    blob = pack_frames(frames)
    assert len(frame_sizes(blob)) == 3
    np.testing.assert_array_equal(unpack_frames(blob), frames)  # lossless
    with pytest.raises(ValueError, match="truncated"):
        frame_sizes(blob[:-1])
    with pytest.raises(ValueError, match="frame 0"):
        pack_frames([np.zeros((4, 4), np.uint8)])


def test_init_env_frozenlake_stores_episodes_frames_and_one_hot_psi(tmp_path, capsys):
    db = tmp_path / "fl.sqlite"
    assert main(["judge", "init", "--env", "FrozenLake-v1", "--episodes", "5", "--gold", "1",
                 "--judges", "2", "--seed", "3", "--db", str(db)]) == 0
    assert "episode study of FrozenLake-v1" in capsys.readouterr().out
    st = Storage(db)
    try:
        s = Study(st)
        assert s.kind == "episodes" and s.grid_shape == (4, 4)
        np.testing.assert_array_equal(s.Phi, np.eye(16))
        # the same seed gives the same episodes: psi, states and frames as recorded here
        eps, frames = _record("FrozenLake-v1", 6, 3)
        np.testing.assert_allclose(s.psi, eps.psi)
        for i in range(6):
            a, b = eps.offsets[i], eps.offsets[i + 1]
            assert s.sequences[i] == [int(x) for x in eps.observations[a:b]]
            e = EpisodeRecords(st).of_trajectory(i)
            assert e.n_frames == b - a
            np.testing.assert_array_equal(unpack_frames(e.frames), frames[i])
            assert e.env_return == pytest.approx(eps.returns[i])
        assert sum(g is not None for g in s.gold_scores) == 1
        assert set(EpisodeRecords(st).origins().values()) == {("random", None)}
        # the learner's MDP is the environment's model (an end state added) and f is
        # measured against the environment's own reward
        assert s.mdp.n_states == 17 and s.true_reward.shape == (17,)
        assert s.true_reward[15] == 1.0
        # the page and the API name the task an episode
        assert s.noun == "episode" and s.public_config()["noun"] == "episode"
        assert s.public_config()["title"] == "Score the episodes"
        from fastapi.testclient import TestClient

        from dmirl.judge.app import create_app

        c = TestClient(create_app(st, refit=False, rng=0))
        token = st.add_judge("ada")[1]
        c.get(f"/join/{token}")
        csrf = c.get("/judge").text.split('"csrf": "')[1].split('"')[0]
        r = c.post("/api/cant-judge", json={"task_id": "nope", "client_submission_id": "a1"},
                   headers={"X-CSRF-Token": csrf})
        assert r.status_code == 404 and r.json()["error"].endswith("load the next episode")
    finally:
        st.close()


def test_box_observations_need_features_and_take_a_module_attr(tmp_path, capsys):
    db = tmp_path / "cp.sqlite"
    assert main(["judge", "init", "--env", "CartPole-v1", "--episodes", "2",
                 "--db", str(db)]) == 2
    err = capsys.readouterr().err
    assert "--features: required for the Box observation space of CartPole-v1" in err
    assert not db.exists()  # checked before the database is made
    assert main(["judge", "init", "--env", "CartPole-v1", "--episodes", "2", "--max-steps",
                 "30", "--features", "dmirl.integrations.episodes:raw_features", "--judges",
                 "1", "--seed", "1", "--db", str(db)]) == 0
    st = Storage(db)
    try:
        s = Study(st)
        from dmirl.integrations.episodes import raw_features

        eps, frames = _record("CartPole-v1", 2, 1, raw_features)
        # every observation is its own row of the stacked Phi; psi is the episodes'
        n = min(len(eps.observations), s.Phi.shape[0])
        assert s.Phi.shape[1] == 4 and n > 2
        assert s.grid_shape is None and s.mdp.n_actions == 1
        assert frames[0][0].shape == (400, 600, 3)
    finally:
        st.close()
    assert main(["judge", "init", "--env", "NoSuchEnv-v0", "--db",
                 str(tmp_path / "x.sqlite")]) == 2
    assert "--env: NoSuchEnv-v0" in capsys.readouterr().err


def test_import_episodes_from_an_imitation_npz_with_and_without_frames(tmp_path, capsys):
    db = tmp_path / "fl.sqlite"
    assert main(["judge", "init", "--env", "FrozenLake-v1", "--episodes", "2", "--judges",
                 "1", "--db", str(db)]) == 0
    eps, frames = _record("FrozenLake-v1", 3, 11)
    idx = (eps.offsets[1:-1] - np.arange(1, len(eps))).astype(np.int64)
    base = dict(obs=eps.observations, acts=eps.actions, rews=eps.rewards,
                terminal=eps.terminated, indices=idx)
    np.savez(tmp_path / "plain.npz", **base)
    painted = [f.copy() for f in frames]
    painted[0][:, :4, :4] = 255  # the file's frames, not a new rendering
    np.savez(tmp_path / "framed.npz", frames=np.concatenate(painted), **base)
    assert main(["judge", "import-episodes", str(tmp_path / "plain.npz"), "--db",
                 str(db)]) == 0
    assert "added 3 episodes (frames rendered)" in capsys.readouterr().out
    assert main(["judge", "import-episodes", str(tmp_path / "framed.npz"), "--db",
                 str(db)]) == 0
    assert "frames from the file" in capsys.readouterr().out
    st = Storage(db)
    try:
        s = Study(st)
        rec = EpisodeRecords(st)
        assert len(s.sequences) == 8
        np.testing.assert_allclose(s.psi[2:5], eps.psi)
        for i in range(3):  # rendered from the observations: the env's own frames
            np.testing.assert_array_equal(unpack_frames(rec.of_trajectory(2 + i).frames),
                                          frames[i])
        np.testing.assert_array_equal(unpack_frames(rec.of_trajectory(5).frames), painted[0])
        assert rec.origins()[6] == ("imported", None) and rec.origins()[0][0] == "random"
    finally:
        st.close()


def test_migration_4_adds_origin_to_an_older_database(tmp_path):
    import sqlalchemy as sa

    from dmirl.judge import schema

    db = tmp_path / "old.sqlite"
    eng = sa.create_engine(f"sqlite:///{db}")
    with eng.begin() as conn:
        schema.migrations_table.create(conn)
        for version, name, fn in schema.MIGRATIONS[:3]:
            fn(conn)
            conn.execute(schema.migrations_table.insert().values(version=version, name=name,
                                                                 applied_at=0.0))
        for col in ("origin", "fit_id"):  # as a database made before version 4 has it
            conn.exec_driver_sql(f"ALTER TABLE dmirl_trajectories DROP COLUMN {col}")
    eng.dispose()
    st = Storage(db)
    try:
        assert st.schema_version() == 4
        with st.reader.connect() as conn:
            cols = {c["name"] for c in sa.inspect(conn).get_columns("dmirl_trajectories")}
            assert {"origin", "fit_id"} <= cols
            assert sa.inspect(conn).has_table("dmirl_episodes")
    finally:
        st.close()


def test_items_record_their_origin_and_fit(tmp_path):
    from .conftest import make_study

    st = make_study(str(tmp_path / "t.sqlite"), n=2)
    try:
        st.add_trajectories(["L1"], [[0, 1]], origin="learned", fit_id=3)
        st.add_trajectories(["P1"], [[1, 2]], origin="proposed", fit_id=4)
        with pytest.raises(ValueError, match="origin: must be one of"):
            st.add_trajectories(["X"], [[0]], origin="guessed")
        got = EpisodeRecords(st).origins()
        assert got[0] == ("random", None)
        assert got[2] == ("learned", 3) and got[3] == ("proposed", 4)
        assert "X" not in st.trajectories()[0]
    finally:
        st.close()


def test_import_episodes_into_a_box_study_grows_its_stacked_features(tmp_path, capsys):
    from dmirl.integrations.episodes import raw_features

    db = tmp_path / "cp.sqlite"
    assert main(["judge", "init", "--env", "CartPole-v1", "--episodes", "2", "--max-steps",
                 "10", "--features", "dmirl.integrations.episodes:raw_features", "--judges",
                 "1", "--db", str(db)]) == 0
    eps, frames = _record("CartPole-v1", 2, 9, raw_features)
    idx = (eps.offsets[1:-1] - np.arange(1, len(eps))).astype(np.int64)
    plain = tmp_path / "plain.npz"
    np.savez(plain, obs=eps.observations, acts=eps.actions, rews=eps.rewards,
             terminal=eps.terminated, indices=idx)
    assert main(["judge", "import-episodes", str(plain), "--db", str(db)]) == 2
    assert "has no frames" in capsys.readouterr().err  # CartPole is not drawn from obs
    np.savez(tmp_path / "framed.npz", frames=np.concatenate(frames), obs=eps.observations,
             acts=eps.actions, rews=eps.rewards, terminal=eps.terminated, indices=idx)
    st = Storage(db)
    before = Study(st).Phi.shape[0]
    st.close()
    assert main(["judge", "import-episodes", str(tmp_path / "framed.npz"), "--db",
                 str(db)]) == 0
    st = Storage(db)
    try:
        s = Study(st)
        assert s.Phi.shape[0] == before + len(eps.observations)
        np.testing.assert_allclose(s.psi[2:], eps.psi)
        np.testing.assert_array_equal(unpack_frames(EpisodeRecords(st).of_trajectory(3).frames),
                                      frames[1])
    finally:
        st.close()
