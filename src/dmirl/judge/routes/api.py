"""The judge page's JSON API: the next task, consent, score, can't judge, undo.

Every route is a POST with a JSON body and the session's CSRF token
(:func:`~dmirl.judge.deps.judge_post`); identity comes from the session only, and
storage calls run in the thread pool so a slow commit never blocks the event loop.
"""

from __future__ import annotations

from fastapi import APIRouter
from starlette.concurrency import run_in_threadpool

from ..deps import (
    POLL_AFTER,
    AppContext,
    Body,
    Context,
    JudgeAppError,
    JudgePost,
    SubmissionId,
    json_ok,
)

router = APIRouter(prefix="/api")


def _task(ctx: AppContext, judge_id: int) -> dict:
    """The judge's next task (or why there is none) and its progress."""
    gate = ctx.study_gate(judge_id)  # paused or closed: no claim is handed out
    if gate is not None:
        return gate
    now = ctx.clock()
    with ctx.assigning():
        nxt = ctx.assigner.next_claim(judge_id, now)
    claim, done = nxt.claim, nxt.done
    out = {"ok": True, "progress": {"done": done, "total": ctx.assigner.quota}}
    if claim is None:
        out["state"] = "done" if nxt.reason == "quota" or done > 0 else "empty"
        out["completion_code"] = ctx.cfg.get("completion_code") if done > 0 else None
        out["message"] = ("Thank you: you have scored your share." if nxt.reason == "quota"
                          else "There is nothing left to score right now; this page checks "
                               "again by itself.")
        out["poll_after"] = None if nxt.reason == "quota" else POLL_AFTER
        return out
    out["state"] = "task"
    out["task"] = {"trajectory_id": claim.ext_id,
                   "cells": ctx.study.cells(claim.trajectory_id),
                   "lease_expires_in": round(claim.lease_expires_at - now, 1)}
    return out


@router.post("/next")
async def api_next(s: JudgePost, _data: Body,
                   ctx: Context):
    await run_in_threadpool(ctx.check_consent, s.judge_id)
    return json_ok(await run_in_threadpool(_task, ctx, s.judge_id))


@router.post("/consent")
async def api_consent(s: JudgePost, data: Body,
                      ctx: Context):
    if data.get("agree") is not True:
        raise JudgeAppError(422, "agree: must be true to give consent")
    await run_in_threadpool(ctx.storage.record_consent, s.judge_id, ctx.clock())
    return json_ok({"ok": True})


@router.post("/score")
async def api_score(s: JudgePost, data: Body,
                    csid: SubmissionId, ctx: Context):
    try:
        value = ctx.study.scale.check(data.get("value"))
    except ValueError as exc:
        raise JudgeAppError(422, str(exc)) from None

    def work():
        ctx.check_not_closed()
        ctx.check_consent(s.judge_id)
        row = ctx.trajectory_of(data)
        return ctx.storage.submit_score(s.judge_id, row.id, value, csid, ctx.clock())

    ack, replayed = await run_in_threadpool(work)
    ctx.refitter.poke()
    return json_ok(ack, replayed=replayed)


@router.post("/cant-judge")
async def api_cant(s: JudgePost, data: Body,
                   csid: SubmissionId, ctx: Context):
    def work():
        ctx.check_consent(s.judge_id)
        row = ctx.trajectory_of(data)
        return ctx.storage.submit_cant_judge(s.judge_id, row.id, csid, ctx.clock())

    ack, replayed = await run_in_threadpool(work)
    return json_ok(ack, replayed=replayed)


@router.post("/undo")
async def api_undo(s: JudgePost, csid: SubmissionId,
                   ctx: Context):
    ack, replayed = await run_in_threadpool(
        ctx.storage.undo_last, s.judge_id, csid, ctx.clock(), float(ctx.cfg["undo_window"]),
        float(ctx.assigner.lease))
    ctx.refitter.poke()
    return json_ok(ack, replayed=replayed)
