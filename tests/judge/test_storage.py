"""Storage rules checked from the database side: pragmas, migrations, append-only scores."""

from __future__ import annotations

import sqlite3

import pytest
import sqlalchemy as sa

from dmirl.judge.storage import MIGRATIONS, SCHEMA_VERSION, Storage

from .conftest import make_study


def test_sqlite_runs_in_wal_with_full_sync(sqlite_url):
    st = make_study(sqlite_url, n=2)
    with st.engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert conn.exec_driver_sql("PRAGMA synchronous").scalar() == 2  # FULL
    st.close()


def test_migrations_are_recorded_and_a_newer_schema_is_refused(sqlite_url):
    st = make_study(sqlite_url, n=2)
    st.close()
    con = sqlite3.connect(sqlite_url)
    rows = con.execute("SELECT version, name FROM dmirl_schema_migrations").fetchall()
    assert rows == [(v, name) for v, name, _ in MIGRATIONS]
    con.execute("INSERT INTO dmirl_schema_migrations VALUES (?, 'future', 0)",
                (SCHEMA_VERSION + 1,))
    con.commit()
    con.close()
    with pytest.raises(RuntimeError, match="newer than this dmirl"):
        Storage(sqlite_url)


def test_missing_or_empty_databases_are_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such study database"):
        Storage(str(tmp_path / "typo.sqlite"))
    sqlite3.connect(tmp_path / "empty.sqlite").close()
    with pytest.raises(ValueError, match="holds no dmirl study"):
        Storage(str(tmp_path / "empty.sqlite"))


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
    now = 1000.0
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
