"""The study protocol in a real browser (Debian's chromium driven by Playwright), through the
open study link as on Prolific: instructions with example walks, practice with feedback,
qualification passed or failed, the minimum viewing time, real walks, the exit question and
the redirect with the completion code; "can't judge" spam earns no code; no /api/* reply
names gold; the same PROLIFIC_PID resumes.

Times a quick reader from opening the link to the first real walk (printed; see
docs/judge.md). Writes screenshots to ``DMIRL_SCREENSHOT_DIR`` when set
(docs/img/judge_instructions.png, judge_instructions_phone.png, judge_practice.png).
"""

from __future__ import annotations

import os
import re
import time

import pytest

from dmirl.judge.protocol_store import ProtocolRecords
from dmirl.judge.storage import Storage, hash_token

from .browsing import wait_text
from .conftest import Server

pytestmark = pytest.mark.slow

sync_api = pytest.importorskip("playwright.sync_api")

TIMEOUT_MS = 20000
OPEN = "open-link-token-for-the-browser-test"
SITE = "https://prolific.invalid/complete"  # answered by the test's route, never the network
MIN_VIEW = 2.0


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """A yell-road study behind an open link: 4 examples, 3 practice walks (pass: 2 within
    1.0), 3 real walks each with gold items mixed in, an exit question; yields (server, db)."""
    from dmirl import terrain as T
    from dmirl.judge.scale import parse_scale
    from dmirl.judge.study import study_from_terrain

    tmp = tmp_path_factory.mktemp("protocol")
    db = str(tmp / "study.sqlite")
    st = Storage(db, create=True)
    study_from_terrain(
        st, T.load("yell-road"), n=30, length=30, k=2, scale=parse_scale("0:10:0.5"), gold=3,
        rng=0, tasks_per_judge=5, gold_rate=0.5, title="Score the walks",
        completion_code="REAL-CODE", anchors=4, practice=3, min_view=MIN_VIEW,
        protocol={"qualify_tol": 1.0, "qualify_min": 2, "fail_code": "FAIL-CODE",
                  "completion_url": SITE + "?cc={code}", "exit_question": "Anything unclear?",
                  "open_link": hash_token(OPEN), "max_judges": 10})
    st.close()
    server = Server(db, log=tmp / "server.log").start()
    try:
        yield server, db
    finally:
        server.stop()


class Participant:
    """One participant's browser context; keeps every /api/* reply body."""

    def __init__(self, browser, server, pid, width=1366, height=768, phone=False):
        self.ctx = browser.new_context(viewport={"width": width, "height": height},
                                       is_mobile=phone, has_touch=phone)
        self.ctx.set_default_timeout(TIMEOUT_MS)
        self.ctx.route("https://prolific.invalid/**",
                       lambda route: route.fulfill(status=200, body="back on the study site"))
        self.page = self.ctx.new_page()
        self.replies, self.errors = [], []
        self.page.on("response", self._response)
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.server, self.pid = server, pid

    def _response(self, r):
        if "/api/" in r.url:
            try:
                self.replies.append(r.text())
            except Exception:  # noqa: BLE001 - a body the browser dropped
                pass

    def open(self):
        q = f"?PROLIFIC_PID={self.pid}&STUDY_ID=study1&SESSION_ID=s-{self.pid}"
        self.page.goto(f"{self.server.base}/study/{OPEN}{q}")
        self.page.wait_for_url(re.compile(r".*/judge$"))

    def text(self, id_):
        return self.page.evaluate(f"document.getElementById('{id_}').textContent")

    def visible(self, id_):
        return self.page.evaluate(f"!document.getElementById('{id_}').hidden")

    def wait_visible(self, id_):
        self.page.wait_for_selector(f"#{id_}:not([hidden])")

    def wait_text(self, id_, pattern):
        return wait_text(self.page, id_, pattern, TIMEOUT_MS)

    def choose(self, v):
        """Set the score ``v`` (0-10 in halves) with the keyboard."""
        if v >= 10:
            self.page.keyboard.press("End")
        else:
            self.page.keyboard.press(str(int(v)))
            if v % 1:
                self.page.keyboard.press("ArrowRight")
        assert float(self.text("score-value")) == v

    def close(self):
        self.ctx.close()


def _open_practice_reference(db, pid):
    """The reference score of the participant's practice walk on screen (from the database)."""
    st = Storage(db)
    try:
        jid = next(j.id for j in st.judges() if j.name == pid)
        row = ProtocolRecords(st).practice_task(jid, time.time())
        return ProtocolRecords(st).practice_by_task(row.task_id).reference
    finally:
        st.close()


def _practice(p, db, far=False, first_early=False):
    for i in range(3):
        p.wait_visible("practice-note")
        p.wait_text("practice-note", rf"Practice walk {i + 1} of 3")
        ref = _open_practice_reference(db, p.pid)
        v = (0.0 if ref >= 5 else 10.0) if far else ref
        p.choose(v)
        if first_early and i == 0:
            p.page.keyboard.press("Enter")  # at once: the walk was not watched
            p.wait_text("status", "watch the walk first")
            assert not p.visible("feedback")
        p.page.wait_for_timeout(MIN_VIEW * 1000 + 100)
        p.page.keyboard.press("Enter")
        p.wait_visible("feedback")
        fb = p.text("feedback-text")
        assert re.search(rf"You gave {v:g}; the expected score was {ref:g}", fb), fb
        # only "Next" is left to press: the scale and Submit are greyed
        assert p.page.is_disabled("#submit") and p.page.is_disabled("#score-range")
        if i == 0 and os.environ.get("DMIRL_SCREENSHOT_DIR") and p.pid == "quickreader":
            p.page.screenshot(path=os.path.join(os.environ["DMIRL_SCREENSHOT_DIR"],
                                                "judge_practice.png"))
        p.page.keyboard.press("Enter")  # next walk


def _no_gold_named(p, db):
    st = Storage(db)
    ext_ids = st.trajectories()[0]
    st.close()
    assert p.replies
    for text in p.replies:
        assert "gold" not in text.lower(), text
        assert not any(f'"{e}"' in text for e in ext_ids), text


def _shot(p, name):
    if os.environ.get("DMIRL_SCREENSHOT_DIR"):
        p.page.screenshot(path=os.path.join(os.environ["DMIRL_SCREENSHOT_DIR"], name))


def test_a_quick_reader_goes_from_the_link_to_the_completion_url(study, browser):
    server, db = study
    p = Participant(browser, server, "quickreader")
    try:
        t0 = time.monotonic()
        p.open()
        p.wait_visible("instructions")
        assert p.page.locator("#anchors figure").count() == 4
        caps = [float(c.split()[-1]) for c in p.page.locator("#anchors figcaption").all_inner_texts()]
        assert caps == sorted(caps) and caps[-1] - caps[0] >= 4  # low to high over the scale
        assert "What makes a good walk" in p.page.inner_text("#instructions")
        p.page.wait_for_timeout(300)  # the example pictures draw
        if os.environ.get("DMIRL_SCREENSHOT_DIR"):
            p.page.screenshot(path=os.path.join(os.environ["DMIRL_SCREENSHOT_DIR"],
                                                "judge_instructions.png"), full_page=True)
        p.page.click("#instructions-close")
        _practice(p, db, first_early=True)
        p.wait_text("progress", r"^1 of 5$")
        first_task = time.monotonic() - t0
        print(f"\nopening the link -> first real walk: {first_task:.1f} s "
              f"(3 practice walks, min view {MIN_VIEW:g} s)")
        assert not p.visible("practice-note")
        # the instructions again, from a task page: I, then back
        p.page.keyboard.press("i")
        p.wait_visible("instructions")
        p.page.keyboard.press("Escape")
        p.wait_visible("task")
        for i in range(5):
            p.wait_text("progress", rf"^{i + 1} of 5$")
            p.choose(5.0)
            p.page.wait_for_timeout(MIN_VIEW * 1000 + 100)
            p.page.keyboard.press("Enter")
            p.wait_text("status", "Saved")
        p.wait_visible("exit")
        assert not p.visible("completion")  # the code comes after the exit question
        _shot(p, "judge_exit.png")
        p.page.fill("#exit-answer", "the arrows were clear")
        p.page.click("#exit-send")
        p.wait_visible("completion")
        _shot(p, "judge_completion.png")
        assert p.text("completion-code") == "REAL-CODE"
        p.page.wait_for_url(SITE + "?cc=REAL-CODE", timeout=TIMEOUT_MS)
        _no_gold_named(p, db)
        assert not p.errors, p.errors
        st = Storage(db)
        j = next(j for j in st.judges() if j.name == "quickreader")
        assert ProtocolRecords(st).judge_protocol(j.id).exit_answer == "the arrows were clear"
        assert ProtocolRecords(st).judge_protocol(j.id).qualified is True
        st.close()
    finally:
        p.close()


def test_a_failed_qualification_is_thanked_with_the_fail_code(study, browser):
    server, db = study
    p = Participant(browser, server, "careless")
    try:
        p.open()
        p.wait_visible("instructions")
        p.page.click("#instructions-close")
        _practice(p, db, far=True)
        p.wait_visible("finished")
        assert "Thank you" in p.text("finished-title")
        assert "too far from the expected scores" in p.text("finished-message")
        assert p.text("completion-code") == "FAIL-CODE"
        p.page.wait_for_url(SITE + "?cc=FAIL-CODE", timeout=TIMEOUT_MS)
        st = Storage(db)
        jid = next(j.id for j in st.judges() if j.name == "careless")
        assert not [r for r in st.effective_scores() if r.judge_id == jid]
        st.close()
    finally:
        p.close()


def test_cant_judge_spam_earns_no_code_and_the_same_pid_resumes(study, browser):
    server, db = study
    p = Participant(browser, server, "spammer")
    try:
        p.open()
        p.wait_visible("instructions")
        p.page.click("#instructions-close")
        _practice(p, db)
        p.wait_text("progress", r"^1 of 5$")
        assert p.text("cant-left") == "(1 left)"  # 20% of 5
        for _ in range(4):
            p.page.keyboard.press("s")
            p.page.wait_for_timeout(300)
        p.wait_text("status", "used all your")
        assert p.page.is_disabled("#cant")
        assert not p.visible("completion") and p.visible("task")
        assert p.text("progress") == "2 of 5"
        n_judges = len(Storage(db).judges())
        # the same PID in another browser: the same judge, straight back to the walk
        again = Participant(browser, server, "spammer")
        try:
            again.open()
            again.wait_visible("task")
            assert again.text("progress") == "2 of 5"
            assert not again.visible("instructions")
        finally:
            again.close()
        assert len(Storage(db).judges()) == n_judges
        _no_gold_named(p, db)
    finally:
        p.close()


def test_the_phone_shows_the_instructions_and_examples(study, browser):
    server, _db = study
    p = Participant(browser, server, "phoneuser", 390, 844, phone=True)
    try:
        p.open()
        p.wait_visible("instructions")
        assert p.page.evaluate("document.documentElement.scrollWidth") <= 390
        box = p.page.locator("#anchors figure").first.bounding_box()
        assert box["width"] >= 150
        p.page.wait_for_timeout(300)
        if os.environ.get("DMIRL_SCREENSHOT_DIR"):
            p.page.screenshot(path=os.path.join(os.environ["DMIRL_SCREENSHOT_DIR"],
                                                "judge_instructions_phone.png"))
        p.page.click("#instructions-close")
        p.wait_visible("practice-note")
        assert p.page.evaluate("document.documentElement.scrollWidth") <= 390
        # a practice answer by touch: tap the scale, wait, tap Submit; the feedback and
        # its Next button are then on screen, not above it
        p.page.wait_for_timeout(MIN_VIEW * 1000 + 100)
        box = p.page.locator("#score-range").bounding_box()
        p.page.touchscreen.tap(box["x"] + 0.75 * box["width"], box["y"] + box["height"] / 2)
        assert p.text("score-value") != "not set"
        p.page.locator("#submit").tap()
        p.wait_visible("feedback")
        p.page.wait_for_timeout(300)
        shown = p.page.evaluate("""() => { const r = document.getElementById('feedback-next')
            .getBoundingClientRect(); return r.top >= 0 && r.bottom <= window.innerHeight; }""")
        if os.environ.get("DMIRL_SCREENSHOT_DIR"):
            p.page.screenshot(path=os.path.join(os.environ["DMIRL_SCREENSHOT_DIR"],
                                                "judge_practice_phone.png"))
        assert shown, "the practice feedback's Next button is off screen on a phone"
        assert not p.errors, p.errors
    finally:
        p.close()
