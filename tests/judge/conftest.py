"""Fixtures of the judge-app tests: small studies on SQLite (and PostgreSQL), servers.

PostgreSQL: set ``DMIRL_TEST_PG_URL`` to a server URL (``.ci/run`` starts one); the
``db_url`` fixture then runs each test on SQLite and on a fresh PostgreSQL
database. With ``CI=true`` and no URL, the PostgreSQL variants fail loudly
instead of being skipped.
"""

from __future__ import annotations

import os
import re
import secrets
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fastapi")
pytest.importorskip("sqlalchemy")

from dmirl.judge.scale import parse_scale  # noqa: E402
from dmirl.judge.storage import Storage  # noqa: E402
from dmirl.judge.study import new_study  # noqa: E402
from dmirl.mdp import grid_mdp  # noqa: E402
from dmirl.trajectories import rollout  # noqa: E402

PG_ENV = "DMIRL_TEST_PG_URL"

H, W, CELL = 8, 10, 12


def make_study(db, *, n=12, k=2, scale="0:10:0.5", gold=0, length=12, seed=0, min_view=0.0,
               **options):
    """A small study (8 x 10 cells) with ``n`` ordinary and ``gold`` gold trajectories
    (no minimum viewing time unless ``min_view`` says so).

    Returns the open :class:`Storage`.
    """
    rng = np.random.default_rng(seed)
    Phi = rng.dirichlet(np.ones(4) * 0.5, size=H * W)
    w = np.array([10.0, 1.0, -5.0, -10.0])
    R = Phi @ w
    image = rng.integers(0, 255, size=(H * CELL, W * CELL, 3), dtype=np.uint8)
    st = Storage(db, create=True)
    sc = parse_scale(scale)
    new_study(st, image=image, features=Phi, height=H, width=W, cell=CELL, gamma=0.9, scale=sc,
              k=k, true_reward=R, terrain_name="test", min_view=min_view, **options)
    mdp = grid_mdp(H, W, Phi, 0.9)
    trajs = rollout(mdp, "random", n + gold, length, rng=seed)
    ids = [f"t{i:03d}" for i in range(n)] + [f"g{i:03d}" for i in range(gold)]
    golds = [None] * n + [float(sc.lo + (sc.hi - sc.lo) * (i + 1) / (gold + 1))
                          for i in range(gold)]
    st.add_trajectories(ids, [list(t) for t in trajs], golds)
    return st


def scored_study(db, *, n=14, judges=4, k=3, seed=1):
    """A study of ``n`` walks, each scored by ``k`` of ``judges`` judges (true scores
    uniform on [1, 9], noise sd 1, rounded to halves), for the agreement tests."""
    st = make_study(db, n=n, k=k, tasks_per_judge=n)
    rng = np.random.default_rng(seed)
    truth = rng.uniform(1, 9, n)
    ids = [st.add_judge(f"j{i}")[0] for i in range(judges)]
    t = 2e9
    for tr in range(n):
        for jid in rng.choice(ids, k, replace=False):
            assert st.try_claim(int(jid), tr, t, 600) is not None
            v = float(np.clip(np.round(2 * (truth[tr] + rng.normal(0, 1))) / 2, 0, 10))
            st.submit_score(int(jid), tr, v, f"s{tr}-{jid}", t)
            t += 1
    return st


def _pg_database():
    import psycopg
    import sqlalchemy as sa

    base = os.environ.get(PG_ENV)
    if not base:
        if os.environ.get("CI") == "true":
            pytest.fail(f"{PG_ENV} is not set: .ci/run must start PostgreSQL for these tests")
        pytest.skip(f"PostgreSQL tests need {PG_ENV} (set by .ci/run)")
    url = sa.engine.make_url(base)
    name = f"dmirl_test_{secrets.token_hex(6)}"
    conninfo = dict(host=url.host, port=url.port, user=url.username, dbname=url.database,
                    password=url.password)
    with psycopg.connect(**{k: v for k, v in conninfo.items() if v is not None},
                         autocommit=True) as conn:
        conn.execute(f"CREATE DATABASE {name}")
    return str(url.set(database=name, drivername="postgresql+psycopg")), conninfo, name


def _drop_pg(conninfo, name):
    import psycopg

    with psycopg.connect(**{k: v for k, v in conninfo.items() if v is not None},
                         autocommit=True) as conn:
        conn.execute(f"DROP DATABASE IF EXISTS {name} WITH (FORCE)")


@pytest.fixture(params=["sqlite", "postgresql"])
def db_url(request, tmp_path):
    """A fresh, empty database URL: an SQLite file, then a PostgreSQL database."""
    if request.param == "sqlite":
        yield str(tmp_path / "study.sqlite")
        return
    url, conninfo, name = _pg_database()
    yield url
    _drop_pg(conninfo, name)


@pytest.fixture
def sqlite_url(tmp_path):
    return str(tmp_path / "study.sqlite")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """``dmirl judge serve`` as a subprocess on a loopback port."""

    def __init__(self, db, port=None, log=None, args=()):
        self.db, self.port = db, port or free_port()
        self.args = list(args)
        self.base = f"http://127.0.0.1:{self.port}"
        self.log = log
        self.proc = None

    def start(self, timeout=60):
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        out = open(self.log, "ab") if self.log else subprocess.DEVNULL
        self.proc = subprocess.Popen([sys.executable, "-m", "dmirl", "judge", "serve", "--db",
                                      str(self.db), "--port", str(self.port), *self.args],
                                     stdout=out, stderr=out, env=env)
        import httpx

        t0 = time.time()
        while time.time() - t0 < timeout:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}; log {self.log}")
            try:
                if httpx.get(self.base + "/", timeout=2).status_code == 401:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        raise RuntimeError("server did not come up")

    def kill9(self):
        self.proc.kill()  # SIGKILL
        self.proc.wait(10)

    def stop(self):
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)


def join(client, base, token):
    """Open an invitation link with an httpx client; returns the page's CSRF token."""
    r = client.get(f"{base}/join/{token}")
    assert r.status_code == 200, r.text
    page = client.get(f"{base}/judge" if "dmirl_judge" in client.cookies else f"{base}/admin")
    assert page.status_code == 200, page.text
    return re.search(r'"csrf": "([^"]+)"', page.text).group(1)


@pytest.fixture
def tmp_log(tmp_path) -> Path:
    return tmp_path / "server.log"


@pytest.fixture(scope="module")
def browser():
    """One headless chromium per test module (:func:`browsing.launch_chromium`)."""
    from .browsing import launch_chromium

    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as p:
        b = launch_chromium(p)
        try:
            yield b
        finally:
            b.close()
