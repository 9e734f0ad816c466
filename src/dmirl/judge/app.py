"""The judge web app (FastAPI): the judge's page, the admin results page, and their API.

:func:`create_app` builds the app's context (:class:`~dmirl.judge.deps.AppContext`),
mounts the routers of :mod:`dmirl.judge.routes` and answers refused requests.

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

import logging
import time
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from .assignment import Assigner
from .deps import ADMIN_COOKIE, JUDGE_COOKIE, AppContext, JudgeAppError
from .links import check_base_url, check_root_path
from .middleware import AccessLog, RootPath, access_logger
from .results import Refitter
from .routes import ROUTERS
from .storage import Storage, StudyError
from .study import Study

__all__ = ["create_app", "JudgeAppError", "JUDGE_COOKIE", "ADMIN_COOKIE"]


def create_app(db, *, clock=time.time, strategy=None, rng=None, max_body: int = 4096,
               refit: bool = True, refit_poll: float = 0.5, secure_cookies: bool = False,
               lease=None, base_url: str | None = None, root_path: str = "",
               access_log=None, session_ttl: float = 86400.0, loop=None) -> FastAPI:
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
    refit_poll : float
        Seconds between the refit thread's looks for new scores.
    secure_cookies : bool
        Mark the session cookies ``Secure`` (serving behind HTTPS).
    lease : float, optional
        Claim lease in seconds, instead of the study's.
    base_url : str, optional
        The study's public URL (``https://example.org/study``): the only source of
        the absolute links the app makes (:func:`dmirl.judge.links.absolute`);
        without it, the links it makes are root-relative. Never the ``Host`` header.
    root_path : str
        Serve under a path prefix (``/study``) behind a reverse proxy; every URL of
        the pages and scripts starts with it.
    access_log : str or logging.Logger, optional
        One line per request (:mod:`dmirl.judge.middleware`): ``"-"`` for stderr,
        a file path, or a logger; None: no access log.
    session_ttl : float
        Seconds a session lives after its last use (sliding; default 24 h).
    loop : str or LoopSpec, optional
        The live loop (``every=M,add=K,source=...``, :mod:`dmirl.judge.loop`): after
        every M scores, K new items from the latest fit join the pool.
    """
    root = check_root_path(root_path)
    if base_url is not None:
        base_url = check_base_url(base_url)
    storage = db if isinstance(db, Storage) else Storage(db)
    study = Study(storage)
    cfg = study.config
    refitter = Refitter(storage, study, poll=refit_poll)
    assigner = Assigner(storage, study.psi, cfg["lease_seconds"] if lease is None else lease,
                        study.quota(), cfg.get("gold_rate", 0.0), strategy,
                        model=refitter.model, rng=rng,
                        mdp=None if strategy is None else study.mdp)
    from .loop import SPEC_KEY, LiveLoop

    if loop is not None:
        live = LiveLoop(storage, study, loop, assigner,
                        seed=rng if isinstance(rng, int) else None)
        refitter.on_poll, refitter.on_fit = live.sync, live.after_fit
    storage.set_state(SPEC_KEY, "" if loop is None else live.spec.to_text())
    ctx = AppContext(storage, study, refitter, assigner, clock=clock, max_body=max_body,
                     secure_cookies=secure_cookies, root=root, base_url=base_url,
                     session_ttl=session_ttl)

    @asynccontextmanager
    async def lifespan(app):
        if refit:
            refitter.start()
        yield
        refitter.stop()

    app = FastAPI(title="dmirl judge", docs_url=None, redoc_url=None, openapi_url=None,
                  lifespan=lifespan)
    app.state.ctx = ctx
    app.state.storage, app.state.study, app.state.refitter = storage, study, refitter
    app.state.assigner = assigner
    for router in ROUTERS:
        app.include_router(router)
    _answer_refusals(app, ctx)
    if access_log is not None:
        logger = access_log if isinstance(access_log, logging.Logger) \
            else access_logger(str(access_log))
        app.add_middleware(AccessLog, logger=logger)
    if root:  # outermost: the access log sees the prefixed path
        app.add_middleware(RootPath, root_path=root)
    return app


def _wants_json(request) -> bool:
    path, root = request.scope.get("path", ""), request.scope.get("root_path", "")
    if root and path.startswith(root):
        path = path[len(root):]
    return path.startswith(("/api/", "/admin/api/")) or request.method == "POST"


def _answer_refusals(app: FastAPI, ctx: AppContext) -> None:
    """Errors are 4xx JSON ``{"ok": false, "error": message}`` for the API and POSTs,
    an error page for pages."""

    @app.exception_handler(JudgeAppError)
    async def _app_error(request, exc):
        if _wants_json(request):
            return JSONResponse({"ok": False, "error": exc.message}, status_code=exc.status,
                                headers={"Cache-Control": "no-store"})
        return ctx.error_page(exc.status, exc.message)

    @app.exception_handler(StudyError)
    async def _study_error(request, exc):
        return JSONResponse({"ok": False, "error": str(exc)}, status_code=exc.status,
                            headers={"Cache-Control": "no-store"})

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(request, exc):
        msg = {404: "no such page", 405: "method not allowed"}.get(exc.status_code,
                                                                     str(exc.detail))
        if _wants_json(request):
            return JSONResponse({"ok": False, "error": msg}, status_code=exc.status_code)
        return ctx.error_page(exc.status_code, msg)
