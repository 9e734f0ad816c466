"""The judge web app (FastAPI): the judge's page, the admin results page, and their API.

Security model (docs/judge.md):

* Every page and API call needs a session made from a judge or admin token.
  ``GET /join/{token}`` checks the token, stores a random session id server-side
  (only its hash), sets it as an HttpOnly, SameSite=Strict cookie, and sends the
  browser on to ``/judge`` or ``/admin`` -- URLs without the token -- with a
  same-site redirect page (a 303 from a link clicked in a web mail would be a
  cross-site navigation on which a Strict cookie is not sent).
* Identity comes only from the session: request bodies carry no judge id. A
  judge can score only trajectories it holds a live claim on.
* Every state-changing request is a POST with a JSON body of at most
  ``max_body`` bytes and the session's CSRF token in the ``X-CSRF-Token`` header.
* All text is rendered by Jinja2 with autoescaping, data for the scripts is
  embedded as escaped JSON, and the Content-Security-Policy forbids inline
  scripts, so a judge name such as ``<script>`` is shown as text.
* Errors are 4xx JSON ``{"ok": false, "error": message}`` and change nothing.
"""

from __future__ import annotations

import contextlib
import hmac
import io
import json
import logging
import re
import threading
import time
from contextlib import asynccontextmanager
from importlib import resources

from fastapi import FastAPI, Request
from fastapi.responses import HTMLResponse, JSONResponse, Response
from jinja2 import Environment, FileSystemLoader, select_autoescape
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

from .assignment import Assigner
from .export import write_scores_csv
from .results import CALIBRATIONS, Refitter
from .storage import Storage, StudyError
from .study import Study

__all__ = ["create_app", "JudgeAppError"]

log = logging.getLogger("dmirl.judge")

JUDGE_COOKIE = "dmirl_judge"
ADMIN_COOKIE = "dmirl_admin"
_CSID = re.compile(r"^[A-Za-z0-9_.:\-]{1,100}$")
_STATIC = {"judge.js": "text/javascript", "admin.js": "text/javascript",
           "style.css": "text/css"}
_CSP = ("default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self'; "
        "connect-src 'self'; form-action 'self'; frame-ancestors 'none'; base-uri 'none'")


class JudgeAppError(Exception):
    """A refused request: an HTTP status and a clear one-line message."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status
        self.message = message


def _package_dir(name):
    return str(resources.files("dmirl.judge").joinpath(name))


def create_app(db, *, clock=time.time, strategy=None, rng=None, max_body: int = 4096,
               refit: bool = True, refit_poll: float = 0.5, secure_cookies: bool = False,
               lease=None) -> FastAPI:
    """Build the app for a study database.

    Parameters
    ----------
    db : Storage, str or path
        The study (``dmirl judge init``): a :class:`~dmirl.judge.storage.Storage`,
        an SQLAlchemy URL or an SQLite path.
    clock : callable returning seconds
        Time source for leases and the undo window (tests pass a fake one).
    strategy : object with ``select(pool, scored, model, b, rng)``, optional
        The assignment order (:mod:`dmirl.judge.assignment`); random by default.
    rng : Generator, int or None
    max_body : int
        Largest accepted request body in bytes (413 beyond).
    refit : bool
        Run the background refit thread (the results page).
    secure_cookies : bool
        Mark the session cookies ``Secure`` (serving behind HTTPS).
    lease : float, optional
        Claim lease in seconds, instead of the study's.
    """
    storage = db if isinstance(db, Storage) else Storage(db)
    study = Study(storage)
    cfg = study.config
    refitter = Refitter(storage, study, poll=refit_poll)
    assigner = Assigner(storage, study.psi, cfg["lease_seconds"] if lease is None else lease,
                        study.quota(), cfg.get("gold_rate", 0.0), strategy,
                        model=lambda: refitter.latest_model, rng=rng)
    env = Environment(loader=FileSystemLoader(_package_dir("templates")),
                      autoescape=select_autoescape(["html"], default=True))
    static = {name: resources.files("dmirl.judge").joinpath("static", name).read_bytes()
              for name in _STATIC}
    assign_lock = threading.Lock()

    @asynccontextmanager
    async def lifespan(app):
        if refit:
            refitter.start()
        yield
        refitter.stop()

    app = FastAPI(title="dmirl judge", docs_url=None, redoc_url=None, openapi_url=None,
                  lifespan=lifespan)
    app.state.storage, app.state.study, app.state.refitter = storage, study, refitter
    app.state.assigner = assigner

    # ------------------------------------------------------------------ helpers
    def page(name, status=200, **ctx):
        html = env.get_template(name).render(title=cfg["title"], **ctx)
        return HTMLResponse(html, status_code=status, headers=_security_headers())

    def error_page(status, message):
        return page("error.html", status=status, status_code=status, message=message)

    def session_of(request, cookie):
        sid = request.cookies.get(cookie)
        if not sid or len(sid) > 200:
            return None
        return storage.session(sid)

    def need_judge(request):
        s = session_of(request, JUDGE_COOKIE)
        if s is None or s.judge_id is None:
            if session_of(request, ADMIN_COOKIE) is not None:
                raise JudgeAppError(403, "this is an admin session; judges' pages need a "
                                         "judge's invitation link")
            raise JudgeAppError(401, "no judge session: open the invitation link you were given")
        return s

    def need_admin(request):
        s = session_of(request, ADMIN_COOKIE)
        if s is None or not s.is_admin:
            if session_of(request, JUDGE_COOKIE) is not None:
                raise JudgeAppError(403, "admin pages need the admin link; a judge's "
                                         "invitation does not open them")
            raise JudgeAppError(401, "no admin session: open the admin link")
        return s

    def need_any(request):
        for cookie in (JUDGE_COOKIE, ADMIN_COOKIE):
            s = session_of(request, cookie)
            if s is not None:
                return s
        raise JudgeAppError(401, "no session: open the invitation link you were given")

    def check_csrf(request, s):
        got = request.headers.get("x-csrf-token", "")
        if not got:
            raise JudgeAppError(403, "missing CSRF token (X-CSRF-Token header); reload the page")
        if not hmac.compare_digest(got.encode(), s.csrf.encode()):
            raise JudgeAppError(403, "wrong CSRF token; reload the page")

    async def json_body(request):
        ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
        if ctype != "application/json":
            raise JudgeAppError(415, "expected a JSON body (Content-Type: application/json)")
        length = request.headers.get("content-length")
        if length is not None:
            try:
                n = int(length)
            except ValueError:
                raise JudgeAppError(400, "malformed Content-Length header") from None
            if n > max_body:
                raise JudgeAppError(413, f"request body too large ({n} bytes; at most "
                                         f"{max_body})")
        chunks, size = [], 0
        async for chunk in request.stream():
            size += len(chunk)
            if size > max_body:
                raise JudgeAppError(413, f"request body too large (over {max_body} bytes)")
            chunks.append(chunk)
        try:
            data = json.loads(b"".join(chunks).decode("utf-8")) if size else {}
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise JudgeAppError(400, f"malformed JSON body: {exc}") from None
        if not isinstance(data, dict):
            raise JudgeAppError(400, "the JSON body must be an object")
        return data

    def csid_of(data):
        csid = data.get("client_submission_id")
        if not isinstance(csid, str) or not _CSID.match(csid):
            raise JudgeAppError(422, "client_submission_id: expected 1-100 characters of "
                                     "letters, digits, '_', '-', '.', ':'")
        return csid

    def trajectory_of(data):
        ext = data.get("trajectory_id")
        if not isinstance(ext, str) or not ext or len(ext) > 200:
            raise JudgeAppError(422, "trajectory_id: expected the id of the trajectory shown")
        row = storage.trajectory_by_ext(ext)
        if row is None:
            raise JudgeAppError(404, f"trajectory_id: no trajectory {ext[:60]!r} in this study")
        return row

    consented = set()  # consent is never withdrawn here: remember it, skip the query

    def consent_ok(judge_id):
        if cfg.get("consent_text") and judge_id not in consented:
            j = storage.judge(judge_id)
            if j.consent_at is None:
                raise JudgeAppError(403, "consent: please read and accept the consent text first")
            consented.add(judge_id)

    def ok(data, status=200, replayed=False):
        headers = {"Cache-Control": "no-store"}
        if replayed:
            headers["Idempotent-Replay"] = "true"
        return JSONResponse(data, status_code=status, headers=headers)

    def task_payload(judge_id):
        now = clock()
        with assign_lock if storage.is_sqlite else contextlib.nullcontext():
            claim, reason, done = assigner.next_claim(judge_id, now, with_done=True)
        out = {"ok": True, "progress": {"done": done, "total": assigner.quota}}
        if claim is None:
            out["state"] = "done" if reason == "quota" or done > 0 else "empty"
            out["completion_code"] = cfg.get("completion_code") if done > 0 else None
            out["message"] = ("Thank you: you have scored your share." if reason == "quota"
                              else "There is nothing left to score right now. Thank you!")
            return out
        out["state"] = "task"
        out["task"] = {"trajectory_id": claim.ext_id, "cells": study.cells(claim.trajectory_id),
                       "lease_expires_in": round(claim.lease_expires_at - now, 1)}
        return out

    # ---------------------------------------------------------- error handlers
    def wants_json(request):
        return request.url.path.startswith(("/api/", "/admin/api/")) or \
            request.method == "POST"

    @app.exception_handler(JudgeAppError)
    async def _app_error(request, exc):
        if wants_json(request):
            return JSONResponse({"ok": False, "error": exc.message}, status_code=exc.status,
                                headers={"Cache-Control": "no-store"})
        return error_page(exc.status, exc.message)

    @app.exception_handler(StudyError)
    async def _study_error(request, exc):
        return JSONResponse({"ok": False, "error": str(exc)}, status_code=exc.status,
                            headers={"Cache-Control": "no-store"})

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(request, exc):
        msg = {404: "no such page", 405: "method not allowed"}.get(exc.status_code,
                                                                     str(exc.detail))
        if wants_json(request):
            return JSONResponse({"ok": False, "error": msg}, status_code=exc.status_code)
        return error_page(exc.status_code, msg)

    # ------------------------------------------------------------------- pages
    @app.get("/")
    def root():
        return error_page(401, "This is a dmirl judge server: open the invitation link you "
                               "were given.")

    @app.get("/join/{token}")
    def join(token: str, request: Request):
        who = storage.principal_for_token(token) if len(token) < 200 else None
        if who is None:
            raise JudgeAppError(403, "unknown invitation link (check that it was copied "
                                     "whole)")
        kind, judge_id = who
        sid, _ = storage.new_session(judge_id, kind == "admin")
        if kind == "judge":
            params = {}
            for name in cfg.get("param_names", []):
                val = request.query_params.get(name)
                if val is not None:
                    params[name] = val[:200]
            if params:
                storage.set_judge_params(judge_id, params)
        target = "/judge" if kind == "judge" else "/admin"
        resp = page("join.html", target=target)
        resp.set_cookie(JUDGE_COOKIE if kind == "judge" else ADMIN_COOKIE, sid,
                        httponly=True, samesite="strict", secure=secure_cookies, path="/")
        resp.headers["Referrer-Policy"] = "no-referrer"
        resp.headers["Cache-Control"] = "no-store"
        return resp

    @app.get("/judge")
    def judge_page(request: Request):
        s = need_judge(request)
        j = storage.judge(s.judge_id)
        boot = {"csrf": s.csrf, "scale": study.scale.to_dict(), "cell": study.cell,
                "width": study.width, "height": study.height,
                "undo_window": float(cfg["undo_window"]),
                "consent_required": bool(cfg.get("consent_text")) and j.consent_at is None}
        return page("judge.html", boot=boot, consent_text=cfg.get("consent_text"),
                    judge_name=j.name, scale=study.scale,
                    img_w=study.width * study.cell, img_h=study.height * study.cell)

    @app.get("/image.png")
    def image(request: Request):
        need_any(request)
        return Response(study.image_png, media_type="image/png",
                        headers={"Cache-Control": "private, max-age=3600"})

    @app.get("/static/{name}")
    def static_file(name: str, request: Request):
        need_any(request)
        if name not in _STATIC:
            raise JudgeAppError(404, "no such file")
        return Response(static[name], media_type=_STATIC[name],
                        headers={"Cache-Control": "private, max-age=600"})

    # --------------------------------------------------------------- judge API
    @app.post("/api/next")
    async def api_next(request: Request):
        s = need_judge(request)
        check_csrf(request, s)
        await json_body(request)
        await run_in_threadpool(consent_ok, s.judge_id)
        return ok(await run_in_threadpool(task_payload, s.judge_id))

    @app.post("/api/consent")
    async def api_consent(request: Request):
        s = need_judge(request)
        check_csrf(request, s)
        data = await json_body(request)
        if data.get("agree") is not True:
            raise JudgeAppError(422, "agree: must be true to give consent")
        await run_in_threadpool(storage.record_consent, s.judge_id, clock())
        return ok({"ok": True})

    @app.post("/api/score")
    async def api_score(request: Request):
        s = need_judge(request)
        check_csrf(request, s)
        data = await json_body(request)
        csid = csid_of(data)
        try:
            value = study.scale.check(data.get("value"))
        except ValueError as exc:
            raise JudgeAppError(422, str(exc)) from None

        def work():
            consent_ok(s.judge_id)
            row = trajectory_of(data)
            return storage.submit_score(s.judge_id, row.id, value, csid, clock())

        ack, replayed = await run_in_threadpool(work)
        refitter.poke()
        return ok(ack, replayed=replayed)

    @app.post("/api/cant-judge")
    async def api_cant(request: Request):
        s = need_judge(request)
        check_csrf(request, s)
        data = await json_body(request)
        csid = csid_of(data)

        def work():
            consent_ok(s.judge_id)
            row = trajectory_of(data)
            return storage.submit_cant_judge(s.judge_id, row.id, csid, clock())

        ack, replayed = await run_in_threadpool(work)
        return ok(ack, replayed=replayed)

    @app.post("/api/undo")
    async def api_undo(request: Request):
        s = need_judge(request)
        check_csrf(request, s)
        data = await json_body(request)
        csid = csid_of(data)
        ack, replayed = await run_in_threadpool(
            storage.undo_last, s.judge_id, csid, clock(), float(cfg["undo_window"]),
            float(assigner.lease))
        refitter.poke()
        return ok(ack, replayed=replayed)

    # ------------------------------------------------------------------- admin
    @app.get("/admin")
    def admin_page(request: Request):
        s = need_admin(request)
        boot = {"csrf": s.csrf, "calibrations": list(CALIBRATIONS)}
        return page("admin.html", boot=boot, results=refitter.summary(),
                    judges=refitter.judge_table(), calibrations=CALIBRATIONS,
                    calibration=refitter.calibration, study=study.public_config(),
                    has_truth=study.true_reward is not None)

    @app.get("/admin/api/results")
    def admin_results(request: Request):
        need_admin(request)
        return ok({"ok": True, "results": refitter.summary(),
                   "judges": refitter.judge_table()})

    @app.get("/admin/reward.png")
    def admin_reward(request: Request):
        need_admin(request)
        png = refitter.png()
        return Response(png, media_type="image/png", headers={"Cache-Control": "no-store"})

    @app.post("/admin/api/calibration")
    async def admin_calibration(request: Request):
        s = need_admin(request)
        check_csrf(request, s)
        data = await json_body(request)
        mode = data.get("mode")
        if mode not in CALIBRATIONS:
            raise JudgeAppError(422, f"mode: expected one of {', '.join(CALIBRATIONS)}")
        refitter.set_calibration(mode)
        return ok({"ok": True, "mode": mode})

    @app.post("/admin/api/judges")
    async def admin_new_judge(request: Request):
        s = need_admin(request)
        check_csrf(request, s)
        data = await json_body(request)
        name = data.get("name")
        if not isinstance(name, str) or not name.strip() or len(name) > 200:
            raise JudgeAppError(422, "name: expected 1-200 characters")
        jid, token = await run_in_threadpool(storage.add_judge, name.strip())
        base = str(request.base_url).rstrip("/")
        return ok({"ok": True, "judge_id": jid, "name": name.strip(),
                   "link": f"{base}/join/{token}"})

    @app.get("/admin/export.csv")
    def admin_export(request: Request):
        need_admin(request)
        buf = io.StringIO()
        write_scores_csv(buf, storage)
        return Response(buf.getvalue(), media_type="text/csv",
                        headers={"Content-Disposition": 'attachment; filename="scores.csv"',
                                 "Cache-Control": "no-store"})

    return app


def _security_headers():
    return {"Content-Security-Policy": _CSP, "X-Content-Type-Options": "nosniff",
            "Referrer-Policy": "same-origin", "X-Frame-Options": "DENY",
            "Cache-Control": "no-store"}
