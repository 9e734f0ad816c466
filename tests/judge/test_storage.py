"""The rules at the top of dmirl.judge.storage, one test each, on SQLite and PostgreSQL.

Checked from the database side, not through HTTP; the races and the crash between
commits are in test_storage_races.py.
"""

from __future__ import annotations

import sqlite3

import pytest
import sqlalchemy as sa

from dmirl.judge import storage as storage_module
from dmirl.judge.storage import (
    MIGRATIONS,
    SCHEMA_VERSION,
    ClaimExpired,
    Conflict,
    Storage,
)

from .conftest import make_study

NOW = 1000.0


def _slots(st, trajectory_id):
    with st.engine.connect() as conn:
        return conn.execute(sa.text(
            "SELECT slot_no, judge_id, done_kind FROM dmirl_slots WHERE trajectory_id = :t "
            "ORDER BY slot_no"), {"t": trajectory_id}).all()


# ---------------------------------------------------------------- 1. durable commits
def test_sqlite_runs_in_wal_with_full_sync(sqlite_url):
    st = make_study(sqlite_url, n=2)
    with st.engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert conn.exec_driver_sql("PRAGMA synchronous").scalar() == 2  # FULL
    st.close()


# ------------------------------------------------------------ 2. append-only records
def test_scores_are_never_updated_or_deleted(db_url):
    """Triggers that refuse any UPDATE or DELETE on the score tables; then score,
    resubmit, undo, re-score and say can't judge: nothing trips them."""
    st = make_study(db_url, n=3, k=1)
    jid, _ = st.add_judge("a")
    with st.engine.begin() as conn:
        if st.is_sqlite:
            for table in ("dmirl_scores", "dmirl_cant_judge", "dmirl_audit"):
                for op in ("UPDATE", "DELETE"):
                    conn.exec_driver_sql(
                        f"CREATE TRIGGER no_{op}_{table} BEFORE {op} ON {table} "
                        f"BEGIN SELECT RAISE(ABORT, '{op} on {table}'); END")
        else:
            conn.exec_driver_sql("CREATE FUNCTION refuse() RETURNS trigger AS $$ BEGIN "
                                 "RAISE EXCEPTION 'append-only'; END $$ LANGUAGE plpgsql")
            for table in ("dmirl_scores", "dmirl_cant_judge", "dmirl_audit"):
                conn.exec_driver_sql(f"CREATE TRIGGER no_change BEFORE UPDATE OR DELETE ON "
                                     f"{table} FOR EACH ROW EXECUTE FUNCTION refuse()")
    now = NOW
    assert st.try_claim(jid, 0, now, 600) is not None
    st.submit_score(jid, 0, 4.0, "s1", now)
    st.submit_score(jid, 0, 4.0, "s1", now)
    st.undo_last(jid, "u1", now + 1, 30, 600)
    st.submit_score(jid, 0, 6.0, "s2", now + 2)
    st.try_claim(jid, 1, now + 3, 600)
    st.submit_cant_judge(jid, 1, "c1", now + 3)
    st.undo_last(jid, "u2", now + 4, 30, 600)
    with st.engine.connect() as conn:
        n = conn.execute(sa.text("SELECT count(*) FROM dmirl_scores")).scalar()
    assert n == 2
    assert [(r.trajectory_id, r.value) for r in st.effective_scores()] == [(0, 6.0)]
    assert st.effective_cant_judge() == []
    st.close()


# ------------------------------------------------------------- 3. effective records
def test_undone_records_leave_every_count_and_the_pool(db_url):
    """An undone score and an undone can't-judge stay stored but count nowhere: not
    in the effective lists, not in the judge's progress, and the trajectory comes
    back to the judge."""
    st = make_study(db_url, n=3, k=1)
    a, _ = st.add_judge("a")
    st.try_claim(a, 0, NOW, 600)
    st.submit_score(a, 0, 4.0, "s1", NOW)
    assert st.n_done(a) == 1 and [r.trajectory_id for r in st.effective_scores()] == [0]
    st.undo_last(a, "u1", NOW + 1, 30, 600)
    assert st.effective_scores() == [] and st.n_done(a) == 0
    assert [r.value for r in st.all_score_rows()] == [4.0]  # stored all the same
    assert [c.trajectory_id for c in st.current_claims(a, NOW + 1)] == [0]

    st.try_claim(a, 1, NOW + 2, 600)
    st.submit_cant_judge(a, 1, "c1", NOW + 2)
    assert st.n_done(a) == 1 and [r.trajectory_id for r in st.effective_cant_judge()] == [1]
    assert st.claimable(a, NOW + 2) == ([2], [])  # 0 is held, 1 was declined
    st.undo_last(a, "u2", NOW + 3, 30, 600)
    assert st.effective_cant_judge() == [] and st.n_done(a) == 0
    assert sorted(c.trajectory_id for c in st.current_claims(a, NOW + 3)) == [0, 1]
    st.close()


# ------------------------------------------------------------ 4. idempotent retries
def test_a_retry_replays_the_acknowledgement_and_stores_nothing_twice(db_url):
    st = make_study(db_url, n=2, k=1)
    a, _ = st.add_judge("a")
    st.try_claim(a, 0, NOW, 600)
    ack, replayed = st.submit_score(a, 0, 4.0, "s1", NOW)
    again, replayed_again = st.submit_score(a, 0, 4.0, "s1", NOW + 5)
    assert (replayed, replayed_again) == (False, True) and again == ack
    assert ack["submitted_at"] == NOW  # the original acknowledgement, not a new one
    with pytest.raises(Conflict, match="already used for a different submission"):
        st.submit_score(a, 0, 5.0, "s1", NOW + 6)
    st.try_claim(a, 1, NOW, 600)
    cant = st.submit_cant_judge(a, 1, "c1", NOW)
    assert st.submit_cant_judge(a, 1, "c1", NOW + 1) == (cant[0], True)
    undo = st.undo_last(a, "u1", NOW + 2, 30, 600)
    assert st.undo_last(a, "u1", NOW + 3, 30, 600) == (undo[0], True)
    assert [r.value for r in st.all_score_rows()] == [4.0]
    assert st.effective_cant_judge() == []  # undone once, not twice
    with st.engine.connect() as conn:
        assert conn.execute(sa.text("SELECT count(*) FROM dmirl_audit")).scalar() == 1
    st.close()


# ----------------------------------------------------------------------- 7. leases
def test_an_expired_claim_reopens_its_slot_and_can_no_longer_score(db_url):
    st = make_study(db_url, n=1, k=1)
    a, _ = st.add_judge("a")
    b, _ = st.add_judge("b")
    st.try_claim(a, 0, NOW, 60)
    end = NOW + 60
    # up to the lease's end the slot is a's: closed to b, open to a's score
    assert st.claimable(b, end) == ([], []) and st.try_claim(b, 0, end, 60) is None
    assert [c.trajectory_id for c in st.current_claims(a, end)] == [0]
    # after it a late score is refused and stores nothing
    with pytest.raises(ClaimExpired):
        st.submit_score(a, 0, 4.0, "late", end + 1)
    assert st.all_score_rows() == [] and st.current_claims(a, end + 1) == []
    # and the slot is open again
    assert st.claimable(b, end + 1) == ([0], [])
    assert st.try_claim(b, 0, end + 1, 60) is not None
    st.submit_score(b, 0, 6.0, "b1", end + 2)
    assert [(r.judge_id, r.value) for r in st.effective_scores()] == [(b, 6.0)]
    st.close()


# ------------------------------------------------- 8. one slot per judge and trajectory
def test_a_judge_never_holds_two_slots_of_one_trajectory(db_url):
    st = make_study(db_url, n=1, k=2, gold=1)
    a, _ = st.add_judge("a")
    b, _ = st.add_judge("b")
    c, _ = st.add_judge("c")
    assert st.try_claim(a, 0, NOW, 600) is not None
    assert st.try_claim(a, 0, NOW, 600) is None  # the second slot is open, but not to a
    assert [s.judge_id for s in _slots(st, 0)] == [a, None]
    st.submit_score(a, 0, 4.0, "a1", NOW)
    assert st.try_claim(a, 0, NOW + 1, 600) is None  # nor after a scored it
    assert st.try_claim(b, 0, NOW, 600) is not None
    assert st.try_claim(c, 0, NOW, 600) is None  # k = 2 judges, no more
    assert sorted(s.judge_id for s in _slots(st, 0)) == sorted([a, b])
    # a gold item has no slots until a judge claims it, then one per judge
    assert _slots(st, 1) == []
    assert st.try_claim(a, 1, NOW, 600) is not None
    assert st.try_claim(a, 1, NOW, 600) is None
    assert st.try_claim(b, 1, NOW, 600) is not None
    assert [(s.slot_no, s.judge_id) for s in _slots(st, 1)] == [(-b, b), (-a, a)]
    st.close()


# --------------------------------------------------------------- 9. versioned schema
def test_migrations_are_recorded_and_a_newer_schema_is_refused(db_url):
    st = make_study(db_url, n=2)
    with st.engine.begin() as conn:
        rows = conn.execute(sa.text("SELECT version, name FROM dmirl_schema_migrations "
                                    "ORDER BY version")).all()
        assert [tuple(r) for r in rows] == [(v, name) for v, name, _ in MIGRATIONS]
        conn.execute(sa.text("INSERT INTO dmirl_schema_migrations VALUES (:v, 'future', 0)"),
                     {"v": SCHEMA_VERSION + 1})
    st.close()
    with pytest.raises(RuntimeError, match="newer than this dmirl"):
        Storage(db_url)


def test_opening_applies_the_missing_migrations_in_order(db_url, monkeypatch):
    st = make_study(db_url, n=2)
    st.close()
    applied = []
    nxt = SCHEMA_VERSION + 1

    def add_column(conn):
        applied.append(nxt)
        conn.execute(sa.text("ALTER TABLE dmirl_judges ADD COLUMN note TEXT"))

    # a migration numbered below the newest applied one (2 merged after 3) is applied too
    monkeypatch.setattr(storage_module, "MIGRATIONS",
                        [*MIGRATIONS, (nxt, "a judge's note", add_column)])
    monkeypatch.setattr(storage_module, "SCHEMA_VERSION", nxt)
    st = Storage(db_url)
    assert applied == [nxt] and st.schema_version() == nxt
    st.close()
    assert applied == [nxt] and Storage(db_url).schema_version() == nxt  # applied once
    with sa.create_engine(storage_module.database_url(db_url)).connect() as conn:
        assert "note" in {c["name"] for c in sa.inspect(conn).get_columns("dmirl_judges")}


def test_missing_or_empty_databases_are_errors(db_url, tmp_path):
    if db_url.startswith("postgresql"):
        with pytest.raises(ValueError, match="holds no dmirl study"):
            Storage(db_url)  # a fresh database: no study in it
        return
    with pytest.raises(FileNotFoundError, match="no such study database"):
        Storage(str(tmp_path / "typo.sqlite"))
    sqlite3.connect(tmp_path / "empty.sqlite").close()
    with pytest.raises(ValueError, match="holds no dmirl study"):
        Storage(str(tmp_path / "empty.sqlite"))


def test_what_belongs_to_new_trajectories_commits_with_them_or_not_at_all(db_url):
    """An episode's frames are written in the transaction that adds its item, so no
    judge can claim an item whose frames are missing; a failure adds neither."""
    import numpy as np

    from dmirl.judge.episode_store import EpisodeRecords

    st = make_study(db_url, n=2, k=1, length=4)
    records = EpisodeRecords(st)

    def fail(conn, ids):
        raise RuntimeError("frames could not be written")

    with pytest.raises(RuntimeError, match="frames"):
        st.add_trajectories(["x0"], [[0, 1]], within=fail)
    assert len(st.trajectories()[0]) == 2  # the item was not added either
    row = {"frames": b"\x00" * 8, "n_frames": 2, "observations": np.array([0, 1]),
           "actions": None, "rewards": None, "env_return": 1.0, "terminated": True}
    assert records.add_items(st, ["x0", "x1"], [[0, 1], [1, 2]], [dict(row), dict(row)],
                             origin="learned", fit_id=3) == 2
    for tid in (2, 3):  # ids after the study's two
        assert records.of_trajectory(tid) is not None
        assert records.frames_of_trajectory(tid) == b"\x00" * 8
    st.close()
