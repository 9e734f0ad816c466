"""``serve --workers 4`` on PostgreSQL under 40 judges scoring at once through HTTP until
the pool is exhausted: each trajectory gets exactly k scores, every acknowledged
score is stored once, nothing unacknowledged is stored, and no live claim is lost."""

from __future__ import annotations

import collections

import numpy as np
import pytest

from dmirl.judge.loadtest import run_judges
from dmirl.judge.storage import Storage

from .conftest import Server, _drop_pg, _pg_database, make_study

pytestmark = pytest.mark.slow

N_JUDGES, N_TRAJ, K = 40, 60, 2


@pytest.fixture
def pg_url():
    url, conninfo, name = _pg_database()  # skipped without DMIRL_TEST_PG_URL
    yield url
    _drop_pg(conninfo, name)


def test_forty_judges_on_four_workers_fill_every_slot_exactly_once(pg_url, tmp_log):
    st = make_study(pg_url, n=N_TRAJ, k=K, length=8, tasks_per_judge=N_TRAJ)
    tokens = [st.add_judge(f"judge-{i}")[1] for i in range(N_JUDGES)]
    st.close()
    server = Server(pg_url, log=tmp_log, args=["--workers", "4"]).start(timeout=120)
    try:
        res = run_judges(server.base, tokens, scores_per_judge=N_TRAJ,
                         scale_values=np.arange(0, 10.5, 0.5), duplicate_every=3,
                         deadline=120, rng=0, idle_timeout=1.5)
    finally:
        server.stop()
    log = tmp_log.read_text() if tmp_log.exists() else ""
    assert res.errors == [], (res.errors[:5], log[-2000:])
    # leases are 600 s and nobody stalls: a 410 means a live claim was taken away
    assert res.expired_unplanned == 0
    assert res.replay_mismatch == 0 and res.replays > 0
    st = Storage(pg_url)
    try:
        rows = st.all_score_rows()
        n_eff = len(st.effective_scores())
    finally:
        st.close()
    acks = res.acks
    # every acknowledged score stored exactly once, nothing unacknowledged stored
    assert len(rows) == n_eff == len(acks) == N_TRAJ * K
    stored = collections.Counter(r.client_submission_id for r in rows)
    assert set(stored) == set(acks) and set(stored.values()) == {1}
    for r in rows:
        a = acks[r.client_submission_id]
        assert (a["score_id"], a["value"]) == (r.id, r.value)
    # the pool is exhausted: each trajectory by exactly k different judges
    judges = collections.defaultdict(list)
    for r in rows:
        judges[r.trajectory_id].append(r.judge_id)
    assert sorted(judges) == list(range(N_TRAJ))
    assert all(len(j) == len(set(j)) == K for j in judges.values())
