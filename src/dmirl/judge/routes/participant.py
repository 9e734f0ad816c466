"""The pages a judge opens: the invitation link, the judge page, the image, static files."""

from __future__ import annotations

import hmac

from fastapi import APIRouter, Request
from fastapi.responses import Response

from ..deps import (
    ADMIN_COOKIE,
    JUDGE_COOKIE,
    STATIC_FILES,
    AnySession,
    Context,
    JudgeAppError,
    JudgeSession,
    json_ok,
    session_of,
)

router = APIRouter()


@router.get("/")
def root(ctx: Context):
    return ctx.error_page(401, "This is a dmirl judge server: open the invitation link you "
                               "were given.")


@router.get("/join/{token}")
def join(token: str, request: Request, ctx: Context):
    """Trade an invitation token for a session cookie, then go on to a URL without it.

    The same-site redirect page (not a 303) matters: a link clicked in a web mail is
    a cross-site navigation, on which a SameSite=Strict cookie would not be sent.
    """
    storage = ctx.storage
    who = storage.principal_for_token(token) if len(token) < 200 else None
    if who is None:
        raise JudgeAppError(403, "unknown invitation link (check that it was copied whole)")
    kind, judge_id = who
    cookie = JUDGE_COOKIE if kind == "judge" else ADMIN_COOKIE
    mine = session_of(request, ctx, cookie)  # one session per join, not one per GET
    if mine is not None and mine.judge_id == judge_id and mine.is_admin == (kind == "admin"):
        sid = request.cookies[cookie]
    else:
        sid, _ = storage.new_session(judge_id, kind == "admin", ctx.clock())
    if kind == "judge":
        params = {}
        for name in ctx.cfg.get("param_names", []):
            val = request.query_params.get(name)
            if val is not None:
                params[name] = val[:200]
        if params:
            storage.set_judge_params(judge_id, params)
    target = ctx.root + ("/judge" if kind == "judge" else "/admin")
    resp = ctx.page("join.html", target=target)
    resp.set_cookie(cookie, sid,
                    httponly=True, samesite="strict", secure=ctx.secure_cookies,
                    path=ctx.root or "/")
    resp.headers["Referrer-Policy"] = "no-referrer"
    resp.headers["Cache-Control"] = "no-store"
    return resp


@router.post("/logout")
def logout(request: Request, s: AnySession, ctx: Context):
    """End the request's sessions (CSRF checked) and clear their cookies."""
    got = request.headers.get("x-csrf-token", "")
    if not got or not hmac.compare_digest(got.encode(), s.csrf.encode()):
        raise JudgeAppError(403, "missing or wrong CSRF token (X-CSRF-Token header)")
    for cookie in (JUDGE_COOKIE, ADMIN_COOKIE):
        sid = request.cookies.get(cookie)
        if sid and len(sid) <= 200:
            ctx.storage.end_session(sid, ctx.clock())
    resp = json_ok({"ok": True})
    for cookie in (JUDGE_COOKIE, ADMIN_COOKIE):
        resp.delete_cookie(cookie, path=ctx.root or "/", secure=ctx.secure_cookies,
                           httponly=True, samesite="strict")
    return resp


@router.get("/judge")
def judge_page(s: JudgeSession, ctx: Context):
    study, cfg = ctx.study, ctx.cfg
    j = ctx.storage.judge(s.judge_id)
    boot = {"csrf": s.csrf, "scale": study.scale.to_dict(), "cell": study.cell,
            "width": study.width, "height": study.height,
            "undo_window": float(cfg["undo_window"]),
            "consent_required": bool(cfg.get("consent_text")) and j.consent_at is None}
    return ctx.page("judge.html", boot=boot, consent_text=cfg.get("consent_text"),
                    judge_name=j.name, scale=study.scale,
                    img_w=study.width * study.cell, img_h=study.height * study.cell)


@router.get("/image.png")
def image(_s: AnySession, ctx: Context):
    return Response(ctx.study.image_png, media_type="image/png",
                    headers={"Cache-Control": "private, max-age=3600"})


@router.get("/static/{name}")
def static_file(name: str, _s: AnySession, ctx: Context):
    if name not in STATIC_FILES:
        raise JudgeAppError(404, "no such file")
    return Response(ctx.static[name], media_type=STATIC_FILES[name],
                    headers={"Cache-Control": "private, max-age=600"})
