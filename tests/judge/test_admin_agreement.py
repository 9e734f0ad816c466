"""The admin page's agreement numbers: the REML ICC and alpha with their intervals, from
the shared refit result, with floating-point dust shown as 0 (in the page and its script)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from fastapi.testclient import TestClient

from dmirl.judge.app import create_app
from dmirl.judge.results import FIT_KEY, FIT_NO_KEY, SUMMARY_KEY
from dmirl.judge.snapshot import agreement_of, snapshot
from dmirl.ratings.agreement import format_stat

from .conftest import Server, scored_study


def _with_dust(st):
    """Store a fit whose agreement has dust (1.84e-16) in an interval and a bias, keyed
    to the scores now, so that a running app serves it without refitting."""
    agreement = agreement_of(snapshot(st))
    agreement["icc_reml"]["icc_a1_ci"][0] = 1.84e-16
    agreement["judges"][0]["bias"] = -3e-17
    st.set_state(SUMMARY_KEY, json.dumps({"fit_no": 2, "n_scores": 42, "calibration": "raw",
                                          "agreement": agreement}))
    st.set_state(FIT_KEY, json.dumps([st.change_counter(), "raw"]))
    st.set_state(FIT_NO_KEY, "2")  # the number other processes compare before loading
    return agreement


def test_admin_results_carry_the_intervals_and_the_table_prints_dust_as_zero(tmp_path):
    st = scored_study(str(tmp_path / "s.sqlite"))
    admin = st.add_admin()
    agreement = _with_dust(st)
    app = create_app(st, refit=False, rng=0)
    app.state.refitter.load_shared()
    a = TestClient(app)
    a.get(f"/join/{admin}")
    res = a.get("/admin/api/results").json()["results"]["agreement"]
    assert res["icc_reml"]["icc_a1_ci"] == agreement["icc_reml"]["icc_a1_ci"]
    assert res["alpha_ci"] == agreement["alpha_ci"] and len(res["alpha_ci"]) == 2
    html = a.get("/admin").text
    row = re.search(r"<tr><td>1</td>.*?</tr>", html, re.S).group(0)
    cells = re.findall(r"<td[^>]*>(.*?)</td>", row, re.S)
    assert cells[5] == "0" and "e-17" not in html  # the bias column
    st.close()


@pytest.mark.slow
def test_admin_page_shows_icc_and_alpha_with_intervals_in_a_browser(tmp_path, tmp_log):
    sync_api = pytest.importorskip("playwright.sync_api")
    from .browsing import launch_chromium

    db = str(tmp_path / "s.sqlite")
    st = scored_study(db)
    admin = st.add_admin()
    agreement = _with_dust(st)
    st.close()
    server = Server(db, log=tmp_log).start()
    try:
        with sync_api.sync_playwright() as p:
            browser = launch_chromium(p)
            page = browser.new_context(bypass_csp=True).new_page()
            page.goto(f"{server.base}/join/{admin}")
            page.wait_for_url(re.compile(r".*/admin$"))
            page.wait_for_function("document.getElementById('agreement').textContent"
                                   ".includes('ICC(A,1)')", timeout=30000)
            text = page.inner_text("#agreement")
            browser.close()
    finally:
        server.stop()
    m = agreement["icc_reml"]
    assert f"{format_stat(m['icc_a1'])} [0, {format_stat(m['icc_a1_ci'][1])}]" in text
    lo, hi = agreement["alpha_ci"]
    assert f"{format_stat(agreement['alpha'])} [{format_stat(lo)}, {format_stat(hi)}]" in text
    assert "Krippendorff's alpha, ordinal" in text and "e-16" not in text


def test_agreement_is_reused_while_the_scores_are_the_same(monkeypatch):
    """A refit for another calibration sees the same raw scores: the agreement
    statistics (the slowest part of a refit's bookkeeping) are not computed again."""
    import dmirl.ratings as ratings
    from dmirl.judge.snapshot import Snapshot

    calls = []
    real = ratings.agreement_summary
    monkeypatch.setattr(ratings, "agreement_summary",
                        lambda r: calls.append(1) or real(r))
    rng = np.random.default_rng(0)
    judge, item = np.repeat(np.arange(3), 6), np.tile(np.arange(6), 3)
    value = rng.uniform(0, 10, 18)
    snap = Snapshot(judge, item, value, np.full(18, np.nan), counter=1)
    first = agreement_of(snap)
    first["judges"] = "changed by the caller"  # callers get copies
    again = agreement_of(Snapshot(judge, item, value.copy(), np.full(18, np.nan), counter=2))
    assert len(calls) == 1 and again["judges"] != "changed by the caller"
    assert again == agreement_of(snap)
    value[0] += 1.0
    agreement_of(Snapshot(judge, item, value, np.full(18, np.nan), counter=3))
    assert len(calls) == 2
