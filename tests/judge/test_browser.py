"""A real browser (Debian's chromium driven by Playwright): invitation link, image and path,
10 scores by keyboard, 2 by mouse, can't judge, undo, and the admin's reward map changing.

Writes a screenshot of the admin page to ``DMIRL_SCREENSHOT_DIR`` when set (committed to
docs/img/ for the README; test_page_browser.py makes the judge page's).
"""

from __future__ import annotations

import os
import re

import pytest

from dmirl.judge.storage import Storage

from .browsing import launch_chromium
from .conftest import Server

pytestmark = pytest.mark.slow

def test_judge_scores_in_a_browser_and_admin_map_changes(tmp_path, tmp_log):
    sync_api = pytest.importorskip("playwright.sync_api")
    from dmirl import terrain as T
    from dmirl.judge.scale import parse_scale
    from dmirl.judge.study import study_from_terrain

    db = str(tmp_path / "study.sqlite")
    st = Storage(db, create=True)
    study_from_terrain(st, T.load("yell-road"), n=14, length=30, k=1,
                       scale=parse_scale("0:10:0.5"), gold=0, rng=0, tasks_per_judge=14,
                       title="Score the walks", min_view=0.0)
    jid, token = st.add_judge("Ada")
    admin = st.add_admin()
    st.close()
    server = Server(db, log=tmp_log).start()
    shots = os.environ.get("DMIRL_SCREENSHOT_DIR")
    try:
        with sync_api.sync_playwright() as p:
            browser = launch_chromium(p)
            # the page's CSP forbids eval, which wait_for_function("...") uses; the header
            # itself is checked by the API tests
            ctx = browser.new_context(viewport={"width": 1280, "height": 1100}, bypass_csp=True)
            page = ctx.new_page()
            page.goto(f"{server.base}/join/{token}")
            page.wait_for_url(re.compile(r".*/judge$"))
            assert token not in page.url
            # the instructions come first; Start goes on to the first walk
            page.wait_for_selector("#instructions:not([hidden])")
            page.click("#instructions-close")
            cookie = [c for c in ctx.cookies() if c["name"] == "dmirl_judge"][0]
            assert cookie["httpOnly"] and cookie["sameSite"] == "Strict"
            # the image is loaded and the path drawn over it
            page.wait_for_function("document.getElementById('overlay').dataset.image === 'loaded'")
            page.wait_for_selector("#path")
            assert page.locator("#start").count() == 1 and page.locator("#end").count() == 1
            assert page.locator(".arrow").count() >= 1
            assert len(page.get_attribute("#path", "points").split()) == 30
            assert page.inner_text("#progress") == "1 of 14"

            def current():
                return page.evaluate("document.getElementById('path').getAttribute('points')")

            # 10 scores with the keyboard: a digit (or arrows), Enter
            for i in range(10):
                before = current()
                if i % 2:
                    page.keyboard.press(str(i % 10))
                else:
                    page.keyboard.press("ArrowRight")
                    page.keyboard.press("ArrowRight")
                page.keyboard.press("r")
                page.keyboard.press("Enter")
                page.wait_for_function(f"document.getElementById('progress').textContent "
                                       f"=== '{i + 2} of 14'")
                assert current() != before
            # can't judge (S), then undo it (U): the same trajectory comes back
            held = current()
            page.keyboard.press("s")
            page.wait_for_function(f"document.getElementById('path').getAttribute('points') "
                                   f"!== '{held}'")
            assert "can't judge" in page.inner_text("#status")
            page.keyboard.press("u")
            page.wait_for_function(f"document.getElementById('path').getAttribute('points') "
                                   f"=== '{held}'")
            assert "Undone" in page.inner_text("#status")
            # 2 scores with the mouse: click on the slider, click Submit
            for i in range(2):
                box = page.locator("#score-range").bounding_box()
                page.mouse.click(box["x"] + box["width"] * (0.25 + 0.5 * i),
                                 box["y"] + box["height"] / 2)
                assert page.inner_text("#score-value") != "not set"
                page.click("#submit")
                # the next walk is shown once the score is stored: progress moves on
                page.wait_for_function(f"document.getElementById('progress').textContent "
                                       f"=== '{12 + i} of 14'")
                assert page.inner_text("#status").startswith("Saved"), page.inner_text("#status")
                assert page.inner_text("#score-value") == "not set"
                page.evaluate("document.getElementById('status').textContent = ''")
            # the admin page: the map changes after more scores
            admin_page = ctx.new_page()
            admin_page.goto(f"{server.base}/join/{admin}")
            admin_page.wait_for_url(re.compile(r".*/admin$"))
            admin_page.wait_for_function("+(document.getElementById('reward-map').dataset.fit "
                                         "|| 0) >= 1", timeout=60000)
            admin_page.wait_for_function("document.getElementById('fit-info').textContent"
                                         ".includes('on 12 scores')", timeout=60000)
            src1 = admin_page.get_attribute("#reward-map", "src")
            png1 = admin_page.request.get(f"{server.base}/admin/reward.png").body()
            page.bring_to_front()
            page.keyboard.press("9")
            page.keyboard.press("Enter")
            page.wait_for_function("document.getElementById('progress').textContent "
                                   "=== '14 of 14'")
            admin_page.wait_for_function("document.getElementById('fit-info').textContent"
                                         ".includes('on 13 scores')", timeout=60000)
            admin_page.wait_for_function(f"document.getElementById('reward-map').getAttribute"
                                         f"('src') !== '{src1}'", timeout=30000)
            png2 = admin_page.request.get(f"{server.base}/admin/reward.png").body()
            assert png1[:4] == b"\x89PNG" and png2 != png1
            assert "f (learned policy)" in admin_page.inner_text("#fit-numbers")
            assert "Ada" in admin_page.inner_text("#judges")
            if shots:
                admin_page.wait_for_timeout(500)
                admin_page.screenshot(path=os.path.join(shots, "judge_admin.png"),
                                      full_page=True)
            browser.close()
    finally:
        server.stop()
    st = Storage(db)
    try:
        eff = st.effective_scores()
        cant = st.effective_cant_judge()
    finally:
        st.close()
    assert len(eff) == 13 and cant == []  # the can't-judge was undone
