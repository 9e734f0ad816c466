"""Durability: kill -9 the server at 3 random points while 200 scores come in.

After each restart: every score that got a 2xx is in the database exactly
once, nothing else is, ``PRAGMA integrity_check`` is ok, and each judge's
queue resumes where it was (the trajectory it held before the kill is the one
it gets back).
"""

from __future__ import annotations

import threading
import time

import httpx
import numpy as np
import pytest

from dmirl.judge.client import JudgeClient
from dmirl.judge.storage import Storage

from .conftest import Server, make_study

pytestmark = pytest.mark.slow

N_SCORES, N_JUDGES = 200, 4


def test_kill_dash_nine_at_three_random_points_loses_nothing(sqlite_url, tmp_log):
    rng = np.random.default_rng(2026)
    st = make_study(sqlite_url, n=N_SCORES, k=1, length=8, tasks_per_judge=N_SCORES)
    tokens = [st.add_judge(f"j{i}")[1] for i in range(N_JUDGES)]
    st.close()
    server = Server(sqlite_url, log=tmp_log).start()
    clients = [JudgeClient(server.base, t, timeout=10).login() for t in tokens]
    acked = {}  # csid -> ack
    lock = threading.Lock()
    stop = threading.Event()
    generation = [0]  # server restarts so far
    resumed = []  # (generation when claimed, generation when got back)
    replayed = []  # acks recovered by a retry after a kill

    def call(fn, *a):
        """Retry through a dead server (the same request, so the same csid)."""
        while not stop.is_set():
            try:
                return fn(*a)
            except httpx.HTTPError:
                time.sleep(0.05)
        raise RuntimeError("stopped")

    def work():
        pending = {}  # judge -> (tid, value, csid, generation): claimed, not acknowledged
        while len(acked) < N_SCORES and not stop.is_set():
            for j, c in enumerate(clients):
                status, d = call(c.next)
                assert status == 200, d
                if d["state"] != "task":
                    continue
                tid = d["task"]["task_id"]
                if j in pending:
                    ptid, value, csid, gen = pending[j]
                    if ptid != tid:
                        # the pending score was committed before a kill and its ack lost:
                        # the retry with the same csid gets the original acknowledgement
                        r = call(c.post, "/api/score", {"task_id": ptid, "value": value,
                                                        "client_submission_id": csid})
                        assert r.status_code == 200 and r.headers["idempotent-replay"] == "true"
                        with lock:
                            acked[csid] = r.json()
                            replayed.append(csid)
                        del pending[j]
                        continue
                    resumed.append((gen, generation[0]))  # the same claim, also after kills
                else:
                    pending[j] = (tid, float(rng.integers(0, 21)) / 2, c.new_id(), generation[0])
                if rng.random() < 0.4:
                    continue  # keep the claim over a round: queues must survive a kill
                ptid, value, csid, _ = pending[j]
                try:
                    status, ack, _, _ = c.score(ptid, value, csid)
                except httpx.HTTPError:
                    continue  # in flight at the kill
                assert status == 200, ack
                with lock:
                    acked[csid] = ack
                del pending[j]

    t = threading.Thread(target=work)
    t.start()
    kill_at = sorted(rng.choice(np.arange(20, N_SCORES - 20), size=3, replace=False))
    try:
        for k in kill_at:
            while len(acked) < k and t.is_alive():
                time.sleep(0.005)
            time.sleep(float(rng.uniform(0, 0.05)))  # land anywhere in a request
            server.kill9()
            with lock:
                acked_now = set(acked)
            check = Storage(sqlite_url)
            try:
                assert check.integrity_check() == "ok"
                rows = check.all_score_rows()
                # everything acknowledged so far is there, once
                stored = {r.client_submission_id for r in rows}
                assert len(stored) == len(rows)
                assert acked_now <= stored
                # nothing else: at most the one request in flight at the kill
                assert len(stored - acked_now) <= 1
            finally:
                check.close()
            generation[0] += 1
            server.start()
        t.join(240)
        assert not t.is_alive()
    finally:
        stop.set()
        server.stop()
    st = Storage(sqlite_url)
    try:
        rows = st.all_score_rows()
        assert st.integrity_check() == "ok"
    finally:
        st.close()
    assert len(acked) == N_SCORES
    assert len(rows) == N_SCORES  # exactly once, nothing else
    assert {r.client_submission_id for r in rows} == set(acked)
    assert sorted(r.id for r in rows) == sorted(a["score_id"] for a in acked.values())
    for r in rows:
        assert acked[r.client_submission_id]["value"] == r.value
    # queues resumed: claims held at a kill came back to the same judge afterwards
    assert any(after > before for before, after in resumed)
