"""API tests of the judge app: every endpoint, every bad input, the security rules.

Run on SQLite and on PostgreSQL (``db_url``). The app gets a fake clock so that
leases and the undo window can be crossed without waiting.
"""

from __future__ import annotations

import csv
import io
import json
import re

import numpy as np
import pytest
from fastapi.testclient import TestClient

from dmirl import io as dio
from dmirl.judge.app import ADMIN_COOKIE, JUDGE_COOKIE, create_app

from .conftest import make_study


class Clock:
    def __init__(self, t=1_000_000.0):
        self.t = t

    def __call__(self):
        return self.t


def _csrf(page_text):
    return re.search(r'"csrf": "([^"]+)"', page_text).group(1)


class Judge:
    """A browser-like client of one judge (its own cookie jar)."""

    def __init__(self, app, token):
        self.c = TestClient(app)
        r = self.c.get(f"/join/{token}")
        assert r.status_code == 200
        self.csrf = _csrf(self.c.get("/judge").text)

    def post(self, path, body=None, csrf=True, **kw):
        headers = {"X-CSRF-Token": self.csrf} if csrf else {}
        headers.update(kw.pop("headers", {}))
        return self.c.post(path, json={} if body is None else body, headers=headers, **kw)

    def next(self):
        r = self.post("/api/next")
        assert r.status_code == 200, r.text
        return r.json()

    def score(self, tid, value, csid):
        return self.post("/api/score", {"task_id": tid, "value": value,
                                        "client_submission_id": csid})


def ext(st, task_id):
    """The trajectory id behind an opaque task id (the browser never sees it)."""
    import sqlalchemy as sa

    from dmirl.judge.schema import claims_log_table as cl
    from dmirl.judge.schema import trajectories_table as t

    with st.reader.connect() as conn:
        return conn.execute(sa.select(t.c.ext_id).join(cl, cl.c.trajectory_id == t.c.id)
                            .where(cl.c.claim_id == task_id)).scalar()


@pytest.fixture
def setup(db_url):
    st = make_study(db_url, n=6, k=2, gold=0, protocol={"max_cant_judge": 1})
    clock = Clock()
    tokens = [st.add_judge(f"judge-{i}")[1] for i in range(3)]
    admin = st.add_admin()
    app = create_app(st, clock=clock, refit=False, rng=0)
    yield app, st, clock, tokens, admin
    st.close()


def test_invitation_sets_httponly_strict_cookie_and_redirects_without_token(setup):
    app, st, clock, tokens, admin = setup
    c = TestClient(app)
    r = c.get(f"/join/{tokens[0]}")
    assert r.status_code == 200
    cookie = r.headers["set-cookie"]
    assert cookie.startswith(JUDGE_COOKIE + "=")
    assert "HttpOnly" in cookie and "samesite=strict" in cookie.lower()
    assert tokens[0] not in cookie  # the cookie is a session id, not the token
    assert r.headers["referrer-policy"] == "no-referrer"
    # the page sends the browser on to a URL without the token
    target = re.search(r'url=([^"]+)"', r.text).group(1)
    assert target == "/judge" and tokens[0] not in target
    page = c.get(target)
    assert page.status_code == 200 and tokens[0] not in page.text
    assert "script-src 'self'" in page.headers["content-security-policy"]
    # every script the page loads is served, as JavaScript
    scripts = re.findall(r'<script src="([^"]+)"', page.text)
    assert {"/static/scale.js", "/static/judge.js"} <= set(scripts)
    for src in scripts:
        r = c.get(src)
        assert r.status_code == 200 and "javascript" in r.headers["content-type"], src


def test_requests_without_a_session_get_401(setup):
    app, *_ = setup
    c = TestClient(app)
    for path in ("/", "/judge", "/image.png", "/static/judge.js", "/admin", "/admin/reward.png",
                 "/admin/api/results", "/admin/export.csv"):
        assert c.get(path).status_code == 401, path
    for path in ("/api/next", "/api/score", "/api/cant-judge", "/api/undo", "/api/consent",
                 "/admin/api/calibration", "/admin/api/judges"):
        r = c.post(path, json={})
        assert r.status_code == 401, path
        assert "session" in r.json()["error"]


def test_unknown_or_forged_tokens_are_refused(setup):
    app, *_ = setup
    c = TestClient(app)
    assert c.get("/join/not-a-token").status_code == 403
    c.cookies.set(JUDGE_COOKIE, "forged-session-id")
    assert c.get("/judge").status_code == 401
    assert c.post("/api/next", json={}, headers={"X-CSRF-Token": "x"}).status_code == 401


def test_judge_token_does_not_open_admin_pages_and_admin_is_not_a_judge(setup):
    app, st, clock, tokens, admin = setup
    j = Judge(app, tokens[0])
    for path in ("/admin", "/admin/reward.png", "/admin/api/results", "/admin/export.csv"):
        assert j.c.get(path).status_code == 403, path
    r = j.post("/admin/api/calibration", {"mode": "zscore"})
    assert r.status_code == 403 and "admin" in r.json()["error"]
    a = TestClient(app)
    a.get(f"/join/{admin}")
    assert a.get("/admin").status_code == 200
    assert a.get("/judge").status_code == 403
    assert ADMIN_COOKIE in a.cookies


def test_missing_or_wrong_csrf_token_is_refused_and_stores_nothing(setup):
    app, st, clock, tokens, admin = setup
    j = Judge(app, tokens[0])
    task = j.next()["task"]
    body = {"task_id": task["task_id"], "value": 5, "client_submission_id": "c1"}
    r = j.post("/api/score", body, csrf=False)
    assert r.status_code == 403 and "CSRF" in r.json()["error"]
    r = j.post("/api/score", body, csrf=False, headers={"X-CSRF-Token": "wrong"})
    assert r.status_code == 403
    other = Judge(app, tokens[1])  # another session's valid token is wrong here
    r = j.post("/api/score", body, csrf=False, headers={"X-CSRF-Token": other.csrf})
    assert r.status_code == 403
    assert st.all_score_rows() == []
    assert j.post("/api/score", body).status_code == 200


def test_score_is_acknowledged_stored_once_and_replayed_on_duplicates(setup):
    app, st, clock, tokens, admin = setup
    j = Judge(app, tokens[0])
    tid = j.next()["task"]["task_id"]
    r1 = j.score(tid, 7.5, "sub-1")
    assert r1.status_code == 200
    ack = r1.json()
    assert ack["task_id"] == tid and ack["value"] == 7.5 and "trajectory_id" not in ack
    r2 = j.score(tid, 7.5, "sub-1")  # double click / retry
    assert r2.status_code == 200 and r2.json() == ack
    assert r2.headers.get("idempotent-replay") == "true"
    rows = st.all_score_rows()
    assert len(rows) == 1 and rows[0].value == 7.5
    # the same id for a different submission is a conflict, not a silent replay
    r3 = j.score(tid, 2.0, "sub-1")
    assert r3.status_code == 409
    # a new id on an already scored trajectory: refused (undo first)
    assert j.score(tid, 3.0, "sub-2").status_code == 409
    assert len(st.all_score_rows()) == 1


@pytest.mark.parametrize("value, status, words", [
    (10.5, 422, "outside"), (-1, 422, "outside"), (2.25, 422, "step"), ("5", 422, "number"),
    (True, 422, "number"), (None, 422, "number")])
def test_out_of_scale_scores_get_422_and_change_nothing(setup, value, status, words):
    app, st, clock, tokens, admin = setup
    j = Judge(app, tokens[0])
    tid = j.next()["task"]["task_id"]
    r = j.score(tid, value, "bad")
    assert r.status_code == status and words in r.json()["error"]
    assert st.all_score_rows() == []
    assert j.next()["task"]["task_id"] == tid  # the claim is still there


def test_nan_in_the_body_is_refused(setup):
    app, st, clock, tokens, admin = setup
    j = Judge(app, tokens[0])
    tid = j.next()["task"]["task_id"]
    r = j.c.post("/api/score", content=f'{{"task_id": "{tid}", "value": NaN, '
                                        '"client_submission_id": "n"}',
                 headers={"X-CSRF-Token": j.csrf, "Content-Type": "application/json"})
    assert r.status_code == 400 and "NaN" in r.json()["error"]  # not JSON: refused unparsed
    assert st.all_score_rows() == []


def test_unknown_unclaimed_and_expired_trajectories(setup):
    app, st, clock, tokens, admin = setup
    a, b = Judge(app, tokens[0]), Judge(app, tokens[1])
    ta = a.next()["task"]["task_id"]
    r = a.score("no-such-id", 5, "u1")
    assert r.status_code == 404 and "no such task" in r.json()["error"]
    # b never claimed a's trajectory: a judge scores only its own claims
    tb = b.next()["task"]["task_id"]
    assert tb != ta
    r = b.score(ta, 5, "u2")
    assert r.status_code == 404 and "no such task of yours" in r.json()["error"]
    # a's lease runs out; its slot returns to the pool
    clock.t += 601
    r = a.score(ta, 5, "u3")
    assert r.status_code == 410 and "expired" in r.json()["error"]
    assert st.all_score_rows() == []


def test_expired_claim_goes_back_to_the_pool(db_url):
    st = make_study(db_url, n=1, k=1)
    clock = Clock()
    t1, t2 = st.add_judge("a")[1], st.add_judge("b")[1]
    app = create_app(st, clock=clock, refit=False)
    a, b = Judge(app, t1), Judge(app, t2)
    tid = a.next()["task"]["task_id"]
    assert b.next()["state"] == "empty"  # the only slot is held
    clock.t += 601
    tb = b.next()["task"]["task_id"]
    assert ext(st, tb) == ext(st, tid) and tb != tid  # the same walk, a new claim
    assert b.score(tb, 4, "b1").status_code == 200
    assert a.score(tid, 4, "a1").status_code == 410
    st.close()


@pytest.mark.parametrize("kind", ["oversized", "malformed", "not-object", "content-type",
                                  "bad-length"])
def test_bad_bodies_get_4xx(setup, kind):
    app, st, clock, tokens, admin = setup
    j = Judge(app, tokens[0])
    tid = j.next()["task"]["task_id"]
    h = {"X-CSRF-Token": j.csrf, "Content-Type": "application/json"}
    if kind == "oversized":
        body = json.dumps({"task_id": tid, "value": 5, "client_submission_id": "x",
                           "pad": "x" * 10000})
        r, want = j.c.post("/api/score", content=body, headers=h), 413
    elif kind == "malformed":
        r, want = j.c.post("/api/score", content='{"value": 5,', headers=h), 400
    elif kind == "not-object":
        r, want = j.c.post("/api/score", content="[1, 2]", headers=h), 400
    elif kind == "content-type":
        r, want = j.c.post("/api/score", content="value=5",
                           headers={**h, "Content-Type": "application/x-www-form-urlencoded"}), 415
    else:
        r, want = j.c.post("/api/score", content="{}", headers={**h, "Content-Length": "zz"}), 400
    assert r.status_code == want, r.text
    assert r.json()["ok"] is False and r.json()["error"]
    assert st.all_score_rows() == []


def test_bad_client_submission_ids_are_refused(setup):
    app, st, clock, tokens, admin = setup
    j = Judge(app, tokens[0])
    tid = j.next()["task"]["task_id"]
    for csid in ("", "x" * 101, "has space", 17, None):
        r = j.score(tid, 5, csid)
        assert r.status_code == 422 and "client_submission_id" in r.json()["error"]


def test_undo_is_an_audit_row_and_the_trajectory_comes_back(setup):
    app, st, clock, tokens, admin = setup
    j = Judge(app, tokens[0])
    tid = j.next()["task"]["task_id"]
    assert j.score(tid, 6, "s1").status_code == 200
    nxt = j.next()["task"]["task_id"]
    assert nxt != tid
    clock.t += 5
    r = j.post("/api/undo", {"client_submission_id": "u1"})
    assert r.status_code == 200 and r.json()["undone"] == "score"
    again = r.json()["task_id"]
    assert ext(st, again) == ext(st, tid) and "trajectory_id" not in r.json()
    # the score row stays (append-only), but it is no longer effective
    assert len(st.all_score_rows()) == 1 and st.effective_scores() == []
    assert j.next()["task"]["task_id"] == again  # asked again
    assert j.post("/api/undo", {"client_submission_id": "u2"}).status_code == 409
    assert j.score(again, 8, "s2").status_code == 200
    eff = st.effective_scores()
    assert [(r.ext_id, r.value) for r in eff] == [(ext(st, tid), 8.0)]
    assert len(st.all_score_rows()) == 2
    # too late
    clock.t += 31
    r = j.post("/api/undo", {"client_submission_id": "u3"})
    assert r.status_code == 409 and "too late" in r.json()["error"]
    # replaying an undo returns the original acknowledgement
    r = j.post("/api/undo", {"client_submission_id": "u1"})
    assert r.status_code == 200 and r.json()["undone_id"] == 1


def test_cant_judge_is_its_own_record_and_frees_the_slot(db_url):
    st = make_study(db_url, n=1, k=1, protocol={"max_cant_judge": 1})
    t1, t2 = st.add_judge("a")[1], st.add_judge("b")[1]
    app = create_app(st, clock=Clock(), refit=False)
    a, b = Judge(app, t1), Judge(app, t2)
    tid = a.next()["task"]["task_id"]
    r = a.post("/api/cant-judge", {"task_id": tid, "client_submission_id": "c1"})
    assert r.status_code == 200 and r.json()["kind"] == "cant_judge"
    assert st.all_score_rows() == []
    assert [c.ext_id for c in st.effective_cant_judge()] == [ext(st, tid)]
    assert a.next()["state"] in ("done", "empty")  # never handed back to a
    tb = b.next()["task"]["task_id"]
    assert ext(st, tb) == ext(st, tid)
    assert b.score(tb, 3, "b1").status_code == 200
    st.close()


def test_every_trajectory_is_scored_by_exactly_k_judges(db_url):
    st = make_study(db_url, n=7, k=2)
    tokens = [st.add_judge(f"j{i}")[1] for i in range(3)]
    app = create_app(st, clock=Clock(), refit=False, rng=1)
    judges = [Judge(app, t) for t in tokens]
    seen = {i: set() for i in range(3)}
    for _ in range(20):
        for i, j in enumerate(judges):
            d = j.next()
            if d["state"] != "task":
                continue
            tid = d["task"]["task_id"]
            assert tid not in seen[i]  # a judge never gets a trajectory twice
            seen[i].add(tid)
            assert j.score(tid, 5, f"{i}-{tid}").status_code == 200
    counts = {}
    for r in st.effective_scores():
        counts[r.ext_id] = counts.get(r.ext_id, 0) + 1
    assert sorted(counts.values()) == [2] * 7
    assert all(j.next()["state"] in ("done", "empty") for j in judges)
    st.close()


def test_progress_and_completion_code(db_url):
    st = make_study(db_url, n=2, k=1, completion_code="DONE-42", tasks_per_judge=2)
    token = st.add_judge("a")[1]
    app = create_app(st, clock=Clock(), refit=False)
    j = Judge(app, token)
    d = j.next()
    assert d["progress"] == {"done": 0, "total": 2, "cant_judge": 0, "cant_judge_max": 0}
    j.score(d["task"]["task_id"], 1, "a")
    d = j.next()
    assert d["progress"]["done"] == 1
    j.score(d["task"]["task_id"], 1, "b")
    d = j.next()
    assert d["state"] == "done" and d["completion_code"] == "DONE-42"
    st.close()


def test_consent_is_asked_once_and_prolific_params_are_stored(db_url):
    st = make_study(db_url, n=2, k=1, consent_text="I agree <b>not</b> bold")
    jid, token = st.add_judge("a")
    app = create_app(st, clock=Clock(), refit=False)
    c = TestClient(app)
    c.get(f"/join/{token}?PROLIFIC_PID=abc123&STUDY_ID=s9&OTHER=zz")
    page = c.get("/judge").text
    assert "I agree &lt;b&gt;not&lt;/b&gt; bold" in page
    csrf = _csrf(page)
    h = {"X-CSRF-Token": csrf}
    r = c.post("/api/next", json={}, headers=h)
    assert r.status_code == 403 and "consent" in r.json()["error"]
    assert c.post("/api/consent", json={"agree": False}, headers=h).status_code == 422
    assert c.post("/api/consent", json={"agree": True}, headers=h).status_code == 200
    assert c.post("/api/next", json={}, headers=h).json()["state"] == "task"
    j = st.judge(jid)
    assert json.loads(j.params) == {"PROLIFIC_PID": "abc123", "STUDY_ID": "s9"}
    assert j.consent_at is not None
    assert '"consent_required": false' in c.get("/judge").text
    st.add_judge("b")  # has not opened the link yet
    table = {r["name"]: r["consent"] for r in app.state.refitter.judge_table()}
    assert table == {"a": True, "b": False}
    st.close()


def test_script_in_a_judge_name_comes_back_escaped(setup):
    app, st, clock, tokens, admin = setup
    evil = '<script>alert("x")</script>'
    jid, tok = st.add_judge(evil)
    j = Judge(app, tok)
    page = j.c.get("/judge").text
    assert evil not in page and "&lt;script&gt;alert(" in page
    a = TestClient(app)
    a.get(f"/join/{admin}")
    html = a.get("/admin").text
    assert evil not in html and "&lt;script&gt;alert(" in html
    # a name typed into the admin's invite form, too
    csrf = _csrf(html)
    r = a.post("/admin/api/judges", json={"name": "<img src=x onerror=alert(1)>"},
               headers={"X-CSRF-Token": csrf})
    assert r.status_code == 200 and "/join/" in r.json()["link"]
    html = a.get("/admin").text
    assert "<img src=x" not in html and "&lt;img src=x onerror=alert(1)&gt;" in html
    # the JSON the page's script reads is data, rendered with textContent
    assert a.get("/admin/api/results").json()["judges"][-1]["name"].startswith("<img")


def test_admin_endpoints(setup):
    app, st, clock, tokens, admin = setup
    j = Judge(app, tokens[0])
    for i in range(3):
        d = j.next()
        j.score(d["task"]["task_id"], float(i + 1), f"s{i}")
    a = TestClient(app)
    a.get(f"/join/{admin}")
    html = a.get("/admin")
    assert html.status_code == 200
    csrf = _csrf(html.text)
    app.state.refitter.refit_now()
    res = a.get("/admin/api/results").json()
    assert res["results"]["fit_no"] == 1 and res["results"]["n_scores"] == 3
    assert res["judges"][0]["n_scores"] == 3
    assert res["judges"][0]["consent"] is None  # the study asks for none: "not asked"
    png = a.get("/admin/reward.png")
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
    h = {"X-CSRF-Token": csrf}
    assert a.post("/admin/api/calibration", json={"mode": "bogus"}, headers=h).status_code == 422
    assert a.post("/admin/api/calibration", json={"mode": "zscore"}).status_code == 403
    assert a.post("/admin/api/calibration", json={"mode": "zscore"}, headers=h).status_code == 200
    assert app.state.refitter.refit_now()  # a new calibration is a new fit
    assert a.get("/admin/api/results").json()["results"]["calibration"] == "zscore"
    assert a.post("/admin/api/judges", json={"name": ""}, headers=h).status_code == 422
    r = a.post("/admin/api/judges", json={"name": "new"}, headers=h)
    new_token = r.json()["link"].rsplit("/", 1)[1]
    assert Judge(app, new_token).next()["state"] == "task"
    exp = a.get("/admin/export.csv")
    rows = list(csv.DictReader(io.StringIO(exp.text)))
    assert [float(r["score"]) for r in rows] == [1.0, 2.0, 3.0]


def test_image_and_static_files_need_a_session(setup):
    app, st, clock, tokens, admin = setup
    j = Judge(app, tokens[0])
    img = j.c.get("/image.png")
    assert img.status_code == 200 and img.content[:4] == b"\x89PNG"
    assert "getRandomValues" in j.c.get("/static/judge.js").text
    assert j.c.get("/static/../storage.py").status_code in (404, 401)
    assert j.c.get("/static/nothing.js").status_code == 404


def test_labelled_points_scale_accepts_only_its_points(db_url):
    st = make_study(db_url, n=2, k=1, scale="likert5")
    token = st.add_judge("a")[1]
    app = create_app(st, clock=Clock(), refit=False)
    j = Judge(app, token)
    page = j.c.get("/judge").text
    assert "very good" in page and 'type="radio"' in page
    tid = j.next()["task"]["task_id"]
    r = j.score(tid, 3.5, "x")
    assert r.status_code == 422 and "points" in r.json()["error"]
    assert j.score(tid, 4, "y").status_code == 200
    st.close()


def test_gold_items_are_mixed_in_once_per_judge(db_url):
    st = make_study(db_url, n=4, k=1, gold=2)
    tokens = [st.add_judge(f"j{i}")[1] for i in range(2)]
    app = create_app(st, clock=Clock(), refit=False, rng=3)
    for i, tok in enumerate(tokens):
        j = Judge(app, tok)
        got = []
        while (d := j.next())["state"] == "task":
            got.append(d["task"]["task_id"])
            j.score(d["task"]["task_id"], 5, f"{i}-{len(got)}")
        assert sorted(ext(st, g) for g in got if ext(st, g).startswith("g")) == ["g000", "g001"]
    rows = st.effective_scores()
    gold_rows = [r for r in rows if r.gold_score is not None]
    assert len(gold_rows) == 4  # each gold item by each judge
    ordinary = [r.ext_id for r in rows if r.gold_score is None]
    assert sorted(ordinary) == sorted(set(ordinary)) and len(ordinary) == 4  # k = 1
    st.close()


def test_selection_strategy_hook_orders_the_assignment(db_url):
    st = make_study(db_url, n=5, k=1)
    token = st.add_judge("a")[1]
    calls = []

    class LargestFirstFeature:
        def select(self, pool, scored, model, b, rng):
            calls.append((pool.shape, scored.shape, b))
            order = [i for i in np.argsort(-pool[:, 0]) if i not in set(scored.tolist())]
            return np.array(order[:b])

    app = create_app(st, clock=Clock(), refit=False, strategy=LargestFirstFeature())
    study = app.state.study
    j = Judge(app, token)
    order = []
    while (d := j.next())["state"] == "task":
        order.append(d["task"]["task_id"])
        j.score(order[-1], 5, f"s{len(order)}")
    psi0 = {e: study.psi[i, 0] for i, e in enumerate(study.ext_ids)}
    order = [ext(st, t) for t in order]
    assert order == sorted(order, key=lambda e: -psi0[e])
    assert calls[0][:2] == ((5, study.psi.shape[1]), (0,))
    assert calls[1][:2] == ((5, study.psi.shape[1]), (1,))  # 4 claimable + 1 scored
    st.close()


def test_export_is_read_by_dmirl_learn_unchanged(sqlite_url, tmp_path):
    from dmirl.cli import main

    st = make_study(sqlite_url, n=4, k=1)
    token = st.add_judge("a")[1]
    app = create_app(st, clock=Clock(), refit=False)
    j = Judge(app, token)
    vals = []
    while (d := j.next())["state"] == "task":
        vals.append(float(len(vals)))
        j.score(d["task"]["task_id"], vals[-1], f"s{len(vals)}")
    d = j.next()
    st.close()
    out = tmp_path / "scores.csv"
    assert main(["judge", "export", "--db", sqlite_url, "--out", str(out), "--trajectories",
                 str(tmp_path / "t.csv"), "--features", str(tmp_path / "phi.npy")]) == 0
    trajs, ids = dio.read_trajectories(tmp_path / "t.csv")
    rows, scores, unscored = dio.read_scores(out, ids)
    assert sorted(scores.tolist()) == vals and not unscored
    assert (tmp_path / "scores.cant_judge.csv").exists()
    assert main(["learn", "--trajectories", str(tmp_path / "t.csv"), "--scores", str(out),
                 "--features", str(tmp_path / "phi.npy"), "--gamma", "0.9",
                 "--out", str(tmp_path / "learn")]) == 0
    assert (tmp_path / "learn" / "weights.csv").exists()


def test_undo_of_cant_judge_gives_the_trajectory_back(setup):
    app, st, clock, tokens, admin = setup
    j = Judge(app, tokens[0])
    tid = j.next()["task"]["task_id"]
    assert j.post("/api/cant-judge", {"task_id": tid,
                                      "client_submission_id": "c1"}).status_code == 200
    assert ext(st, j.next()["task"]["task_id"]) != ext(st, tid)
    r = j.post("/api/undo", {"client_submission_id": "u1"})
    assert r.status_code == 200 and r.json()["undone"] == "cant_judge"
    assert st.effective_cant_judge() == [] and len(st.effective_scores()) == 0
    again = j.next()["task"]["task_id"]
    assert ext(st, again) == ext(st, tid) and again == r.json()["task_id"]
    assert j.score(again, 5, "s1").status_code == 200


def test_active_strategies_plug_into_the_assignment(db_url):
    active = pytest.importorskip("dmirl.active")
    st = make_study(db_url, n=6, k=1)
    token = st.add_judge("a")[1]
    app = create_app(st, clock=Clock(), refit=False, strategy=active.DOptimal(), rng=0)
    study = app.state.study
    j = Judge(app, token)
    got = []
    while (d := j.next())["state"] == "task":
        got.append(d["task"]["task_id"])
        j.score(got[-1], 5, f"s{len(got)}")
    # the same greedy D-optimal order computed directly
    want, scored = [], []
    for _ in range(6):
        if len(scored) == 6:
            break
        pick = active.DOptimal().select(study.psi, np.array(scored, dtype=np.int64), None, 1,
                                        np.random.default_rng(0))
        scored.append(int(pick[0]))
        want.append(study.ext_ids[int(pick[0])])
    assert [ext(st, t) for t in got[:5]] == want[:5]
    st.close()
