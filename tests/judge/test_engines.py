"""The judge app's database engines: a request's pinned read connection sees every commit
made before each read, and PostgreSQL connections are pinged only after sitting idle."""

from __future__ import annotations

import time

import pytest
import sqlalchemy as sa

from dmirl.judge import engines
from dmirl.judge.storage import Storage

from .conftest import make_study


def test_reads_in_a_pinned_block_see_commits_made_between_them(db_url):
    st = make_study(db_url, n=2, k=1)
    try:
        with st.pinned():
            assert st.state("x") is None
            with st.read() as a, st.read() as b:  # nested reads share the pinned one
                assert a is b
            st.set_state("x", "1")  # another transaction commits meanwhile
            assert st.state("x") == "1"
            st.set_state("x", "2")
            assert st.state("x") == "2"
    finally:
        st.close()


def test_a_failed_read_in_a_pinned_block_leaves_the_connection_usable(db_url):
    st = make_study(db_url, n=2, k=1)
    try:
        with st.pinned():
            with pytest.raises(sa.exc.DBAPIError), st.read() as conn:
                conn.execute(sa.text("SELECT * FROM no_such_table"))
            assert st.state("x") is None
    finally:
        st.close()


def test_a_busy_connection_is_not_pinged_and_an_idle_dead_one_is_replaced(db_url, monkeypatch):
    if db_url.endswith(".sqlite"):
        pytest.skip("PostgreSQL only: SQLite has no server connection to lose")
    st = make_study(db_url, n=2, k=1)
    pings = []
    ping = st.engine.dialect.do_ping
    monkeypatch.setattr(st.engine.dialect, "do_ping", lambda c: pings.append(1) or ping(c))
    try:
        st.state("x")
        st.state("x")  # the same pooled connection, just returned: no ping
        assert pings == []
        with st.read() as conn:
            pid = conn.execute(sa.text("SELECT pg_backend_pid()")).scalar()
        other = sa.create_engine(db_url)  # the server drops the pooled connection
        with other.connect() as conn:
            conn.execute(sa.text(f"SELECT pg_terminate_backend({pid})"))
        other.dispose()
        monkeypatch.setattr(engines, "PING_AFTER", 0.0)
        time.sleep(0.01)
        # idle past PING_AFTER: pinged, found dead, replaced; the read succeeds
        assert st.state("x") is None
        assert pings
        with st.read() as conn:
            assert conn.execute(sa.text("SELECT pg_backend_pid()")).scalar() != pid
    finally:
        st.close()


def test_a_write_in_a_pinned_block_commits_on_the_pinned_connection(db_url):
    st = make_study(db_url, n=2, k=1)
    try:
        with st.pinned():
            with st.read() as r:
                pass
            with pytest.raises(sa.exc.IntegrityError), st.write() as w:
                w.execute(sa.text("INSERT INTO dmirl_state (key, value, updated_at) "
                                  "VALUES ('y', '1', 0)"))
                w.execute(sa.text("INSERT INTO dmirl_state (key, value, updated_at) "
                                  "VALUES ('y', '2', 0)"))
            assert st.state("y") is None  # rolled back whole
            with st.write() as w:
                w.execute(sa.text("INSERT INTO dmirl_state (key, value, updated_at) "
                                  "VALUES ('y', '3', 0)"))
            # one pooled connection for the request on PostgreSQL; SQLite writes go
            # through the write engine (BEGIN IMMEDIATE)
            assert (w is r) == (not st.is_sqlite)
            assert st.state("y") == "3"
        other = Storage(db_url)  # another connection sees it
        try:
            assert other.state("y") == "3"
        finally:
            other.close()
    finally:
        st.close()
