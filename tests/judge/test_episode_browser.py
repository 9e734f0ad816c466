"""The episode player in a real browser (Debian's chromium driven by Playwright).

A FrozenLake (toy text) and a CartPole (classic control) study, each served by
``dmirl judge serve``: the frames advance while playing, stop on pause (space), step by
one on ``.`` and back on ``,``, follow the scrubber; CartPole plays near its 30 frames per
second; a score given with the keyboard is stored; the page fits a laptop and a phone
screen without sideways scrolling.

Writes screenshots to ``DMIRL_SCREENSHOT_DIR`` when set.
"""

from __future__ import annotations

import os
import re

import pytest

from dmirl.cli import main
from dmirl.judge.storage import Storage

from .conftest import Server

pytestmark = pytest.mark.slow

sync_api = pytest.importorskip("playwright.sync_api")
pytest.importorskip("pygame")

TIMEOUT_MS = 20000


def _study(tmp, name, args, n_judges=8):
    db = tmp / f"{name}.sqlite"
    assert main(["judge", "init", *args, "-k", "1", "--judges", "0", "--min-view", "0",
                 "--anchors", "2", "--db", str(db)]) == 0
    st = Storage(db)
    tokens = [st.add_judge(f"{name} {i}")[1] for i in range(n_judges)]
    st.close()
    return db, tokens


@pytest.fixture(scope="module")
def servers(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("episodes")
    fl = _study(tmp, "frozenlake", ["--env", "FrozenLake-v1", "--episodes", "8"])
    cp = _study(tmp, "cartpole", ["--env", "CartPole-v1", "--episodes", "8", "--max-steps",
                                  "120", "--features",
                                  "dmirl.integrations.episodes:raw_features"])
    out = {}
    try:
        for key, (db, tokens) in (("FrozenLake", fl), ("CartPole", cp)):
            out[key] = (Server(db, log=tmp / f"{key}.log").start(), iter(tokens), db)
        yield out
    finally:
        for server, _, _ in out.values():
            server.stop()


def _open(browser, server, token, width, height, phone=False):
    ctx = browser.new_context(viewport={"width": width, "height": height}, is_mobile=phone,
                              has_touch=phone)
    ctx.set_default_timeout(TIMEOUT_MS)
    page = ctx.new_page()
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(f"{server.base}/join/{token}")
    page.wait_for_url(re.compile(r".*/judge$"))
    page.wait_for_selector("#instructions:not([hidden])")
    page.wait_for_selector(".anchor canvas[data-loaded=true]")  # the examples play too
    return ctx, page, errors


def _frame(page) -> int:
    return int(page.get_attribute("#player", "data-frame") or -1)


def _playing(page) -> bool:
    return page.get_attribute("#player", "data-playing") == "true"


@pytest.mark.parametrize("env", ["FrozenLake", "CartPole"])
def test_player_plays_pauses_steps_and_the_score_is_stored(servers, browser, env):
    server, tokens, db = servers[env]
    ctx, page, errors = _open(browser, server, next(tokens), 1366, 768)
    try:
        page.click("#instructions-close")
        page.wait_for_selector("#player[data-loaded=true]")
        n = int(page.get_attribute("#scrub", "max")) + 1
        assert n >= 2
        # FrozenLake plays at its own 4 frames per second, CartPole at 30
        page.select_option("#speed", "1")
        page.keyboard.press("r")
        page.wait_for_timeout(60)
        assert _playing(page)
        f0 = _frame(page)
        page.wait_for_timeout(350)
        f1 = _frame(page)
        assert f1 > f0 or f1 == n - 1, (f0, f1, n)  # the frames advance in play
        # a pause stops them
        page.keyboard.press("r")
        page.keyboard.press(" ")
        assert not _playing(page)
        stopped = _frame(page)
        page.wait_for_timeout(400)
        assert _frame(page) == stopped
        # . and , step by one
        page.keyboard.press("Home")  # the score's key: the player does not move
        assert _frame(page) == stopped
        target = min(stopped, n - 2)
        page.evaluate(f"document.getElementById('scrub').value = '{target}'; "
                      "document.getElementById('scrub').dispatchEvent(new Event('input'))")
        assert _frame(page) == target
        page.keyboard.press(".")
        assert _frame(page) == target + 1 and not _playing(page)
        page.keyboard.press(",")
        assert _frame(page) == target
        assert page.inner_text("#frame-no") == f"step {target} of {n - 1}"
        # the page names what it shows: an episode, not a walk
        assert "can't judge this episode" in page.inner_text(".keys")
        assert "walk" not in page.inner_text(".keys") + page.get_attribute("#cant", "title")
        # a score by keyboard is stored
        page.keyboard.press("7")
        page.keyboard.press("Enter")
        page.wait_for_selector("#status:has-text('Saved'), #page-status:has-text('Saved')",
                               state="attached")
        said = page.evaluate("(document.getElementById('status') || {}).textContent || ''")
        assert said in ("", "Saved: 7 for the last episode."), said  # the last task ends the page
        st = Storage(db)
        try:
            assert [r.value for r in st.effective_scores()][-1] == 7.0
        finally:
            st.close()
        assert not errors, errors
    finally:
        ctx.close()


def test_cartpole_plays_at_30_frames_per_second(servers, browser):
    server, tokens, _ = servers["CartPole"]
    ctx, page, _ = _open(browser, server, next(tokens), 1280, 720)
    try:
        page.click("#instructions-close")
        page.wait_for_selector("#player[data-loaded=true]")
        n = int(page.get_attribute("#scrub", "max")) + 1
        # the rate at which new frames reach the canvas while the episode plays at 1x
        # (every frame was decoded before the first was shown)
        times = page.evaluate("""() => new Promise((done) => {
            const c = document.getElementById('player'); const t = [];
            const obs = new MutationObserver(() => t.push(performance.now()));
            obs.observe(c, {attributes: true, attributeFilter: ['data-frame']});
            document.getElementById('replay').click();
            setTimeout(() => { obs.disconnect(); done(t); }, 1500);
        })""")
        assert len(times) >= min(10, n - 1), times
        rate = (len(times) - 1) / ((times[-1] - times[0]) / 1000)
        print(f"CartPole: {len(times)} frames drawn at {rate:.1f} per second (30 wanted)")
        assert 20 <= rate <= 36, rate
    finally:
        ctx.close()


@pytest.mark.parametrize("size", [(1366, 768, False), (1280, 720, False), (390, 844, True)])
def test_episode_page_fits_the_screen(servers, browser, size):
    width, height, phone = size
    shots = os.environ.get("DMIRL_SCREENSHOT_DIR")
    for env in ("FrozenLake", "CartPole"):
        server, tokens, _ = servers[env]
        ctx, page, _ = _open(browser, server, next(tokens), width, height, phone)
        try:
            if shots:
                page.screenshot(path=os.path.join(shots, f"episode_{env}_instructions_"
                                                         f"{width}.png"))
            page.click("#instructions-close")
            page.wait_for_selector("#player[data-loaded=true]")
            page.wait_for_timeout(300)
            sw = page.evaluate("document.documentElement.scrollWidth")
            assert sw <= width, f"{env} at {width}: sideways scrolling ({sw} px)"
            box = page.locator("#player").bounding_box()
            assert box["width"] >= 0.5 * min(width, 600) and box["x"] >= 0
            if not phone:  # the player and the submit button without scrolling
                sub = page.locator("#submit").bounding_box()
                assert box["y"] + box["height"] <= height + 1
                assert sub["y"] + sub["height"] <= height + 1
            if shots:
                page.screenshot(path=os.path.join(shots, f"episode_{env}_{width}.png"))
        finally:
            ctx.close()
