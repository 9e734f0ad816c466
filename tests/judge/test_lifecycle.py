"""A study in operation: pause, resume and close; revoked links; sessions that expire,
end at logout and are made once per join; the status report and its command."""

from __future__ import annotations

import json

import pytest
from fastapi.testclient import TestClient

from dmirl.cli import main
from dmirl.judge.app import create_app

from .conftest import make_study, scored_study


class Clock:
    def __init__(self, t=1_000_000.0):
        self.t = t

    def __call__(self):
        return self.t


class Client:
    def __init__(self, app, token, kind="judge"):
        self.c = TestClient(app)
        assert self.c.get(f"/join/{token}").status_code == 200
        page = self.c.get("/judge" if kind == "judge" else "/admin")
        assert page.status_code == 200, page.text
        self.csrf = page.text.split('"csrf": "')[1].split('"')[0]

    def post(self, path, body=None):
        return self.c.post(path, json=body or {}, headers={"X-CSRF-Token": self.csrf})


@pytest.fixture
def setup(db_url):
    st = make_study(db_url, n=3, k=1, tasks_per_judge=3)
    clock = Clock()
    tokens = [st.add_judge(f"judge-{i}")[1] for i in range(3)]
    admin = st.add_admin()
    app = create_app(st, clock=clock, refit=False, rng=0, session_ttl=3600)
    yield app, st, clock, tokens, admin
    st.close()


def test_pause_holds_claims_close_shows_the_completion_page(setup):
    app, st, clock, tokens, admin = setup
    a, j = Client(app, admin, "admin"), Client(app, tokens[0])
    task = j.post("/api/next").json()["task"]
    assert a.post("/admin/api/state", {"state": "paused"}).json()["state"] == "paused"
    r = j.post("/api/next").json()
    assert (r["state"], r["poll_after"], r["task"]) == ("paused", 30, None)
    other = Client(app, tokens[1]).post("/api/next").json()
    assert other["state"] == "paused"
    assert st.status(3, now=clock())["leases"]["held"] == 1  # the claim is held, no new one
    # the held claim can still be scored
    ok = j.post("/api/score", {"task_id": task["task_id"], "value": 5,
                               "client_submission_id": "s1"})
    assert ok.status_code == 200, ok.text
    a.post("/admin/api/state", {"state": "open"})
    task = j.post("/api/next").json()["task"]
    assert task is not None
    a.post("/admin/api/state", {"state": "closed"})
    r = j.post("/api/next").json()
    assert r["state"] == "closed" and r["completion_code"] == st.config()["completion_code"]
    assert r["poll_after"] is None
    late = j.post("/api/score", {"task_id": task["task_id"], "value": 5,
                                 "client_submission_id": "s2"})
    assert late.status_code == 409 and "closed" in late.json()["error"]
    assert len(st.effective_scores()) == 1
    assert Client(app, tokens[2]).post("/api/next").json()["completion_code"] is None
    assert a.post("/admin/api/state", {"state": "gone"}).status_code == 422


def test_an_exhausted_pool_is_empty_and_asks_again(setup):
    app, st, clock, tokens, admin = setup
    first, second = Client(app, tokens[0]), Client(app, tokens[1])
    for _ in range(3):
        assert first.post("/api/next").json()["state"] == "task"  # holds all three
        tid = first.post("/api/next").json()["task"]["task_id"]
        first.post("/api/score", {"task_id": tid, "value": 1,
                                  "client_submission_id": f"x{tid}"})
    r = second.post("/api/next").json()
    assert (r["state"], r["poll_after"]) == ("empty", 30)


def test_revoked_judges_and_admins_lose_their_link_and_sessions(setup):
    app, st, clock, tokens, admin = setup
    j, a = Client(app, tokens[0]), Client(app, admin, "admin")
    j.post("/api/next")
    jid = st.principal_for_token(tokens[0])[1]
    assert main(["judge", "revoke", "--db", st.url.split("sqlite:///")[-1] if st.is_sqlite
                 else st.url, "--judge", str(jid)]) == 0
    assert j.post("/api/next").status_code == 401
    assert TestClient(app).get(f"/join/{tokens[0]}").status_code == 403
    assert st.status(3, now=clock())["leases"]["held"] == 0  # its claim went back
    assert st.revoke_admins() == 1
    assert a.c.get("/admin").status_code == 401
    assert TestClient(app).get(f"/join/{admin}").status_code == 403
    with pytest.raises(ValueError, match="no judge 999"):
        st.revoke_judge(999)


def test_sessions_slide_expire_and_end_at_logout(setup):
    app, st, clock, tokens, admin = setup
    j = Client(app, tokens[0])
    clock.t += 3000
    assert j.post("/api/next").status_code == 200  # used: the hour starts again
    clock.t += 3000
    assert j.post("/api/next").status_code == 200
    clock.t += 3601
    assert j.post("/api/next").status_code == 401
    j = Client(app, tokens[0])
    r = j.post("/logout")
    assert r.status_code == 200 and "dmirl_judge=" in r.headers["set-cookie"]
    j.c.cookies.clear()
    j.c.cookies.set("dmirl_judge", "", path="/")
    assert j.post("/api/next").status_code == 401


def test_one_session_per_join_not_one_per_get(setup):
    import sqlalchemy as sa

    app, st, clock, tokens, admin = setup
    c = TestClient(app)
    for _ in range(20):
        assert c.get(f"/join/{tokens[0]}").status_code == 200
    c.get(f"/join/{tokens[1]}")  # another judge's link in the same browser: a new session
    with st.engine.connect() as conn:
        n = conn.execute(sa.text("SELECT count(*) FROM dmirl_sessions")).scalar()
    assert n == 2


def test_status_command_reports_judges_trajectories_and_leases(sqlite_url, capsys):
    st = make_study(sqlite_url, n=3, k=2, tasks_per_judge=3)
    jid, _ = st.add_judge("a")
    st.add_judge("b")
    c = st.try_claim(jid, 0, 2e9, 600)
    st.submit_score(jid, 0, 5.0, "s", 2e9)
    st.try_claim(jid, 1, 2e9 + 1, 600)
    assert c is not None
    st.close()
    assert main(["judge", "status", "--db", sqlite_url, "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["state"] == "open"
    assert info["judges"] == {"total": 2, "done": 0, "in_progress": 1, "not_started": 1,
                              "revoked": 0, "flagged": 0}
    assert info["trajectories_by_scores"] == {"0": 2, "1": 1}
    assert main(["judge", "pause", "--db", sqlite_url]) == 0
    capsys.readouterr()
    assert main(["judge", "status", "--db", sqlite_url]) == 0
    out = capsys.readouterr().out
    assert "paused" in out and "0 scores: 2, 1 scores: 1" in out and "last fit: none" in out


def test_status_shows_icc_and_alpha_with_their_intervals(sqlite_url, capsys):
    from dmirl.judge.results import SUMMARY_KEY
    from dmirl.judge.snapshot import agreement_of, snapshot
    from dmirl.ratings.agreement import format_stat

    st = scored_study(sqlite_url)
    agreement = agreement_of(snapshot(st))
    st.set_state(SUMMARY_KEY, json.dumps({"fit_no": 3, "n_scores": 42, "calibration": "raw",
                                          "agreement": agreement}))
    st.close()
    assert main(["judge", "status", "--db", sqlite_url, "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    m = info["agreement"]["icc_reml"]
    assert m["n_scores"] == 42 and len(m["icc_a1_ci"]) == 2 and len(info["agreement"]["alpha_ci"]) == 2
    assert main(["judge", "status", "--db", sqlite_url]) == 0
    out = capsys.readouterr().out
    lo, hi = m["icc_a1_ci"]
    assert f"ICC(A,1) {format_stat(m['icc_a1'])} [{format_stat(lo)}, {format_stat(hi)}]" in out
    a_lo, a_hi = info["agreement"]["alpha_ci"]
    assert (f"alpha: interval {format_stat(info['agreement']['alpha'])} [{format_stat(a_lo)}, "
            f"{format_stat(a_hi)}]") in out
    assert "agreement (fit #3):" in out and "REML on all 42 scores" in out
