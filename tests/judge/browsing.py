"""What the browser tests share: Debian's chromium launched by Playwright, and a wait
for an element's text."""

from __future__ import annotations

import os
import re
import time

import pytest

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
        "--disable-component-update", "--disable-sync"]


def launch_chromium(p):
    """Headless Debian chromium from a ``sync_playwright()`` context ``p``; a skip when it
    is missing (a failure on CI, where .ci/run installs it)."""
    if not os.path.exists(CHROMIUM):
        if os.environ.get("CI") == "true":
            pytest.fail(f"{CHROMIUM} is missing: .ci/run installs Debian's chromium")
        pytest.skip(f"{CHROMIUM} is missing (apt-get install -y chromium)")
    return p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)


def wait_text(page, id_: str, pattern: str, timeout_ms: float = 20000) -> str:
    """Poll ``#id_``'s text until it matches ``pattern``; the text, or AssertionError."""
    def text():
        return page.evaluate(f"document.getElementById('{id_}').textContent")

    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_ms / 1000:
        if re.search(pattern, text()):
            return text()
        page.wait_for_timeout(50)
    raise AssertionError(f"#{id_} never matched {pattern!r}; it says {text()!r}")
