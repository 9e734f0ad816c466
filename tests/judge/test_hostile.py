"""Hostile request bodies: every one is a 4xx before anything can recurse or overflow.

A body nested 2,000 deep (``json.loads`` would recurse past Python's limit) and an
integer literal of 401 digits (a float of it overflows) were 500s; now they, and any
JSON value hypothesis makes, are answered 400/413/415/422, and the same connection
goes on to serve a good request.
"""

from __future__ import annotations

import json

import pytest
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dmirl.judge.app import create_app
from dmirl.judge.deps import MAX_DEPTH, JudgeAppError, json_depth, parse_json_object

from .conftest import Server, join, make_study

DEEP = b"[" * 2000 + b"]" * 2000
HUGE_INT = b'{"trajectory_id": "t000", "value": 1' + b"0" * 400 + b', "client_submission_id": "a"}'
HOSTILE = [DEEP, HUGE_INT, b'{"value": NaN}', b'{"value": Infinity}', b'{"value": 1e400}',
           b'{"a": ' + b'{"b": ' * 50 + b'1' + b'}' * 51, b"\xff\xfe", b'{"x": "\\ud800"}',
           b"[]", b"3", b'"text"', b"null"]
ROUTES = ["/api/next", "/api/score", "/api/cant-judge", "/api/undo", "/api/consent"]


def test_depth_is_measured_without_recursion_and_ignores_brackets_in_strings():
    assert json_depth(DEEP) == 2000
    assert json_depth(b'{"a": "[[[[[[[[[[[[[[[["}') == 1
    assert json_depth(b'{"a": "\\"[[[[[[[[[[[[[[[[["}') == 1
    assert json_depth(b'[[1], [[2]]]') == 3


@pytest.mark.parametrize("raw", [DEEP, HUGE_INT, b'{"v": NaN}', b'{"v": -Infinity}',
                                 b'{"v": 1e999}', b"[1]"])
def test_parse_json_object_refuses_with_400(raw):
    with pytest.raises(JudgeAppError) as info:
        parse_json_object(raw)
    assert info.value.status == 400


def test_parse_json_object_keeps_ordinary_bodies():
    assert parse_json_object(b'{"value": -3.5, "n": 12, "s": "[x]"}') == {
        "value": -3.5, "n": 12, "s": "[x]"}
    nested = b"{\"a\": " + b"[" * (MAX_DEPTH - 1) + b"]" * (MAX_DEPTH - 1) + b"}"
    assert parse_json_object(nested)["a"] == json.loads(nested)["a"]


@pytest.fixture
def judge_client(sqlite_url):
    st = make_study(sqlite_url, n=4, k=1)
    _, token = st.add_judge("ada")
    admin = st.add_admin()
    app = create_app(st, refit=False, rng=0)
    c = TestClient(app, raise_server_exceptions=False)
    csrf = join(c, "http://testserver", token)
    a = TestClient(app, raise_server_exceptions=False)
    admin_csrf = join(a, "http://testserver", admin)
    yield c, csrf, a, admin_csrf
    st.close()


def _post(c, path, raw, csrf):
    return c.post(path, content=raw, headers={"Content-Type": "application/json",
                                              "X-CSRF-Token": csrf})


@pytest.mark.parametrize("raw", HOSTILE)
@pytest.mark.parametrize("path", ROUTES + ["/admin/api/calibration", "/admin/api/judges"])
def test_hostile_bodies_are_4xx(judge_client, path, raw):
    c, csrf, a, admin_csrf = judge_client
    client, token = (a, admin_csrf) if path.startswith("/admin") else (c, csrf)
    r = _post(client, path, raw, token)
    assert 400 <= r.status_code < 500, (path, raw[:40], r.status_code, r.text[:200])
    assert r.json()["ok"] is False


JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=20),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=10), kids,
                                                              max_size=4),
    max_leaves=20)
FIELDS = st.fixed_dictionaries({}, optional={
    "trajectory_id": JSON | st.sampled_from(["t000", "t001", "=cmd|' /C calc'!A0"]),
    "value": JSON | st.integers(min_value=-10**500, max_value=10**500),
    "client_submission_id": JSON | st.text(max_size=120), "mode": JSON, "name": JSON,
    "agree": JSON})


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(path=st.sampled_from(ROUTES + ["/admin/api/calibration", "/admin/api/judges"]),
       body=JSON | FIELDS)
def test_no_json_value_gives_a_5xx(judge_client, path, body):
    c, csrf, a, admin_csrf = judge_client
    client, token = (a, admin_csrf) if path.startswith("/admin") else (c, csrf)
    r = _post(client, path, json.dumps(body).encode(), token)
    assert r.status_code < 500, (path, body, r.text[:300])


@pytest.mark.slow
def test_a_live_server_answers_hostile_bodies_and_keeps_the_connection(tmp_path, tmp_log):
    import httpx

    db = tmp_path / "study.sqlite"
    st = make_study(str(db), n=4, k=1)
    _, token = st.add_judge("ada")
    st.close()
    server = Server(db, log=tmp_log).start()
    try:
        with httpx.Client() as c:
            csrf = join(c, server.base, token)
            for raw in (DEEP, HUGE_INT):
                r = c.post(server.base + "/api/score", content=raw,
                           headers={"Content-Type": "application/json", "X-CSRF-Token": csrf})
                assert r.status_code == 400, r.text
            nxt = c.post(server.base + "/api/next", json={}, headers={"X-CSRF-Token": csrf})
            assert nxt.status_code == 200 and nxt.json()["state"] == "task"
    finally:
        server.stop()
