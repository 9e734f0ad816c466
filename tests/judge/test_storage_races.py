"""The storage rules that only a race or a crash tests (rules 1, 4, 5 and 6 of
dmirl.judge.storage), on SQLite and PostgreSQL.

A race is staged, not hoped for: a hook on the engine holds each thread before a
given statement until both got there (a barrier), so both read the database
before either writes. On SQLite ``BEGIN IMMEDIATE`` lets only one writer in at a
time, so the other never reaches the barrier: the first waits a moment, goes on,
and the second runs after its commit.
"""

from __future__ import annotations

import contextlib
import signal
import subprocess
import sys
import threading
from concurrent.futures import ThreadPoolExecutor

import sqlalchemy as sa
from sqlalchemy import event

from dmirl.judge.storage import Storage

from .conftest import make_study

NOW = 1000.0


@contextlib.contextmanager
def meet_before(st, statement, timeout):
    """Hold each thread of ``st``'s writers before ``statement`` until two are there.

    Yields the barrier; ``barrier.broken`` afterwards says that the two never met
    (SQLite's one writer at a time).
    """
    barrier = threading.Barrier(2, timeout=timeout)

    def hold(conn, cursor, sql, parameters, context, executemany):
        if sql.lstrip().upper().startswith(statement):
            with contextlib.suppress(threading.BrokenBarrierError):
                barrier.wait()

    event.listen(st.engine, "before_cursor_execute", hold)
    try:
        yield barrier
    finally:
        event.remove(st.engine, "before_cursor_execute", hold)


def _both(fn, args):
    """Run ``fn(*args[0])`` and ``fn(*args[1])`` in two threads started together."""
    start = threading.Barrier(2)

    def run(a):
        start.wait()
        return fn(*a)

    with ThreadPoolExecutor(2) as pool:
        return [f.result() for f in [pool.submit(run, a) for a in args]]


def _timeout(st):
    return 1.0 if st.is_sqlite else 20.0


# -------------------------------------------------------------- 6. one judge per slot
def test_two_judges_claiming_the_last_open_slot_at_once_get_it_once(db_url):
    st = make_study(db_url, n=1, k=1)
    a, _ = st.add_judge("a")
    b, _ = st.add_judge("b")
    with meet_before(st, "UPDATE DMIRL_SLOTS", _timeout(st)) as barrier:
        claims = _both(st.try_claim, [(a, 0, NOW, 600), (b, 0, NOW, 600)])
    if not st.is_sqlite:
        assert not barrier.broken  # both saw the slot open before either claimed it
    won = [j for j, c in zip((a, b), claims) if c is not None]
    assert len(won) == 1, claims
    with st.engine.connect() as conn:
        holder = conn.execute(sa.text("SELECT judge_id FROM dmirl_slots")).scalar()
        logged = conn.execute(sa.text("SELECT judge_id FROM dmirl_claims")).scalars().all()
    assert holder == won[0] and logged == won
    loser = b if won[0] == a else a
    assert st.current_claims(loser, NOW) == []
    st.close()


# ------------------------------------------------------------ 4. idempotent submissions
def test_two_copies_of_one_submission_racing_store_it_once(db_url):
    st = make_study(db_url, n=1, k=1)
    a, _ = st.add_judge("a")
    st.try_claim(a, 0, NOW, 600)
    with meet_before(st, "INSERT INTO DMIRL_SUBMISSIONS", _timeout(st)) as barrier:
        answers = _both(st.submit_score, [(a, 0, 4.0, "s1", NOW)] * 2)
    if not st.is_sqlite:
        assert not barrier.broken  # both copies passed the replay check
    (ack1, replayed1), (ack2, replayed2) = answers
    assert ack1 == ack2 and sorted([replayed1, replayed2]) == [False, True]
    rows = st.all_score_rows()
    assert [(r.client_submission_id, r.value) for r in rows] == [("s1", 4.0)]
    assert ack1["score_id"] == rows[0].id
    st.close()


# ---------------------------------------------------------------- 1. durable commits
def test_concurrent_writers_queue_instead_of_failing(db_url):
    """Eight judges claim and score at once: every write waits its turn, none fails."""
    n_judges, each = 8, 4
    st = make_study(db_url, n=n_judges * each, k=1)
    judges = [st.add_judge(f"j{i}")[0] for i in range(n_judges)]
    start = threading.Barrier(n_judges)

    def work(j, i):
        start.wait()
        for t in range(i * each, (i + 1) * each):
            assert st.try_claim(j, t, NOW, 600) is not None
            st.submit_score(j, t, 1.0, f"s{t}", NOW)

    with ThreadPoolExecutor(n_judges) as pool:
        for f in [pool.submit(work, j, i) for i, j in enumerate(judges)]:
            f.result()
    assert len(st.effective_scores()) == n_judges * each
    st.close()


# ------------------------------------------------- 5. the ack commits with its record
_CRASH_AFTER_THE_SCORE_COMMITS = r"""
import os, signal, sys
from sqlalchemy import event
from dmirl.judge.storage import Storage

url, judge, trajectory, csid, now = sys.argv[1:]
st = Storage(url)
wrote = []

@event.listens_for(st.engine, "after_cursor_execute")
def _seen(conn, cursor, sql, *rest):
    if sql.lstrip().upper().startswith("INSERT INTO DMIRL_SCORES"):
        wrote.append(sql)

commit = st.engine.dialect.do_commit

def do_commit(dbapi_connection):
    commit(dbapi_connection)
    if wrote:  # the transaction that wrote the score is on disk: die here
        os.kill(os.getpid(), signal.SIGKILL)

st.engine.dialect.do_commit = do_commit
st.submit_score(int(judge), int(trajectory), 7.0, csid, float(now))
print("the score was never committed")
"""


def test_a_crash_after_the_score_commits_leaves_its_acknowledgement_to_replay(db_url):
    """The server dies (SIGKILL) right after the commit that stored a score, before
    it answers; the client's retry gets the original acknowledgement."""
    st = make_study(db_url, n=1, k=1)
    a, _ = st.add_judge("a")
    st.try_claim(a, 0, NOW, 600)
    st.close()
    proc = subprocess.run([sys.executable, "-c", _CRASH_AFTER_THE_SCORE_COMMITS, db_url,
                           str(a), "0", "s1", str(NOW)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stdout + proc.stderr
    st = Storage(db_url)
    try:
        rows = st.all_score_rows()
        assert [(r.client_submission_id, r.value) for r in rows] == [("s1", 7.0)]
        ack, replayed = st.submit_score(a, 0, 7.0, "s1", NOW + 1)  # the client's retry
        assert replayed
        assert ack == {"ok": True, "kind": "score", "score_id": rows[0].id,
                       "trajectory_id": "t000", "value": 7.0, "submitted_at": NOW,
                       "client_submission_id": "s1"}
        assert len(st.all_score_rows()) == 1
    finally:
        st.close()
