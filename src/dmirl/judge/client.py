"""A small HTTP client of the judge API (scripted judges, load tests, benchmarks).

It does what the judge's page does: open the invitation link (the session
cookie), read the CSRF token from the page, ask for the next task, submit
scores with a fresh ``client_submission_id`` and retry a submission with the
same id when the connection drops. Uses ``httpx``.
"""

from __future__ import annotations

import re
import secrets
import time

__all__ = ["JudgeClient"]


class JudgeClient:
    """One judge talking to a running server.

    Parameters
    ----------
    base : str
        ``http://127.0.0.1:8000``.
    token : str
        The judge's invitation token (the last part of its link).
    timeout : float
        Per-request timeout in seconds.
    """

    def __init__(self, base: str, token: str, timeout: float = 30.0):
        import httpx

        self.base = base.rstrip("/")
        self.http = httpx.Client(base_url=self.base, timeout=timeout)
        self.token = token
        self.csrf: str | None = None

    def login(self):
        r = self.http.get(f"/join/{self.token}")
        r.raise_for_status()
        page = self.http.get("/judge")
        page.raise_for_status()
        found = re.search(r'"csrf": "([^"]+)"', page.text)
        if found is None:
            raise RuntimeError("the judge page carries no CSRF token")
        self.csrf = found.group(1)
        return self

    def post(self, path, body):
        if self.csrf is None:
            raise RuntimeError("JudgeClient.post: log in first (login() reads the CSRF token)")
        return self.http.post(path, json=body, headers={"X-CSRF-Token": self.csrf})

    def next(self):
        """``(status, json)`` of ``POST /api/next``."""
        r = self.post("/api/next", {})
        return r.status_code, r.json()

    @staticmethod
    def new_id() -> str:
        return secrets.token_hex(12)

    def score(self, task_id, value, csid=None):
        """``(status, json, csid, seconds)`` of one score submission for the task
        ``task_id`` (the opaque id of ``next()``'s task)."""
        csid = csid or self.new_id()
        t0 = time.perf_counter()
        r = self.post("/api/score", {"task_id": task_id, "value": value,
                                     "client_submission_id": csid})
        return r.status_code, r.json(), csid, time.perf_counter() - t0

    def close(self):
        self.http.close()
