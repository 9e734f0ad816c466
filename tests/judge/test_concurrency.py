"""Concurrency: 20 judges x 50 scores at once over loopback, with duplicates and expired
claims: 0 errors, 0 lost, 0 duplicated, every trajectory scored by exactly k judges.

The server is ``dmirl judge serve`` in a subprocess (SQLite, and PostgreSQL when
``DMIRL_TEST_PG_URL`` is set).
"""

from __future__ import annotations

import collections

import numpy as np
import pytest

from dmirl.judge.loadtest import run_judges
from dmirl.judge.storage import Storage

from .conftest import Server, make_study

pytestmark = pytest.mark.slow

N_JUDGES, PER_JUDGE, K = 20, 50, 2


def test_twenty_judges_fifty_scores_each_concurrently(db_url, tmp_log):
    n = N_JUDGES * PER_JUDGE // K  # 500 trajectories, 1000 slots
    st = make_study(db_url, n=n, k=K, length=8, lease_seconds=8.0,
                    tasks_per_judge=PER_JUDGE + 10)
    tokens = [st.add_judge(f"judge-{i}")[1] for i in range(N_JUDGES)]
    st.close()
    server = Server(db_url, log=tmp_log).start()
    try:
        values = np.arange(0, 10.5, 0.5)
        # first pass: everyone scores PER_JUDGE - 5, some claims stall past the lease
        res = run_judges(server.base, tokens, scores_per_judge=PER_JUDGE - 5,
                         scale_values=values, duplicate_every=7, stall_every=19,
                         stall_seconds=9.0, deadline=240, rng=0)
        # second pass: everyone goes on until the pool is empty
        res2 = run_judges(server.base, tokens, scores_per_judge=PER_JUDGE + 10,
                          scale_values=values, duplicate_every=11, deadline=240, rng=1)
    finally:
        server.stop()
    log = tmp_log.read_text() if tmp_log.exists() else ""
    assert res.errors == [] and res2.errors == [], (res.errors[:5], res2.errors[:5], log[-2000:])
    assert res.replay_mismatch == 0 and res.replays > 50
    assert res.expired > 0  # some claims did expire and were refused
    acks = {**res.acks, **res2.acks}
    assert len(acks) == len(res.acks) + len(res2.acks)  # no csid acknowledged twice
    st = Storage(db_url)
    try:
        rows = st.all_score_rows()
        eff = st.effective_scores()
        assert st.integrity_check() == "ok"
    finally:
        st.close()
    # 0 lost, 0 duplicated: the database holds exactly the acknowledged scores
    assert len(rows) == len(eff) == len(acks) == n * K
    by_csid = {(r.judge_id, r.client_submission_id): r for r in rows}
    assert len(by_csid) == len(rows)
    assert sorted(r.id for r in rows) == sorted(a["score_id"] for a in acks.values())
    for r in rows:
        a = acks[r.client_submission_id]
        assert a["value"] == r.value and a["score_id"] == r.id
    # every trajectory by exactly k different judges
    per_traj = collections.defaultdict(set)
    for r in rows:
        per_traj[r.trajectory_id].add(r.judge_id)
    assert len(per_traj) == n
    assert all(len(j) == K for j in per_traj.values())
    counts = collections.Counter(r.trajectory_id for r in rows)
    assert set(counts.values()) == {K}
