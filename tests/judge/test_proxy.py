"""Behind a reverse proxy: links only from --base-url, a path prefix, the access log, and
a judge scoring in Chromium through nginx with TLS under ``/study/``."""

from __future__ import annotations

import io
import logging
import os
import re
import shutil
import subprocess
import time

import pytest
from fastapi.testclient import TestClient

from dmirl.judge.app import create_app
from dmirl.judge.links import absolute, check_base_url, check_root_path
from dmirl.judge.middleware import redact_path

from .browsing import CHROMIUM, launch_chromium
from .conftest import Server, free_port, join, make_study


def test_absolute_joins_base_and_path_and_checks_them():
    assert absolute("https://example.org/study/", "/join/abc") == \
        "https://example.org/study/join/abc"
    assert absolute("http://127.0.0.1:8000", "join/x") == "http://127.0.0.1:8000/join/x"
    for bad in ("example.org", "ftp://x", "https://x/?q=1", "https://x/#f"):
        with pytest.raises(ValueError, match="--base-url"):
            check_base_url(bad)
    assert check_root_path("study/") == "/study" and check_root_path("/") == ""
    with pytest.raises(ValueError, match="--root-path"):
        check_root_path("/a?b")


@pytest.fixture
def study(sqlite_url):
    st = make_study(sqlite_url, n=4, k=1)
    yield st
    st.close()


def _invite(app, admin, headers=None, root=""):
    c = TestClient(app)
    csrf = join(c, "http://testserver" + root, admin)
    r = c.post(root + "/admin/api/judges", json={"name": "bo"},
               headers={"X-CSRF-Token": csrf, **(headers or {})})
    assert r.status_code == 200, r.text
    return r.json()["link"]


def test_invite_links_come_from_the_base_url_never_the_host_header(study):
    admin = study.add_admin()
    app = create_app(study, refit=False, base_url="https://judge.example.org/study")
    link = _invite(app, admin, {"Host": "evil.example"})
    assert link.startswith("https://judge.example.org/study/join/")
    assert "evil" not in link
    # without a base URL the link is root-relative, still not the Host header's
    app = create_app(study, refit=False, root_path="/p")
    link = _invite(app, admin, {"Host": "evil.example"}, root="/p")
    assert re.fullmatch(r"/p/join/[A-Za-z0-9_\-]+", link), link


def test_every_url_of_the_pages_starts_with_the_root_path(study):
    _, token = study.add_judge("ada")
    admin = study.add_admin()
    app = create_app(study, refit=False, root_path="/study")
    c = TestClient(app)
    r = c.get(f"/study/join/{token}")
    assert r.status_code == 200 and 'url=/study/judge"' in r.text
    assert "Path=/study;" in r.headers["set-cookie"]
    page = c.get("/study/judge").text
    assert '"root": "/study"' in page
    urls = re.findall(r'(?:href|src)="([^"]+)"', page)
    # in-page anchors ("#") never reach the server; every other URL is under the prefix
    assert urls and all(u.startswith(("/study/", "#")) for u in urls), urls
    a = TestClient(app)
    a.get(f"/study/join/{admin}")
    admin_page = a.get("/study/admin").text
    urls = re.findall(r'(?:href|src)="([^"]+)"', admin_page)
    assert urls and all(u.startswith("/study/") for u in urls), urls
    # the scripts build every URL from boot.root
    for name in ("judge.js", "admin.js"):
        js = c.get(f"/study/static/{name}").text
        assert not re.search(r'fetch\("/', js) and not re.search(r"= `/", js), name


def test_access_log_has_one_redacted_line_per_request(study):
    _, token = study.add_judge("ada")
    buf = io.StringIO()
    logger = logging.getLogger("test.access")
    logger.handlers[:] = [logging.StreamHandler(buf)]
    logger.setLevel(logging.INFO)
    logger.propagate = False
    app = create_app(study, refit=False, access_log=logger)
    c = TestClient(app)
    c.get(f"/join/{token}?PROLIFIC_PID=secret")
    c.get("/nothing")
    lines = buf.getvalue().splitlines()
    assert len(lines) == 2
    assert re.fullmatch(r"\S+Z GET /join/\*\*\* 200 \d+\.\dms", lines[0]), lines[0]
    assert re.fullmatch(r"\S+Z GET /nothing 404 \d+\.\dms", lines[1]), lines[1]
    assert token not in buf.getvalue() and "secret" not in buf.getvalue()
    assert redact_path("/join/abc/def") == "/join/***/def"


NGINX = "/usr/sbin/nginx"


def _need(path, package):
    if not os.path.exists(path):
        if os.environ.get("CI") == "true":
            pytest.fail(f"{path} is missing: .ci/run installs {package}")
        pytest.skip(f"{path} is missing (apt-get install -y {package})")


@pytest.fixture
def nginx(tmp_path):
    """An nginx with a self-signed certificate on 127.0.0.1; ``start(app_port)``."""
    _need(NGINX, "nginx")
    if shutil.which("openssl") is None:
        pytest.skip("openssl is missing")
    d = tmp_path / "nginx"
    d.mkdir()
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout",
                    str(d / "k.pem"), "-out", str(d / "c.pem"), "-days", "1", "-subj",
                    "/CN=127.0.0.1"], check=True, capture_output=True)
    port = free_port()
    procs = []

    def start(app_port):
        conf = d / "nginx.conf"
        conf.write_text(NGINX_CONF.format(d=d, port=port, app=app_port))
        p = subprocess.Popen([NGINX, "-c", str(conf), "-p", str(d)],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        procs.append(p)
        import httpx
        for _ in range(100):
            try:
                httpx.get(f"https://127.0.0.1:{port}/", verify=False, timeout=1)
                return f"https://127.0.0.1:{port}"
            except httpx.HTTPError:
                if p.poll() is not None:
                    raise RuntimeError(f"nginx exited: {p.stderr.read().decode()}") from None
                time.sleep(0.1)
        raise RuntimeError("nginx did not come up")

    yield start
    for p in procs:
        p.terminate()
        p.wait(10)


NGINX_CONF = """
daemon off;
pid {d}/nginx.pid;
error_log {d}/error.log;
events {{ worker_connections 64; }}
http {{
  access_log {d}/access.log;
  client_body_temp_path {d}/body; proxy_temp_path {d}/proxy;
  fastcgi_temp_path {d}/fcgi; uwsgi_temp_path {d}/uwsgi; scgi_temp_path {d}/scgi;
  server {{
    listen 127.0.0.1:{port} ssl;
    ssl_certificate {d}/c.pem;
    ssl_certificate_key {d}/k.pem;
    location /study/ {{
      proxy_pass http://127.0.0.1:{app}/;
      proxy_set_header Host $http_host;
      proxy_set_header X-Forwarded-For $proxy_add_x_forwarded_for;
      proxy_set_header X-Forwarded-Proto https;
    }}
  }}
}}
"""


@pytest.mark.slow
def test_a_judge_scores_through_nginx_with_tls_under_a_prefix(tmp_path, tmp_log, nginx):
    sync_api = pytest.importorskip("playwright.sync_api")
    _need(CHROMIUM, "chromium")
    import httpx

    from dmirl.judge.storage import Storage

    db = tmp_path / "study.sqlite"
    st = make_study(str(db), n=4, k=1, tasks_per_judge=4)
    _, token = st.add_judge("ada")
    admin = st.add_admin()
    st.close()
    app_port = free_port()
    proxy_port_holder = {}
    base = nginx(app_port)
    proxy_port_holder["base"] = base
    access = tmp_path / "access.log"
    server = Server(db, port=app_port, log=tmp_log, args=[
        "--root-path", "/study", "--base-url", f"{base}/study", "--secure-cookies",
        "--access-log", str(access)]).start()
    try:
        # an invitation made through the proxy with a forged Host names the base URL
        with httpx.Client(verify=False) as c:
            r = c.get(f"{base}/study/join/{admin}")
            assert r.status_code == 200
            page = c.get(f"{base}/study/admin")
            csrf = re.search(r'"csrf": "([^"]+)"', page.text).group(1)
            r = c.post(f"{base}/study/admin/api/judges", json={"name": "bo"},
                       headers={"X-CSRF-Token": csrf, "Host": "evil.example"})
            assert r.json()["link"].startswith(f"{base}/study/join/"), r.text
        with sync_api.sync_playwright() as p:
            browser = launch_chromium(p)
            ctx = browser.new_context(ignore_https_errors=True, bypass_csp=True,
                                      viewport={"width": 1280, "height": 1000})
            page = ctx.new_page()
            page.goto(f"{base}/study/join/{token}")
            page.wait_for_url(re.compile(r".*/study/judge$"))
            cookie = [c for c in ctx.cookies() if c["name"] == "dmirl_judge"][0]
            assert cookie["secure"] and cookie["httpOnly"] and cookie["path"] == "/study"
            page.wait_for_selector("#instructions:not([hidden])")  # the instructions first
            page.click("#instructions-close")
            page.wait_for_selector("#path")
            for i in range(2):
                page.keyboard.press(str(3 + i))
                page.keyboard.press("Enter")
                page.wait_for_function(f"document.getElementById('progress').textContent "
                                       f"=== '{i + 2} of 4'")
            browser.close()
    finally:
        server.stop()
    st = Storage(db)
    try:
        assert sorted(r.value for r in st.effective_scores()) == [3.0, 4.0]
    finally:
        st.close()
    log = access.read_text()
    assert "GET /study/join/*** 200" in log and token not in log
    assert re.search(r"POST /study/api/score 200 \d", log)
