"""What the judge app's routes share: the app's context and the request dependencies.

A route states what it needs as FastAPI dependencies, resolved in the order of its
parameters before its body runs:

* :func:`context` -- the :class:`AppContext` of the app (study, storage, settings);
* :func:`judge_session`, :func:`admin_session`, :func:`any_session` -- the
  session of the request's cookie, or 401/403;
* :func:`judge_post`, :func:`admin_post` -- the same, with the session's CSRF
  token checked against the ``X-CSRF-Token`` header (403);
* :func:`json_body` -- the JSON object of a POST, at most ``max_body`` bytes
  (415, 413, 400);
* :func:`submission_id` -- the body's ``client_submission_id`` (422).

A refused request raises :class:`JudgeAppError`, answered by the app's handler.
"""

from __future__ import annotations

import contextlib
import hmac
import json
import math
import re
import threading
from importlib import resources
from typing import Annotated, Any

from fastapi import Depends, Request
from fastapi.responses import HTMLResponse, JSONResponse
from jinja2 import Environment, FileSystemLoader, select_autoescape

from ..ratings.agreement import format_stat
from .links import absolute

__all__ = ["ADMIN_COOKIE", "JUDGE_COOKIE", "AppContext", "JudgeAppError", "admin_post",
           "admin_session", "any_session", "context", "json_body", "json_ok", "judge_post",
           "judge_session", "judge_score_post", "submission_id", "json_depth",
           "parse_json_object", "MAX_DEPTH", "MAX_NUMBER_CHARS", "POLL_AFTER", "session_of",
           "AdminPost", "AdminSession", "AnySession",
           "Body", "Context", "JudgePost", "JudgeScorePost", "JudgeSession", "SubmissionId"]

JUDGE_COOKIE = "dmirl_judge"
ADMIN_COOKIE = "dmirl_admin"
STATIC_FILES = {"judge.js": "text/javascript", "admin.js": "text/javascript",
                "player.js": "text/javascript", "scale.js": "text/javascript",
                "style.css": "text/css"}
#: Seconds after which the judge page asks again when paused or the pool is empty.
POLL_AFTER = 30
_CSID = re.compile(r"^[A-Za-z0-9_.:\-]{1,100}$")
_CSP = ("default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self'; "
        "connect-src 'self'; form-action 'self'; frame-ancestors 'none'; base-uri 'none'")


class JudgeAppError(Exception):
    """A refused request: an HTTP status and a clear one-line message."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status
        self.message = message


def security_headers() -> dict:
    """The headers of every HTML page (the CSP forbids inline scripts)."""
    return {"Content-Security-Policy": _CSP, "X-Content-Type-Options": "nosniff",
            "Referrer-Policy": "same-origin", "X-Frame-Options": "DENY",
            "Cache-Control": "no-store"}


def json_ok(data, status: int = 200, replayed: bool = False) -> JSONResponse:
    """A JSON answer that no cache keeps; ``Idempotent-Replay: true`` for a replay."""
    headers = {"Cache-Control": "no-store"}
    if replayed:
        headers["Idempotent-Replay"] = "true"
    return JSONResponse(data, status_code=status, headers=headers)


class AppContext:
    """What every request of one app reads.

    Parameters
    ----------
    storage : Storage
    study : Study
    refitter : Refitter
    assigner : Assigner
    clock : callable returning seconds
    max_body : int
        Largest accepted request body in bytes.
    secure_cookies : bool
    root : str
        The app's root path (``""`` or ``/prefix``); every URL of a page starts with it.
    base_url : str or None
        The study's public URL, the only source of absolute links
        (:func:`dmirl.judge.links.absolute`); None: links are root-relative.
    session_ttl : float
        Seconds a session lives after its last use.
    """

    def __init__(self, storage, study, refitter, assigner, *, clock, max_body: int,
                 secure_cookies: bool, root: str = "", base_url: str | None = None,
                 session_ttl: float = 86400.0):
        self.storage, self.study, self.cfg = storage, study, study.config
        self.refitter, self.assigner = refitter, assigner
        self.clock, self.max_body, self.secure_cookies = clock, int(max_body), secure_cookies
        self.root, self.base_url, self.session_ttl = root, base_url, float(session_ttl)
        package = resources.files("dmirl.judge")
        self.templates = Environment(loader=FileSystemLoader(str(package.joinpath("templates"))),
                                     autoescape=select_autoescape(["html"], default=True))
        self.templates.filters["stat"] = format_stat  # 1.84e-16 shows as 0
        self.static = {name: package.joinpath("static").joinpath(name).read_bytes()
                       for name in STATIC_FILES}
        self._assign_lock = threading.Lock()
        # consent is never withdrawn: remember it, skip the query
        self._consented: set[int] = set()

    def page(self, name: str, status: int = 200, **values) -> HTMLResponse:
        """The template ``name`` rendered with the study's title and the root path
        (``{{ root }}``, and ``"root"`` in the page's boot JSON)."""
        if "boot" in values:
            values["boot"] = {**values["boot"], "root": self.root}
        html = self.templates.get_template(name).render(title=self.cfg["title"],
                                                        root=self.root, **values)
        return HTMLResponse(html, status_code=status, headers=security_headers())

    def error_page(self, status: int, message: str) -> HTMLResponse:
        return self.page("error.html", status=status, status_code=status, message=message)

    def assigning(self):
        """Held while a claim is handed out: SQLite has one writer, so its claims queue
        here instead of on the database lock."""
        return self._assign_lock if self.storage.is_sqlite else contextlib.nullcontext()

    def study_gate(self, judge_id: int) -> dict | None:
        """The reply of ``/api/next`` when the study is paused or closed, else None.

        Paused: the judge keeps its claims and gets none, the page asks again after
        ``poll_after`` seconds. Closed: the completion page, with the completion code
        when the judge answered anything (the same policy as a finished share).
        """
        state = self.storage.study_state()
        if state == "open":
            return None
        done = self.storage.n_done(judge_id)
        out = {"ok": True, "state": state, "task": None, "completion_url": None,
               "progress": {"done": done, "total": self.assigner.quota}}
        if state == "paused":
            out.update(message="The study is paused for a moment; this page checks again "
                               "by itself.", completion_code=None, poll_after=POLL_AFTER)
        else:
            out.update(message="The study is closed. Thank you for taking part!",
                       completion_code=self.cfg.get("completion_code") if done > 0 else None,
                       poll_after=None)
        return out

    def check_not_closed(self) -> None:
        """409 once the study is closed (a late answer stores nothing)."""
        if self.storage.study_state() == "closed":
            raise JudgeAppError(409, "the study is closed; answers are no longer taken")

    def link(self, path: str) -> str:
        """The link of the app's ``path``: absolute under the base URL, else root-relative
        (never built from the request's ``Host`` header)."""
        return absolute(self.base_url, path) if self.base_url else self.root + path

    def check_consent(self, judge_id: int) -> None:
        """403 unless the judge has consented (when the study asks for consent)."""
        if self.cfg.get("consent_text") and judge_id not in self._consented:
            if self.storage.judge(judge_id).consent_at is None:
                raise JudgeAppError(403, "consent: please read and accept the consent text first")
            self._consented.add(judge_id)

    def trajectory_of(self, data: dict):
        """The trajectory row a body's ``trajectory_id`` names (422 or 404)."""
        ext = data.get("trajectory_id")
        if not isinstance(ext, str) or not ext or len(ext) > 200:
            raise JudgeAppError(422, "trajectory_id: expected the id of the trajectory shown")
        row = self.storage.trajectory_by_ext(ext)
        if row is None:
            raise JudgeAppError(404, f"trajectory_id: no trajectory {ext[:60]!r} in this study")
        return row


# -------------------------------------------------------------------- dependencies
async def context(request: Request) -> AppContext:
    return request.app.state.ctx


Context = Annotated[AppContext, Depends(context)]


def _session(request, ctx, cookie, touch=True):
    """The live session of the cookie (not ended, used within the TTL, not revoked)."""
    sid = request.cookies.get(cookie)
    if not sid or len(sid) > 200:
        return None
    return ctx.storage.live_session(sid, ctx.clock(), ctx.session_ttl, touch=touch)


def session_of(request: Request, ctx: AppContext, cookie: str):
    """The live session of ``cookie`` in the request, or None (one session per join)."""
    return _session(request, ctx, cookie)


def judge_session(request: Request, ctx: Context):
    """The judge's session (401 without one, 403 for an admin session)."""
    return _judge_session(request, ctx, True)


def _judge_session(request, ctx, touch):
    s = _session(request, ctx, JUDGE_COOKIE, touch)
    if s is None or s.judge_id is None:
        if _session(request, ctx, ADMIN_COOKIE) is not None:
            raise JudgeAppError(403, "this is an admin session; judges' pages need a "
                                     "judge's invitation link")
        raise JudgeAppError(401, "no judge session: open the invitation link you were given")
    return s


def admin_session(request: Request, ctx: Context):
    """The admin's session (401 without one, 403 for a judge's session)."""
    s = _session(request, ctx, ADMIN_COOKIE)
    if s is None or not s.is_admin:
        if _session(request, ctx, JUDGE_COOKIE) is not None:
            raise JudgeAppError(403, "admin pages need the admin link; a judge's "
                                     "invitation does not open them")
        raise JudgeAppError(401, "no admin session: open the admin link")
    return s


def any_session(request: Request, ctx: Context):
    """A judge's or the admin's session (401 without one)."""
    for cookie in (JUDGE_COOKIE, ADMIN_COOKIE):
        s = _session(request, ctx, cookie)
        if s is not None:
            return s
    raise JudgeAppError(401, "no session: open the invitation link you were given")


JudgeSession = Annotated[Any, Depends(judge_session)]
AdminSession = Annotated[Any, Depends(admin_session)]
AnySession = Annotated[Any, Depends(any_session)]


def _check_csrf(request, s):
    got = request.headers.get("x-csrf-token", "")
    if not got:
        raise JudgeAppError(403, "missing CSRF token (X-CSRF-Token header); reload the page")
    if not hmac.compare_digest(got.encode(), s.csrf.encode()):
        raise JudgeAppError(403, "wrong CSRF token; reload the page")


def judge_post(request: Request, s: JudgeSession):
    """The judge's session of a state-changing request, its CSRF token checked."""
    _check_csrf(request, s)
    return s


def admin_post(request: Request, s: AdminSession):
    """The admin's session of a state-changing request, its CSRF token checked."""
    _check_csrf(request, s)
    return s


def judge_score_post(request: Request, ctx: Context):
    """:func:`judge_post` for a request that writes one transaction: the session's last
    use is left to that transaction (``request.state.session_touch``: the session's
    hash when its last use is due to move, else None), so the request makes one commit."""
    s = _judge_session(request, ctx, False)
    _check_csrf(request, s)
    due = ctx.storage.touch_due(s, ctx.clock(), ctx.session_ttl)
    request.state.session_touch = s.id_hash if due else None
    return s


JudgePost = Annotated[Any, Depends(judge_post)]
JudgeScorePost = Annotated[Any, Depends(judge_score_post)]
AdminPost = Annotated[Any, Depends(admin_post)]


async def json_body(request: Request, ctx: Context) -> dict:
    """The request's JSON object, read in chunks and refused past ``max_body`` bytes."""
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype != "application/json":
        raise JudgeAppError(415, "expected a JSON body (Content-Type: application/json)")
    max_body = ctx.max_body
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
    data = parse_json_object(b"".join(chunks)) if size else {}
    return data


#: Deepest nesting of arrays and objects a request body may have.
MAX_DEPTH = 8
#: Longest number literal a request body may hold (digits, sign, point, exponent).
MAX_NUMBER_CHARS = 32


def _json_int(text: str) -> int:
    if len(text) > MAX_NUMBER_CHARS:
        raise _Refused(f"a number literal of {len(text)} characters (at most "
                       f"{MAX_NUMBER_CHARS})")
    return int(text)


def _json_float(text: str) -> float:
    if len(text) > MAX_NUMBER_CHARS:
        raise _Refused(f"a number literal of {len(text)} characters (at most "
                       f"{MAX_NUMBER_CHARS})")
    x = float(text)
    if not math.isfinite(x):
        raise _Refused(f"{text[:20]} is beyond the range of a finite number")
    return x


def _json_constant(text: str):
    raise _Refused(f"{text} is not a number JSON allows")


class _Refused(ValueError):
    """A body refused before or while it is parsed (answered 400)."""


def json_depth(raw: bytes) -> int:
    """The deepest nesting of arrays and objects in ``raw``, brackets inside strings
    not counted; it never recurses, so any body can be measured."""
    depth = deepest = 0
    in_string = escaped = False
    for b in raw:
        if in_string:
            if escaped:
                escaped = False
            elif b == 0x5C:  # backslash
                escaped = True
            elif b == 0x22:  # quote
                in_string = False
        elif b == 0x22:
            in_string = True
        elif b in (0x5B, 0x7B):  # [ {
            depth += 1
            deepest = max(deepest, depth)
        elif b in (0x5D, 0x7D):  # ] }
            depth -= 1
    return deepest


def parse_json_object(raw: bytes) -> dict:
    """A request body as a JSON object, refused (400) before any parsing that could
    recurse or overflow.

    The nesting is measured first (at most :data:`MAX_DEPTH`), then :func:`json.loads`
    runs with hooks that refuse number literals longer than
    :data:`MAX_NUMBER_CHARS` (``10**400`` written out would overflow a float later)
    and the non-JSON constants ``NaN`` and ``Infinity``.

    Raises
    ------
    JudgeAppError
        400 with one line saying what is wrong.
    """
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise JudgeAppError(400, f"malformed JSON body: not UTF-8 ({exc.reason})") from None
    depth = 0 if raw.count(b"[") + raw.count(b"{") <= MAX_DEPTH else json_depth(raw)
    if depth > MAX_DEPTH:
        raise JudgeAppError(400, f"malformed JSON body: nested {depth} deep (at most "
                                 f"{MAX_DEPTH})")
    try:
        data = json.loads(text, parse_int=_json_int, parse_float=_json_float,
                          parse_constant=_json_constant)
    except _Refused as exc:
        raise JudgeAppError(400, f"malformed JSON body: {exc}") from None
    except (json.JSONDecodeError, RecursionError) as exc:
        raise JudgeAppError(400, f"malformed JSON body: {exc}") from None
    if not isinstance(data, dict):
        raise JudgeAppError(400, "the JSON body must be an object")
    if b"\\u" in raw and not _encodable(data):
        raise JudgeAppError(400, "malformed JSON body: a string holds a lone surrogate "
                                 "(\\ud800-\\udfff), which is not text")
    return data


def _encodable(data) -> bool:
    """Whether every string (keys too) of a parsed body is valid UTF-8 text."""
    stack = [data]
    while stack:
        x = stack.pop()
        if isinstance(x, dict):
            stack.extend(x.keys())
            stack.extend(x.values())
        elif isinstance(x, list):
            stack.extend(x)
        elif isinstance(x, str):
            try:
                x.encode("utf-8")
            except UnicodeEncodeError:
                return False
    return True


Body = Annotated[dict, Depends(json_body)]


def submission_id(data: Body) -> str:
    """The body's ``client_submission_id``: 1-100 characters of ``[A-Za-z0-9_.:-]``."""
    csid = data.get("client_submission_id")
    if not isinstance(csid, str) or not _CSID.match(csid):
        raise JudgeAppError(422, "client_submission_id: expected 1-100 characters of "
                                 "letters, digits, '_', '-', '.', ':'")
    return csid


SubmissionId = Annotated[str, Depends(submission_id)]
