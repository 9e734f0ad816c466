"""The study protocol: instructions, example and practice walks, qualification, the minimum
viewing time, the "can't judge" cap, gold flags, the exit question, opaque task ids and the
open study link; on SQLite and PostgreSQL where storage is involved."""

from __future__ import annotations

import csv
import io
import json
import re
import threading

import pytest
from fastapi.testclient import TestClient

from dmirl.judge.app import create_app
from dmirl.judge.markdown import render_markdown
from dmirl.judge.participants import participant_rows
from dmirl.judge.protocol import (
    Protocol,
    cant_judge_cap,
    check_http_url,
    completion_link,
    default_instructions,
    gold_misses,
    parse_qualify,
    qualifies,
    spread_items,
)
from dmirl.judge.protocol_store import ProtocolRecords
from dmirl.judge.scale import parse_scale
from dmirl.judge.storage import Storage, hash_token

from .conftest import make_study

TASK_ID = re.compile(r"^[A-Za-z0-9_\-]{24}$")


class Clock:
    def __init__(self, t=1000.0):
        self.t = t

    def __call__(self):
        return self.t


class Judge:
    """A judge's browser session (TestClient) that keeps every /api/* reply it saw."""

    def __init__(self, app, url):
        self.c = TestClient(app)
        r = self.c.get(url)
        assert r.status_code == 200, r.text
        self.join_page = r.text
        page = self.c.get("/judge")
        assert page.status_code == 200, page.text
        self.page = page.text
        self.csrf = re.search(r'"csrf": "([^"]+)"', page.text).group(1)
        self.replies = []

    def post(self, path, body=None):
        r = self.c.post(path, json=body or {}, headers={"X-CSRF-Token": self.csrf})
        self.replies.append(r.text)
        return r

    def next(self):
        r = self.post("/api/next")
        assert r.status_code == 200, r.text
        return r.json()

    def score(self, task_id, value, csid):
        return self.post("/api/score", {"task_id": task_id, "value": value,
                                        "client_submission_id": csid})

    def cant(self, task_id, csid):
        return self.post("/api/cant-judge", {"task_id": task_id, "client_submission_id": csid})


def _study(db, *, practice=(), anchors=(), **options):
    """make_study plus example and practice walks (reference scores as given)."""
    st = make_study(db, **options)
    rec = ProtocolRecords(st)
    seqs = [[0, 1, 2, 12, 22], [5, 6, 7, 8], [40, 41, 51, 61], [70, 71, 72]]
    rec.add_protocol_items("anchor", [seqs[i % 4] for i in range(len(anchors))], anchors)
    rec.add_protocol_items("practice", [seqs[i % 4] for i in range(len(practice))], practice)
    return st


# ------------------------------------------------------------------- pure rules
def test_cant_judge_cap_is_a_fifth_of_the_share_rounded_down_unless_given():
    assert [cant_judge_cap(q) for q in (1, 4, 5, 9, 10, 14)] == [0, 0, 1, 1, 2, 2]
    assert cant_judge_cap(10, 3) == 3 and cant_judge_cap(10, 99) == 10
    assert cant_judge_cap(10, 0) == 0


def test_qualification_and_gold_misses_count_within_the_tolerance():
    answers = [(5.0, 5.5), (2.0, 8.0), (9.0, 8.0)]
    assert qualifies(answers, 1.0, 2) and not qualifies(answers, 0.5, 2)
    assert gold_misses(answers, 1.0) == 1 and gold_misses(answers, 0.4) == 3
    sc = parse_scale("0:10:0.5")
    p = Protocol.from_config({"gold_max_miss": 1, "gold_tolerance": 1.0}, sc)
    assert not p.flagged(answers[:2]) and p.flagged(answers + [(0, 9)])
    assert Protocol.from_config({}, sc).gold_tolerance == pytest.approx(2.0)  # 20% of 0-10
    assert parse_qualify("1.5:2") == (1.5, 2)
    for bad in ("1.5", "x:2", "1:0", "-1:2"):
        with pytest.raises(ValueError, match="--qualify"):
            parse_qualify(bad)


def test_completion_url_must_be_http_and_gets_the_code():
    assert completion_link("https://app.prolific.com/submissions/complete?cc={code}",
                           "AB 12") == "https://app.prolific.com/submissions/complete?cc=AB%2012"
    assert completion_link(None, "X") is None and completion_link("https://a/{code}", None) is None
    assert check_http_url("http://x.org/a", "--completion-url")
    for bad in ("javascript:alert(1)", "//x.org", "ftp://x", "https:// x", "data:text/html,x"):
        with pytest.raises(ValueError, match="--completion-url"):
            check_http_url(bad, "--completion-url")


def test_spread_items_pick_low_to_high_across_the_scale():
    refs = [0.0, 0.5, 1.0, 2.0, 5.0, 5.5, 8.0, 9.5, 10.0]
    idx = spread_items(refs, 3, 0.0, 10.0)
    assert [refs[i] for i in idx] == [2.0, 5.0, 8.0]
    more = spread_items(refs, 3, 0.0, 10.0, exclude=idx)
    assert not set(more) & set(idx)


def test_markdown_escapes_html_and_allows_only_http_links():
    html = render_markdown("# Title <b>x</b>\n\nA **bold** *em* `<i>` "
                           "[ok](https://e.org/a_b_c) [no](javascript:alert(1)) "
                           "<script>alert(1)</script> <img src=x onerror=alert(1)>\n\n"
                           "- one\n- two\n\n1. first\n2. second")
    assert "<script>" not in html and "<img" not in html and "<b>" not in html
    assert "&lt;script&gt;" in html and "&lt;b&gt;x&lt;/b&gt;" in html
    assert '<a href="https://e.org/a_b_c" target="_blank" rel="noopener noreferrer">ok</a>' in html
    assert "javascript" not in html.split("</a>")[-1].split("no")[0] and 'href="javascript' not in html
    assert "<h2>Title" in html and "<strong>bold</strong>" in html and "<em>em</em>" in html
    assert "<code>&lt;i&gt;</code>" in html
    assert "<ul><li>one</li><li>two</li></ul>" in html
    assert "<ol><li>first</li><li>second</li></ol>" in html


def test_default_instructions_say_what_a_good_walk_is_and_what_cant_judge_means():
    text = default_instructions(parse_scale("0:10:0.5"), "yell-road")
    assert "Roads" in text and "trees" in text and "Can't judge" in text
    assert "0** (a very bad walk) to **10**" in text


# ------------------------------------------------------------- practice first
def test_practice_walks_come_first_with_feedback_and_are_never_scores(db_url):
    st = _study(db_url, n=4, k=1, practice=[2.0, 8.0], anchors=[1.0, 5.0, 9.0],
                tasks_per_judge=2, min_view=0.0)
    token = st.add_judge("a")[1]
    app = create_app(st, clock=Clock(), refit=False)
    j = Judge(app, f"/join/{token}")
    boot = json.loads(re.search(r'id="boot">(.*?)</script>', j.page).group(1))
    assert [a["reference"] for a in boot["anchors"]] == [1.0, 5.0, 9.0]
    assert boot["instructions_first"] is True and "What makes a good walk" in j.page
    d = j.next()
    assert d["state"] == "practice" and TASK_ID.match(d["task"]["task_id"])
    assert d["task"]["cells"][:2] == [[0, 0], [0, 1]]
    r = j.score(d["task"]["task_id"], 6.0, "p1")
    assert r.status_code == 200
    assert r.json()["reference"] == 2.0 and r.json()["value"] == 6.0
    assert j.score(d["task"]["task_id"], 6.0, "p1").json() == r.json()  # a retry replays
    assert j.score(d["task"]["task_id"], 3.0, "p1b").status_code == 409  # answered once
    assert j.cant(j.next()["task"]["task_id"], "pc").status_code == 422  # practice: a score
    d2 = j.next()
    assert d2["state"] == "practice" and d2["task"]["task_id"] != d["task"]["task_id"]
    assert j.score(d2["task"]["task_id"], 8.0, "p2").json()["reference"] == 8.0
    d3 = j.next()
    assert d3["state"] == "task" and TASK_ID.match(d3["task"]["task_id"])
    assert st.all_score_rows() == [] and st.effective_cant_judge() == []
    assert [(a.value, a.reference) for a in ProtocolRecords(st).practice_answers()] == [
        (6.0, 2.0), (8.0, 8.0)]
    page = j.c.get("/judge").text
    assert '"instructions_first": false' in page
    st.close()


@pytest.mark.parametrize("answers, passed", [((9.0, 9.0, 2.0), False), ((2.5, 9.0, 5.0), True)])
def test_qualification_fails_or_passes_on_the_practice_answers(db_url, answers, passed):
    st = _study(db_url, n=4, k=1, practice=[2.0, 8.0, 5.0], tasks_per_judge=2,
                min_view=0.0, completion_code="REAL",
                protocol={"qualify_tol": 1.0, "qualify_min": 2, "fail_code": "FAIL9",
                          "completion_url": "https://example.org/done?cc={code}"})
    jid, token = st.add_judge("a")
    app = create_app(st, clock=Clock(), refit=False)
    j = Judge(app, f"/join/{token}")
    for i, v in enumerate(answers):
        d = j.next()
        assert d["state"] == "practice"
        assert j.score(d["task"]["task_id"], v, f"p{i}").status_code == 200
    d = j.next()
    if passed:
        assert d["state"] == "task"
        assert participant_rows(st)[0]["qualification"] == "passed"
        return st.close()
    assert d["state"] == "failed" and d["task"] is None
    assert d["completion_code"] == "FAIL9"
    assert d["completion_url"] == "https://example.org/done?cc=FAIL9"
    assert j.next()["state"] == "failed"  # for good: no real tasks, ever
    assert ProtocolRecords(st).judge_protocol(jid).qualified is False
    assert participant_rows(st)[0]["qualification"] == "failed"
    with st.reader.connect() as conn:  # never handed a real walk
        assert conn.exec_driver_sql("SELECT count(*) FROM dmirl_claims").scalar() == 0
    st.close()


# --------------------------------------------------------- min view, can't judge
def test_a_score_sooner_than_min_view_is_refused_and_accepted_after(db_url):
    st = _study(db_url, n=3, k=1, practice=[5.0], tasks_per_judge=2, min_view=2.0)
    token = st.add_judge("a")[1]
    clock = Clock()
    app = create_app(st, clock=clock, refit=False)
    j = Judge(app, f"/join/{token}")
    for d in (j.next(), None):
        if d is None:
            d = j.next()
            assert d["state"] == "task"
        clock.t += 1.0
        r = j.score(d["task"]["task_id"], 5.0, f"early-{d['state']}")
        assert r.status_code == 425 and "watch the walk first" in r.json()["error"]
        clock.t += 1.5
        assert j.score(d["task"]["task_id"], 5.0, f"late-{d['state']}").status_code == 200
    assert len(st.all_score_rows()) == 1  # the early real score stored nothing
    st.close()


def test_cant_judge_beyond_the_cap_is_refused_and_s_spam_earns_no_code(db_url):
    st = make_study(db_url, n=12, k=1, tasks_per_judge=10, completion_code="CODE")
    token = st.add_judge("spammer")[1]
    app = create_app(st, clock=Clock(), refit=False)
    j = Judge(app, f"/join/{token}")
    refused = 0
    for i in range(12):
        d = j.next()
        assert d["state"] == "task" and d["completion_code"] is None
        r = j.cant(d["task"]["task_id"], f"c{i}")
        if r.status_code == 422:
            refused += 1
            assert "can't judge" in r.json()["error"]
    d = j.next()
    assert d["progress"]["cant_judge"] == 2 and d["progress"]["cant_judge_max"] == 2
    assert d["progress"]["done"] == 2 and refused == 10
    assert d["state"] == "task" and d["completion_code"] is None
    assert len(st.effective_cant_judge()) == 2
    # scoring the rest of the share earns the code
    for i in range(8):
        assert j.score(j.next()["task"]["task_id"], 5.0, f"s{i}").status_code == 200
    d = j.next()
    assert d["state"] == "done" and d["completion_code"] == "CODE"
    st.close()


def test_a_retried_cant_judge_at_the_cap_is_replayed_not_refused(db_url):
    st = make_study(db_url, n=6, k=1, tasks_per_judge=5)  # cap 1
    token = st.add_judge("a")[1]
    j = Judge(create_app(st, clock=Clock(), refit=False), f"/join/{token}")
    tid = j.next()["task"]["task_id"]
    first = j.cant(tid, "c1")
    assert first.status_code == 200
    again = j.cant(tid, "c1")
    assert again.status_code == 200 and again.json() == first.json()
    assert j.cant(j.next()["task"]["task_id"], "c2").status_code == 422
    st.close()


# ----------------------------------------------------------- gold stays secret
def test_no_api_reply_names_gold_or_a_trajectory(db_url):
    st = _study(db_url, n=6, k=1, gold=3, practice=[3.0], tasks_per_judge=8, min_view=0.0,
                gold_rate=0.5, protocol={"max_cant_judge": 2, "exit_question": "Any comments?"})
    token = st.add_judge("a")[1]
    app = create_app(st, clock=Clock(), refit=False, rng=0)
    j = Judge(app, f"/join/{token}")
    ids = set()
    for i in range(20):
        d = j.next()
        if d["state"] not in ("task", "practice"):
            break
        ids.add(d["task"]["task_id"])
        if i % 4 == 3 and d["state"] == "task":
            j.cant(d["task"]["task_id"], f"c{i}")
        else:
            j.score(d["task"]["task_id"], 4.0, f"s{i}")
        if i == 5:
            j.post("/api/undo", {"client_submission_id": "u"})
    j.post("/api/exit", {"answer": "fine"})
    assert len(st.effective_scores()) >= 3 and any(
        r.gold_score is not None for r in st.effective_scores())
    ext_ids = set(st.trajectories()[0])
    assert all(TASK_ID.match(t) for t in ids)
    for text in j.replies:
        assert "gold" not in text.lower(), text
        assert "trajectory" not in text.lower(), text
        assert not any(f'"{e}"' in text for e in ext_ids), text
    st.close()


def test_gold_misses_flag_the_judge_and_gold_block_stops_their_tasks(db_url):
    st = make_study(db_url, n=6, k=1, gold=2, gold_rate=1.0, tasks_per_judge=6,
                    protocol={"gold_tolerance": 0.5, "gold_max_miss": 1, "gold_block": True,
                              "fail_code": "BLOCKED"})
    # make_study's gold references are 10/3 and 20/3 on 0-10
    token = st.add_judge("careless")[1]
    j = Judge(create_app(st, clock=Clock(), refit=False, rng=0), f"/join/{token}")
    for i in range(2):
        d = j.next()
        assert d["state"] == "task"
        assert j.score(d["task"]["task_id"], 10.0, f"g{i}").status_code == 200
    d = j.next()
    assert d["state"] == "failed" and d["completion_code"] == "BLOCKED"
    row = participant_rows(st)[0]
    assert row["flagged"] and row["gold_misses"] == 2
    buf = io.StringIO()
    from dmirl.judge.export import write_scores_csv

    write_scores_csv(buf, st)
    rows = list(csv.DictReader(io.StringIO(buf.getvalue())))
    assert rows and all(r["flagged"] == "1" for r in rows)
    st.close()


# -------------------------------------------------------------- exit question
def test_the_exit_question_is_answered_once_after_the_share_and_exported(db_url):
    st = make_study(db_url, n=3, k=1, tasks_per_judge=1, min_view=0.0,
                    protocol={"exit_question": "Was anything unclear?"})
    jid, token = st.add_judge("a")
    j = Judge(create_app(st, clock=Clock(), refit=False), f"/join/{token}")
    d = j.next()
    assert j.post("/api/exit", {"answer": "too early"}).status_code == 409
    j.score(d["task"]["task_id"], 3.0, "s")
    d = j.next()
    assert d["state"] == "done" and d["exit_question"] == "Was anything unclear?"
    r = j.post("/api/exit", {"answer": "  the <b>arrows</b>  "})
    assert r.status_code == 200 and r.json()["stored"] is True
    assert j.post("/api/exit", {"answer": "changed"}).json()["stored"] is False
    assert "exit_question" not in j.next()
    assert j.post("/api/exit", {"answer": "x" * 1001}).status_code == 422
    assert ProtocolRecords(st).judge_protocol(jid).exit_answer == "the <b>arrows</b>"
    from dmirl.judge.export import write_scores_csv

    buf = io.StringIO()
    write_scores_csv(buf, st)
    assert list(csv.DictReader(io.StringIO(buf.getvalue())))[0]["exit_answer"] == \
        "the <b>arrows</b>"
    st.close()


# ------------------------------------------------------------------ open link
def _open_study(db, **protocol):
    st = make_study(db, n=6, k=1, tasks_per_judge=2)
    token = "open-" + "x" * 20
    st.set_config("open_link", hash_token(token))
    for k, v in protocol.items():
        st.set_config(k, v)
    return st, token


def test_two_pids_are_two_judges_and_the_same_pid_resumes(db_url):
    st, token = _open_study(db_url, max_judges=3, full_code="FULL1")
    app = create_app(st, clock=Clock(), refit=False)
    q = "?PROLIFIC_PID={}&STUDY_ID=st1&SESSION_ID={}"
    a = Judge(app, f"/study/{token}" + q.format("pidA", "sess1"))
    b = Judge(app, f"/study/{token}" + q.format("pidB", "sess2"))
    ta, tb = a.next()["task"]["task_id"], b.next()["task"]["task_id"]
    assert ta != tb
    judges = st.judges()
    assert len(judges) == 2
    assert json.loads(judges[0].params) == {"PROLIFIC_PID": "pidA", "STUDY_ID": "st1",
                                            "SESSION_ID": "sess1"}
    # A comes back in another browser: the same judge, the same claim, a new session
    a2 = Judge(app, f"/study/{token}" + q.format("pidA", "sess3"))
    assert a2.next()["task"]["task_id"] == ta and len(st.judges()) == 2
    assert json.loads(st.judge(judges[0].id).params)["SESSION_ID"] == "sess3"
    # an unfilled placeholder is no id: an anonymous participant, a judge of their own
    c = Judge(app, f"/study/{token}?PROLIFIC_PID={{{{%PROLIFIC_PID%}}}}")
    assert c.next()["state"] == "task" and len(st.judges()) == 3
    assert st.judges()[2].name.startswith("anonymous")
    # the same browser opening the link again keeps its judge
    c.c.get(f"/study/{token}")
    assert len(st.judges()) == 3
    # the study is full now
    full = TestClient(app).get(f"/study/{token}" + q.format("pidD", "s"))
    assert full.status_code == 200 and "The study is full" in full.text and "FULL1" in full.text
    assert "dmirl_judge" not in full.cookies and len(st.judges()) == 3
    rows = participant_rows(st)
    assert [r["PROLIFIC_PID"] for r in rows] == ["pidA", "pidB", ""]
    # a wrong token opens nothing
    assert TestClient(app).get("/study/" + "y" * 25).status_code == 403
    st.close()


def test_the_last_seat_goes_to_one_participant_only(db_url):
    st, _ = _open_study(db_url)
    rec = ProtocolRecords(st)
    got, errors = [], []

    def join(i):
        try:
            got.append(rec.open_seat(f"pid:{i % 6}", f"p{i}", {}, 4, 1000.0))
        except Exception as exc:  # noqa: BLE001 - any error fails the test below
            errors.append(exc)

    threads = [threading.Thread(target=join, args=(i,)) for i in range(12)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert not errors
    seated = {jid for jid, _ in got if jid is not None}
    assert len(seated) == 4 and len(st.judges()) == 4
    assert sorted(s for s, _ in rec.open_seats().values()) == [1, 2, 3, 4]
    st.close()


def test_the_admin_page_shows_the_participants(db_url):
    st, token = _open_study(db_url)
    admin = st.add_admin()
    app = create_app(st, clock=Clock(), refit=False)
    Judge(app, f"/study/{token}?PROLIFIC_PID=<b>evil</b>")  # not an id: anonymous
    Judge(app, f"/study/{token}?PROLIFIC_PID=pid42&STUDY_ID=S&SESSION_ID=X")
    a = TestClient(app)
    a.get(f"/join/{admin}")
    html = a.get("/admin").text
    assert 'id="participant-table"' in html and "pid42" in html and "<b>evil" not in html
    st.close()


# ------------------------------------------------------------ schema and CLI
def test_a_version_1_database_gets_the_protocol_tables(db_url, monkeypatch):
    from dmirl.judge import schema
    from dmirl.judge import storage as storage_module

    monkeypatch.setattr(storage_module, "MIGRATIONS", schema.MIGRATIONS[:1])
    monkeypatch.setattr(storage_module, "SCHEMA_VERSION", 1)
    st = make_study(db_url, n=2)
    assert st.schema_version() == 1
    st.close()
    monkeypatch.undo()
    st = Storage(db_url)
    assert st.schema_version() == storage_module.SCHEMA_VERSION  # 2 and every later one
    ProtocolRecords(st).add_protocol_items("practice", [[0, 1]], [3.0])
    assert len(ProtocolRecords(st).protocol_items("practice")) == 1
    st.close()


def test_init_with_the_protocol_options_and_the_open_link(tmp_path, capsys):
    from dmirl.cli import main

    db = tmp_path / "s.sqlite"
    md = tmp_path / "i.md"
    md.write_text("# Our study\n\nScore **carefully**. <script>x</script>")
    assert main(["judge", "init", "--db", str(db), "--trajectories", "8", "--length", "10",
                 "--anchors", "3", "--practice", "4", "--qualify", "2:3", "--fail-code", "F1",
                 "--instructions", str(md), "--exit-question", "Comments?", "--open-link",
                 "--max-judges", "5", "--completion-url", "https://x.org/c?cc={code}",
                 "--base-url", "https://judge.example.org"]) == 0
    out = capsys.readouterr().out
    links = re.findall(r"https://judge\.example\.org/\S+", out)
    study = [x for x in links if "/study/" in x]
    assert len(study) == 1 and "PROLIFIC_PID={{%PROLIFIC_PID%}}" in study[0]
    assert "STUDY_ID={{%STUDY_ID%}}" in study[0] and "SESSION_ID={{%SESSION_ID%}}" in study[0]
    assert [x for x in links if "/join/" in x and "judge " in out.split(x)[0][-30:]] == []
    st = Storage(str(db))
    cfg = st.config()
    token = study[0].split("/study/")[1].split("?")[0]
    assert cfg["open_link"] == hash_token(token) and token not in json.dumps(cfg)
    assert cfg["min_view"] == 2.0 and cfg["qualify_tol"] == 2.0 and cfg["qualify_min"] == 3
    assert len(st.judges()) == 0
    rec = ProtocolRecords(st)
    anchors = [a.reference for a in rec.protocol_items("anchor")]
    assert len(anchors) == 3 and anchors == sorted(anchors) and anchors[-1] - anchors[0] >= 3
    assert len(rec.protocol_items("practice")) == 4
    st.close()
    for bad, words in ((["--qualify", "1:2"], "--qualify: needs --practice"),
                       (["--completion-url", "javascript:alert(1)"], "--completion-url"),
                       (["--open-link"], "--open-link: give --max-judges"),
                       (["--gold-block"], "--gold-block: needs --gold-max-miss")):
        assert main(["judge", "init", "--db", str(tmp_path / f"{len(bad)}{words[:5]}.sqlite"),
                     "--trajectories", "2", *bad]) == 2
        assert words in capsys.readouterr().err
