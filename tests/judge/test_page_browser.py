"""The judge's page in a real browser (Debian's chromium driven by Playwright).

The replay runs from the first frame (on load, on R, on the button, after a submit); the
whole task fits a laptop screen without scrolling; a phone gets no sideways scrolling, no
keyboard help and a readable path; the slider is reset between walks; a lost connection
is retried with a plain message; the claim's countdown and an expired claim's message keep
the typed score; digits do what the page says they do; the error page is styled without
inline style.

Writes screenshots to ``DMIRL_SCREENSHOT_DIR`` when set (docs/img/judge_page.png and
docs/img/judge_page_phone.png are made so).
"""

from __future__ import annotations

import itertools
import os
import re
import time

import pytest

from dmirl.judge.storage import Storage

from .browsing import wait_text
from .conftest import Server, make_study

pytestmark = pytest.mark.slow

sync_api = pytest.importorskip("playwright.sync_api")

TIMEOUT_MS = 20000  # any single wait of these tests
SCORE_IDS = ["overlay", "play", "replay", "speed", "zoom", "score-range", "score-value", "submit",
             "cant", "undo", "status"]


@pytest.fixture(scope="module")
def study_server(tmp_path_factory):
    """A 1125 x 750 px terrain study (yell-road) served on 127.0.0.1; yields (server, tokens)."""
    from dmirl import terrain as T
    from dmirl.judge.scale import parse_scale
    from dmirl.judge.study import study_from_terrain

    tmp = tmp_path_factory.mktemp("page")
    db = str(tmp / "study.sqlite")
    st = Storage(db, create=True)
    study_from_terrain(st, T.load("yell-road"), n=80, length=30, k=3,
                       scale=parse_scale("0:10:0.5"), gold=0, rng=0, tasks_per_judge=14,
                       title="Score the walks", min_view=0.0)
    tokens = [st.add_judge(f"judge {i}")[1] for i in range(30)]
    st.close()
    server = Server(db, log=tmp / "server.log").start()
    try:
        yield server, iter(tokens)
    finally:
        server.stop()


class Judge:
    """One judge's page in its own browser context; records script errors and CSP refusals."""

    def __init__(self, browser, server, token, width, height, phone=False):
        self.ctx = browser.new_context(viewport={"width": width, "height": height},
                                       is_mobile=phone, has_touch=phone)
        self.ctx.set_default_timeout(TIMEOUT_MS)
        self.page = self.ctx.new_page()
        self.errors = []
        self.page.on("pageerror", lambda e: self.errors.append(f"pageerror: {e}"))
        self.page.on("console", self._console)
        self.page.goto(f"{server.base}/join/{token}")
        self.page.wait_for_url(re.compile(r".*/judge$"))
        self.page.wait_for_selector("#instructions:not([hidden])")  # shown before the first walk
        self.page.click("#instructions-close")
        self.page.wait_for_selector("#walker", state="attached")

    def _console(self, msg):
        # the browser logs every refused request (a 410, an aborted route): those are the
        # answers under test, not faults of the page
        if msg.type == "error" and not msg.text.startswith("Failed to load resource"):
            self.errors.append(f"console: {msg.text}")

    def js(self, expr):
        return self.page.evaluate(expr)

    def walker(self):
        """(cx, cy) of the walker, in image pixels."""
        return tuple(self.js("[+document.getElementById('walker').getAttribute('cx'), "
                             "+document.getElementById('walker').getAttribute('cy')]"))

    def step(self):
        return float(self.js("document.getElementById('overlay').dataset.step"))

    def text(self, id_):
        return self.js(f"document.getElementById('{id_}').textContent")

    def wait_text(self, id_, pattern):
        return wait_text(self.page, id_, pattern, TIMEOUT_MS)

    def box(self, id_):
        return self.page.locator(f"#{id_}").bounding_box()

    def close(self):
        self.ctx.close()


def _assert_walker_moves(j, restarted=False):
    """The walker is at several places within about a second; after a restart, it left the end.

    A restart is pressed once the replay has reached the walk's end, so "left the end" holds
    however slow the machine is.
    """
    seen, steps = [], []
    for _ in range(8):
        seen.append(j.walker())
        steps.append(j.step())
        j.page.wait_for_timeout(120)
    assert len(set(seen)) >= 3, f"the walker did not move: {seen}"
    assert steps == sorted(steps), steps
    if restarted:
        last = len(j.js("document.getElementById('path').getAttribute('points')").split()) - 1
        assert steps[0] < last, f"the replay did not restart: {steps}"
    assert not j.errors, j.errors


def _wait_for_the_end(j):
    j.page.wait_for_selector("#overlay[data-playing='false']", state="attached")


@pytest.mark.parametrize("size", [(1366, 768), (1920, 1080)], ids=["1366x768", "1920x1080"])
def test_replay_runs_on_load_on_r_on_the_button_and_after_a_submit(study_server, browser, size):
    server, tokens = study_server
    j = Judge(browser, server, next(tokens), *size)
    try:
        _assert_walker_moves(j)                          # on load
        _wait_for_the_end(j)
        j.page.keyboard.press("r")                       # R
        _assert_walker_moves(j, restarted=True)
        _wait_for_the_end(j)
        j.page.click("#replay")                          # the button
        _assert_walker_moves(j, restarted=True)
        path = j.js("document.getElementById('path').getAttribute('points')")
        j.page.keyboard.press("6")
        j.page.keyboard.press("Enter")                   # after a submit: the next walk
        j.wait_text("progress", r"^2 of 14$")
        assert j.js("document.getElementById('path').getAttribute('points')") != path
        _assert_walker_moves(j)
    finally:
        j.close()


@pytest.mark.parametrize("size", [(1366, 768), (1280, 720)], ids=["1366x768", "1280x720"])
def test_the_whole_task_is_visible_without_scrolling(study_server, browser, size):
    server, tokens = study_server
    j = Judge(browser, server, next(tokens), *size)
    try:
        j.page.keyboard.press("7")
        j.page.keyboard.press("Enter")
        j.wait_text("progress", r"^2 of 14$")            # the next walk is shown
        j.wait_text("status", r"^Saved: 7 ")             # a status message is on screen too
        w, h = size
        for id_ in SCORE_IDS:
            b = j.box(id_)
            assert b is not None and b["width"] > 0 and b["height"] > 0, id_
            assert b["x"] >= 0 and b["y"] >= 0, (id_, b)
            assert b["x"] + b["width"] <= w and b["y"] + b["height"] <= h, (id_, b)
        assert j.js("window.scrollY") == 0
        assert j.js("document.documentElement.scrollHeight") <= h
        assert j.js("document.documentElement.scrollWidth") <= w
        # the picture is as large as the space left by the controls allows
        pic = j.box("overlay")
        assert pic["height"] >= 0.75 * (h - 60) or pic["width"] >= 0.6 * w
        assert not j.errors, j.errors
        if os.environ.get("DMIRL_SCREENSHOT_DIR") and size == (1366, 768):
            j.page.keyboard.press("r")
            j.page.keyboard.press("6")
            j.page.keyboard.press("ArrowRight")
            j.page.mouse.move(0, 0)
            j.page.wait_for_timeout(1500)  # the walker part-way along
            j.page.screenshot(path=os.path.join(os.environ["DMIRL_SCREENSHOT_DIR"],
                                                "judge_page.png"))
    finally:
        j.close()


def test_zoom_shows_the_walks_neighbourhood_and_back(study_server, browser):
    server, tokens = study_server
    j = Judge(browser, server, next(tokens), 1366, 768)
    try:
        assert j.js("document.getElementById('overlay').dataset.zoom") == "off"
        whole = j.box("path")
        j.page.keyboard.press("z")
        assert j.js("document.getElementById('overlay').dataset.zoom") == "on"
        zoomed = j.box("path")
        assert max(zoomed["width"], zoomed["height"]) > 1.5 * max(whole["width"], whole["height"])
        pic = j.box("overlay")  # the walk stays inside the frame
        assert zoomed["x"] >= pic["x"] and zoomed["y"] >= pic["y"]
        assert zoomed["x"] + zoomed["width"] <= pic["x"] + pic["width"]
        assert zoomed["y"] + zoomed["height"] <= pic["y"] + pic["height"]
        assert "Zoom out" in j.text("zoom")
        j.page.click("#zoom")
        assert j.js("document.getElementById('overlay').dataset.zoom") == "off"
        assert j.box("path") == whole
        assert not j.errors, j.errors
    finally:
        j.close()


def test_a_phone_gets_no_sideways_scrolling_no_key_help_and_a_readable_path(study_server,
                                                                             browser):
    server, tokens = study_server
    j = Judge(browser, server, next(tokens), 390, 844, phone=True)
    try:
        for n in range(3):  # three walks: each zoomed in, each scored by touch
            j.page.wait_for_selector("#path", state="attached")
            assert j.js("document.documentElement.scrollWidth") <= 390
            assert not j.page.locator(".keys").is_visible()
            assert not j.page.locator("kbd").first.is_visible()
            path = j.box("path")
            assert max(path["width"], path["height"]) >= 150, path
            pic = j.box("overlay")
            assert pic["x"] >= 0 and pic["x"] + pic["width"] <= 390
            for id_ in ("submit", "cant", "undo", "replay", "play", "zoom"):
                assert j.box(id_)["height"] >= 44, id_  # a finger's size
            rng = j.box("score-range")
            j.page.touchscreen.tap(rng["x"] + rng["width"] * 0.8, rng["y"] + rng["height"] / 2)
            chosen = j.text("score-value")
            assert chosen != "not set" and 7 <= float(chosen) <= 9, chosen
            j.page.locator("#submit").tap()
            j.wait_text("progress", rf"^{n + 2} of 14$")
        for id_ in ("submit", "cant", "undo", "status", "score-range"):
            b = j.box(id_)
            assert b["y"] + b["height"] <= 844, id_  # the controls fit on the phone's screen
        assert not j.errors, j.errors
        if os.environ.get("DMIRL_SCREENSHOT_DIR"):
            rng = j.box("score-range")
            j.page.touchscreen.tap(rng["x"] + rng["width"] * 0.65, rng["y"] + rng["height"] / 2)
            j.page.wait_for_timeout(3000)  # the walker part-way along, the zoom note faded
            j.page.screenshot(path=os.path.join(os.environ["DMIRL_SCREENSHOT_DIR"],
                                                "judge_page_phone.png"))
    finally:
        j.close()


def test_the_slider_is_reset_after_a_submit_and_undo_gives_the_score_back(study_server,
                                                                          browser):
    server, tokens = study_server
    j = Judge(browser, server, next(tokens), 1366, 768)
    try:
        assert j.text("score-value") == "not set"
        j.page.keyboard.press("8")
        j.page.keyboard.press("ArrowRight")
        assert j.text("score-value") == "8.5"
        assert j.js("document.getElementById('score-range').value") == "8.5"
        first = j.js("document.getElementById('path').getAttribute('points')")
        j.page.keyboard.press("Enter")
        j.wait_text("progress", r"^2 of 14$")
        assert j.text("score-value") == "not set"
        assert j.js("document.getElementById('score-range').value") == "5"  # the middle
        assert j.js("document.getElementById('score-range').classList.contains('unset')")
        j.page.keyboard.press("Enter")  # nothing chosen: nothing is sent
        assert "Choose a score first" in j.wait_text("status", "Choose")
        assert j.text("progress") == "2 of 14"
        # Undo counts down its window, then gives the walk back with its score
        assert re.fullmatch(r"\d+ s", j.text("undo-left")), j.text("undo-left")
        j.page.keyboard.press("u")
        j.wait_text("status", r"^Undone: your score 8\.5 was withdrawn")
        assert j.js("document.getElementById('path').getAttribute('points')") == first
        assert j.text("score-value") == "8.5"
        assert j.js("document.getElementById('undo').disabled")  # only the last answer
        assert not j.errors, j.errors
    finally:
        j.close()


def test_keys_and_clicks_while_the_next_walk_loads_belong_to_no_walk(study_server, browser):
    """A second Enter, a digit and a click on the scale sent while the answer is on its way
    are ignored: one score is stored, the next walk starts unset, no refusal is shown."""
    server, tokens = study_server
    j = Judge(browser, server, next(tokens), 1366, 768)
    try:
        held = []  # requests held until the inputs below are sent: the page is busy

        j.page.route("**/api/score", lambda route: held.append(route))
        j.page.keyboard.press("7")
        j.page.keyboard.press("Enter")
        t0 = time.monotonic()
        while not held and time.monotonic() - t0 < TIMEOUT_MS / 1000:
            j.page.wait_for_timeout(20)
        assert len(held) == 1, "the score was not sent"
        j.page.keyboard.press("Enter")
        j.page.keyboard.press("3")
        j.page.keyboard.press("ArrowRight")
        box = j.box("score-range")
        j.page.mouse.click(box["x"] + box["width"] * 0.9, box["y"] + box["height"] / 2)
        assert j.text("score-value") == "7"  # the value on its way stays on screen
        j.page.wait_for_timeout(200)
        assert len(held) == 1, "a second answer was sent"
        sent = [r.request.url for r in held]
        held[0].continue_()
        j.page.unroute("**/api/score")
        j.wait_text("progress", r"^2 of 14$")
        assert j.text("status") == "Saved: 7 for the last walk."
        assert j.text("score-value") == "not set"
        assert sum(u.endswith("/api/score") for u in sent) == 1, sent
        assert not j.errors, j.errors
    finally:
        j.close()


def test_a_lost_connection_is_retried_with_a_plain_message(study_server, browser):
    server, tokens = study_server
    j = Judge(browser, server, next(tokens), 1366, 768)
    try:
        aborted = itertools.count()

        def flaky(route):
            if next(aborted) < 2:
                route.abort("internetdisconnected")
            else:
                route.continue_()

        j.page.route("**/api/score", flaky)
        j.page.keyboard.press("3")
        j.page.keyboard.press("Enter")
        seen = []
        t0 = time.monotonic()
        while not j.text("status").startswith("Saved") and time.monotonic() - t0 < 30:
            seen.append(j.text("status"))
            j.page.wait_for_timeout(50)
        assert j.text("status") == "Saved: 3 for the last walk.", seen
        assert any(re.fullmatch(r"Connection lost, retrying in \d s\.\.\.", m) for m in seen), seen
        j.wait_text("progress", r"^2 of 14$")
        assert not any(re.search(r"Error|fetch|undefined", s) for s in seen), seen
        assert next(aborted) == 3  # two tries lost, the third saved
        assert not j.errors, j.errors
    finally:
        j.close()


def test_the_claim_countdown_and_an_expired_claim_keep_the_typed_score(tmp_path, tmp_log,
                                                                       browser):
    db = str(tmp_path / "short.sqlite")
    st = make_study(db, n=6, k=1, scale="0:1:0.1", lease_seconds=8.0)
    token = st.add_judge("Bo")[1]
    st.close()
    server = Server(db, log=tmp_log).start()
    try:
        j = Judge(browser, server, token, 1366, 768)
        try:
            # the lease is under a minute from the start: its countdown is shown
            assert re.match(r"^Time left for this walk: \d s$", j.wait_text("lease", "Time"))
            # a short scale: digit d is d tenths, and the page says exactly that
            help_ = j.text("digit-help")
            assert "7 \u2192 0.7" in help_ and "0 \u2192 0" in help_ and "9 \u2192 0.9" in help_
            j.page.keyboard.press("7")
            assert j.text("score-value") == "0.7"
            j.page.keyboard.press("6")
            j.wait_text("lease", "Time is up")
            j.page.keyboard.press("Enter")
            msg = j.wait_text("status", "expired")
            assert msg == ("Your claim on that walk expired, so your score 0.6 was not saved. "
                           "The next walk is loaded."), msg
            j.wait_text("score-value", "^not set$")  # the next walk starts afresh
            assert not j.errors, j.errors
        finally:
            j.close()
    finally:
        server.stop()


def test_the_error_page_is_styled_without_inline_style(study_server, browser):
    server, tokens = study_server
    j = Judge(browser, server, next(tokens), 1366, 768)
    try:
        r = j.page.goto(f"{server.base}/no-such-page")
        assert r.status == 404
        csp = r.headers["content-security-policy"]
        assert "style-src 'self'" in csp and "unsafe-inline" not in csp
        assert j.page.locator("[style]").count() == 0
        assert j.page.locator("h2").inner_text() == "Page not found"
        # the style sheet applied: the message sits on a white card, not the bare page
        bg = j.js("getComputedStyle(document.querySelector('.card')).backgroundColor")
        assert bg == "rgb(255, 255, 255)"
        assert not [e for e in j.errors if "Content Security Policy" in e], j.errors
    finally:
        j.close()
