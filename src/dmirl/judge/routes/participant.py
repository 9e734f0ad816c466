"""The pages a judge opens: the invitation link, the open study link, the judge page (with
the instructions and example walks), the image, static files."""

from __future__ import annotations

import hmac
import re
import secrets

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
from ..markdown import render_markdown
from ..protocol import completion_link
from ..protocol_store import ProtocolRecords
from ..storage import hash_token

router = APIRouter()

_PID = re.compile(r"^[A-Za-z0-9_\-]{1,100}$")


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
    return _signed_in(request, ctx, sid, kind)


def _signed_in(request, ctx, sid, kind):
    """The same-site redirect page that sets the session cookie."""
    target = ctx.root + ("/judge" if kind == "judge" else "/admin")
    cookie = JUDGE_COOKIE if kind == "judge" else ADMIN_COOKIE
    resp = ctx.page("join.html", target=target)
    resp.set_cookie(cookie, sid,
                    httponly=True, samesite="strict", secure=ctx.secure_cookies,
                    path=ctx.root or "/")
    resp.headers["Referrer-Policy"] = "no-referrer"
    resp.headers["Cache-Control"] = "no-store"
    return resp


@router.get("/study/{token}")
def open_study(token: str, request: Request, ctx: Context):
    """The study's one open link: each new participant becomes a new judge.

    A participant is known by ``PROLIFIC_PID`` (the same id returns to the same judge
    and their claims, in a new session); without one, a browser that already holds
    this study's judge session goes on with it, any other gets a fresh anonymous
    judge. Beyond ``max_judges`` participants the study is full.
    """
    proto, storage = ctx.study.protocol, ctx.storage
    if (not proto.open_link or len(token) > 200
            or not hmac.compare_digest(hash_token(token), proto.open_link)):
        raise JudgeAppError(403, "unknown study link (check that it was copied whole)")
    params = {}
    for name in ctx.cfg.get("param_names", []):
        val = request.query_params.get(name)
        if val is not None and _PID.match(val):  # an unfilled {{%PROLIFIC_PID%}} is no id
            params[name] = val
    pid = params.get("PROLIFIC_PID")
    if pid is None:
        sid = request.cookies.get(JUDGE_COOKIE)
        s = storage.session(sid) if sid and len(sid) <= 200 else None
        if s is not None and s.judge_id is not None:
            return _signed_in(request, ctx, sid, "judge")
        anon = secrets.token_hex(8)
        participant, name = f"anon:{anon}", f"anonymous {anon[:6]}"
    else:
        participant, name = f"pid:{pid}", pid
    jid, new = ProtocolRecords(storage).open_seat(participant, name, params, proto.max_judges,
                                                  ctx.clock())
    if jid is None:
        code = proto.full_code
        return ctx.page("full.html", code=code,
                        link=completion_link(proto.completion_url, code))
    if not new and params:
        storage.set_judge_params(jid, params)
    sid, _ = storage.new_session(jid, False, ctx.clock())
    return _signed_in(request, ctx, sid, "judge")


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
def judge_page(request: Request, s: JudgeSession, ctx: Context):
    study, cfg = ctx.study, ctx.cfg
    j = ctx.storage.judge(s.judge_id)
    rec = ProtocolRecords(ctx.storage)
    episodes = study.kind == "episodes"
    anchors = [{"position": a.position, "reference": a.reference} if episodes else
               {"cells": study.cells_of(a.states), "reference": a.reference}
               for a in rec.protocol_items("anchor")]
    started = any(rec.n_effective(s.judge_id)) or bool(rec.practice_answers(s.judge_id))
    boot = {"csrf": s.csrf, "scale": study.scale.to_dict(), "cell": study.cell,
            "width": study.width, "height": study.height,
            "undo_window": float(cfg["undo_window"]),
            "consent_required": bool(cfg.get("consent_text")) and j.consent_at is None,
            "instructions_first": not started,
            "anchors": anchors, "min_view": study.protocol.min_view, "kind": study.kind,
            "noun": study.noun}
    if episodes:
        from ..episode_config import public_episode_config

        boot["episode"] = public_episode_config(cfg)
    return ctx.page("judge.html", boot=boot, consent_text=cfg.get("consent_text"),
                    judge_name=j.name, scale=study.scale,
                    instructions_html=render_markdown(study.protocol.instructions_md),
                    img_w=study.width * study.cell, img_h=study.height * study.cell)


@router.get("/image.png")
def image(_s: AnySession, ctx: Context):
    return Response(ctx.study.image_png, media_type="image/png",
                    headers={"Cache-Control": "private, max-age=3600"})


def _frames_response(blob):
    if blob is None:
        raise JudgeAppError(404, "no such episode")
    return Response(blob, media_type="application/octet-stream",
                    headers={"Cache-Control": "private, max-age=3600"})


@router.get("/frames/{task_id}")
def task_frames(task_id: str, s: JudgeSession, ctx: Context):
    """The packed frames (:mod:`dmirl.judge.frames`) of one of the judge's tasks, by the
    task's opaque id: a claim the judge holds or held, or a practice episode of theirs."""
    from ..episode_store import EpisodeRecords

    if len(task_id) > 100:
        raise JudgeAppError(404, "no such task")
    rec, eps = ProtocolRecords(ctx.storage), EpisodeRecords(ctx.storage)
    practice = rec.practice_by_task(task_id)
    if practice is not None and practice.judge_id == s.judge_id:
        return _frames_response(eps.frames_of_protocol_item(practice.item_id))
    held = rec.claim_for_task(s.judge_id, task_id)
    if held is None:
        raise JudgeAppError(404, "no such task of yours")
    return _frames_response(eps.frames_of_trajectory(held[0]))


@router.get("/anchor-frames/{position}")
def anchor_frames(position: int, _s: JudgeSession, ctx: Context):
    """The packed frames of the example episode at ``position`` (shown to every judge)."""
    from ..episode_store import EpisodeRecords

    items = {a.position: a.id for a in ProtocolRecords(ctx.storage).protocol_items("anchor")}
    if position not in items:
        raise JudgeAppError(404, "no such example")
    return _frames_response(EpisodeRecords(ctx.storage).frames_of_protocol_item(items[position]))


@router.get("/static/{name}")
def static_file(name: str, _s: AnySession, ctx: Context):
    if name not in STATIC_FILES:
        raise JudgeAppError(404, "no such file")
    return Response(ctx.static[name], media_type=STATIC_FILES[name],
                    headers={"Cache-Control": "private, max-age=600"})
