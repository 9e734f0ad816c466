"""``dmirl judge serve --workers 2``: the processes share the calibration mode, the study
state and the fit through the database, on SQLite and on PostgreSQL."""

from __future__ import annotations

import time

import httpx
import pytest

from dmirl.judge.results import LEASE_KEY
from dmirl.judge.storage import Storage

from .conftest import Server, join, make_study

pytestmark = pytest.mark.slow


def _both_workers(base, client_cookies, want, timeout=60):
    """Ask the admin results of fresh connections until two worker pids answered;
    every answer must show ``want`` (calibration, state)."""
    pids = set()
    t0 = time.time()
    while len(pids) < 2 and time.time() - t0 < timeout:
        with httpx.Client(cookies=client_cookies) as c:  # a new connection each time
            r = c.get(f"{base}/admin/api/results").json()
        assert (r["calibration"], r["state"]) == want, r
        pids.add(r["worker"])
    assert len(pids) == 2, pids
    return r


def test_two_workers_share_calibration_state_and_fit(db_url, tmp_path, tmp_log):
    st = make_study(db_url, n=6, k=1)
    jid, token = st.add_judge("ada")
    admin = st.add_admin()
    for i in range(3):
        c = st.try_claim(jid, i, time.time(), 600)
        st.submit_score(jid, c.trajectory_id, float(i * 3), f"s{i}", time.time())
    st.close()
    server = Server(db_url, log=tmp_log, args=["--workers", "2"]).start()
    try:
        with httpx.Client() as a:
            csrf = join(a, server.base, admin)
            cookies = dict(a.cookies)
            first = _both_workers(server.base, cookies, ("raw", "open"))
            r = a.post(f"{server.base}/admin/api/calibration", json={"mode": "zscore"},
                       headers={"X-CSRF-Token": csrf})
            assert r.status_code == 200, r.text
            a.post(f"{server.base}/admin/api/state", json={"state": "paused"},
                   headers={"X-CSRF-Token": csrf})
            _both_workers(server.base, cookies, ("zscore", "paused"))
            # one fit, made by one process, served by both
            t0 = time.time()
            while time.time() - t0 < 90:
                fits = set()
                for _ in range(12):
                    with httpx.Client(cookies=cookies) as c:
                        res = c.get(f"{server.base}/admin/api/results").json()["results"]
                    fits.add((res.get("fit_no"), res.get("calibration")))
                if len(fits) == 1 and fits.pop()[1] == "zscore":
                    break
                time.sleep(0.5)
            else:
                pytest.fail(f"the workers never served the same zscore fit: {fits}")
        assert first["results"] is not None
    finally:
        server.stop()
    st = Storage(db_url)
    try:
        assert st.state(LEASE_KEY) is not None  # the lease row exists, held by one at a time
        assert st.study_state() == "paused"
    finally:
        st.close()


def test_the_refit_lease_has_one_holder(db_url):
    st = make_study(db_url, n=2, k=1)
    try:
        assert st.take_lease("l", "a", 10, now=100.0)
        assert not st.take_lease("l", "b", 10, now=105.0)
        assert st.take_lease("l", "a", 10, now=106.0)  # its holder renews it
        assert st.take_lease("l", "b", 10, now=117.0)  # expired: another takes it
        st.release_lease("l", "b")
        assert st.take_lease("l", "a", 10, now=118.0)
    finally:
        st.close()
