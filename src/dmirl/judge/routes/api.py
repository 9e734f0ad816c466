"""The judge page's JSON API: the next task, consent, score, can't judge, undo, exit answer.

Every route is a POST with a JSON body and the session's CSRF token
(:func:`~dmirl.judge.deps.judge_post`); identity comes from the session only, and
storage calls run in the thread pool so a slow commit never blocks the event loop.

A task reaches the browser as an opaque ``task_id`` (the claim's id, or a practice
walk's id of the same shape); no reply names a trajectory's own id or says
whether a walk is a gold item. The protocol's rules (:mod:`dmirl.judge.protocol`)
are applied here: practice first, qualification, the gold block, the "can't
judge" cap, the minimum viewing time and the completion code.
"""

from __future__ import annotations

from fastapi import APIRouter, Request
from starlette.concurrency import run_in_threadpool

from ..deps import (
    POLL_AFTER,
    AppContext,
    Body,
    Context,
    JudgeAppError,
    JudgePost,
    JudgeScorePost,
    SubmissionId,
    json_ok,
)
from ..protocol import cant_judge_cap, completion_link
from ..protocol_store import ProtocolRecords

router = APIRouter(prefix="/api")

MAX_EXIT_ANSWER = 1000  # characters


def _reply(progress: dict) -> dict:
    return {"ok": True, "state": None, "message": "", "progress": progress,
            "completion_code": None, "completion_url": None, "task": None, "poll_after": None}


def _finished(out: dict, state: str, message: str, code, url) -> dict:
    out.update(state=state, message=message, completion_code=code or None,
               completion_url=completion_link(url, code))
    return out


def _task(ctx: AppContext, judge_id: int) -> dict:
    """The judge's next task (or why there is none) and its progress."""
    gate = ctx.study_gate(judge_id)  # paused or closed: no claim is handed out
    if gate is not None:
        return gate
    now = ctx.clock()
    proto, rec = ctx.study.protocol, ProtocolRecords(ctx.storage)
    quota = ctx.assigner.quota
    cap = cant_judge_cap(quota, proto.max_cant_judge)
    n_scores, n_cant = rec.n_effective(judge_id)
    out = _reply({"done": n_scores + min(n_cant, cap), "total": quota, "cant_judge": n_cant,
                  "cant_judge_max": cap})
    noun = ctx.study.noun
    failed_msg = ("Thank you for your time. Your practice answers were too far from the "
                  f"expected scores, so there are no more {noun}s for you in this study.")
    jp = rec.judge_protocol(judge_id)
    if jp is not None and jp.qualified is False:
        return _finished(out, "failed", failed_msg, proto.fail_code, proto.completion_url)
    practice = rec.practice_task(judge_id, now)
    if practice is not None:
        answered = len(rec.practice_answers(judge_id))
        total = len(rec.protocol_items("practice"))
        out.update(state="practice", message=f"Practice {noun} {answered + 1} of {total}",
                   practice={"done": answered, "total": total})
        item = rec.practice_by_task(practice.task_id)
        out["task"] = {"task_id": practice.task_id, **_shown(ctx, item.states, practice=item),
                       "lease_expires_in": None}
        return out
    if proto.qualifying and (jp is None or jp.qualified is None):
        answers = [(a.value, a.reference) for a in rec.practice_answers(judge_id)]
        if answers and not rec.decide_qualification(judge_id, proto.passes(answers), now):
            return _finished(out, "failed", failed_msg, proto.fail_code, proto.completion_url)
    if proto.gold_block and proto.flagged(rec.gold_answers(judge_id)):
        return _finished(out, "failed", f"Thank you for your time. There are no more {noun}s "
                         "for you in this study.", proto.fail_code, proto.completion_url)
    with ctx.assigning():
        nxt = ctx.assigner.next_claim(judge_id, now, done=n_scores + n_cant)
    claim = nxt.claim
    if claim is None:
        if nxt.reason == "quota":
            _finished(out, "done", "Thank you: you have scored your share.",
                      ctx.cfg.get("completion_code"), proto.completion_url)
            if proto.exit_question and (jp is None or jp.exit_answer is None):
                out["exit_question"] = proto.exit_question
            return out
        out.update(state="empty", poll_after=POLL_AFTER,
                   message="There is nothing left to score right now. Please wait a moment: "
                           f"{noun}s others did not finish come back.")
        return out
    out["state"] = "task"
    if claim.trajectory_id >= len(ctx.study.sequences):  # added by the live loop just now
        ctx.study.reload_trajectories()
    out["task"] = {"task_id": claim.claim_id,
                   **_shown(ctx, ctx.study.sequences[claim.trajectory_id],
                            trajectory_id=claim.trajectory_id),
                   "lease_expires_in": round(claim.lease_expires_at - now, 1)}
    return out


def _shown(ctx: AppContext, states, trajectory_id=None, practice=None) -> dict:
    """What the page draws: a terrain walk's cells, or an episode's frame count (the
    frames come from ``GET /frames/{task_id}``)."""
    if ctx.study.kind != "episodes":
        return {"cells": ctx.study.cells_of(states)}
    from ..episode_store import EpisodeRecords

    rec = EpisodeRecords(ctx.storage)
    n = rec.frame_count(trajectory_id) if practice is None else \
        rec.frame_count(protocol_item_id=practice.item_id)
    return {"episode": {"n_frames": n}}


def _public(ack: dict, task_id) -> dict:
    """An acknowledgement as the browser sees it: the task's opaque id, no trajectory id."""
    out = {k: v for k, v in ack.items() if k not in ("trajectory_id", "claim_id")}
    out["task_id"] = task_id
    return out


def _task_id(data: dict) -> str:
    tid = data.get("task_id")
    if not isinstance(tid, str) or not tid or len(tid) > 100:
        raise JudgeAppError(422, "task_id: expected the id of the task shown")
    return tid


def _watched(ctx: AppContext, since: float, now: float) -> None:
    wait = ctx.study.protocol.min_view
    if wait > 0 and now - since < wait:
        raise JudgeAppError(425, f"please watch the {ctx.study.noun} first (at least {wait:g} s) "
                                 "before you score it")


@router.post("/next")
async def api_next(s: JudgePost, _data: Body,
                   ctx: Context):
    def work():
        with ctx.storage.pinned():  # one read connection for the request's reads
            ctx.check_consent(s.judge_id)
            return _task(ctx, s.judge_id)

    return json_ok(await run_in_threadpool(work))


@router.post("/consent")
async def api_consent(s: JudgePost, data: Body,
                      ctx: Context):
    if data.get("agree") is not True:
        raise JudgeAppError(422, "agree: must be true to give consent")
    await run_in_threadpool(ctx.storage.record_consent, s.judge_id, ctx.clock())
    return json_ok({"ok": True})


@router.post("/score")
async def api_score(request: Request, s: JudgeScorePost, data: Body,
                    csid: SubmissionId, ctx: Context):
    try:
        value = ctx.study.scale.check(data.get("value"))
    except ValueError as exc:
        raise JudgeAppError(422, str(exc)) from None
    task_id = _task_id(data)

    def work():
        ctx.check_not_closed()
        ctx.check_consent(s.judge_id)
        now, rec = ctx.clock(), ProtocolRecords(ctx.storage)
        held = rec.claim_for_task(s.judge_id, task_id)
        if held is None:
            practice = rec.practice_by_task(task_id)
            if practice is None or practice.judge_id != s.judge_id:
                raise JudgeAppError(404, "task_id: no such task of yours; load the next "
                                         + ctx.study.noun)
            if practice.answered_at is None:
                _watched(ctx, practice.issued_at, now)
            return rec.answer_practice(s.judge_id, task_id, value, csid, now)
        _watched(ctx, held[1], now)
        # the score, its acknowledgement and the session's last use: one transaction
        ack, replayed = ctx.storage.submit_score(s.judge_id, held[0], value, csid, now,
                                                 touch=request.state.session_touch)
        return _public(ack, task_id), replayed

    def pinned_work():
        with ctx.storage.pinned():
            return work()

    ack, replayed = await run_in_threadpool(pinned_work)
    ctx.refitter.poke()
    return json_ok(ack, replayed=replayed)


@router.post("/cant-judge")
async def api_cant(s: JudgePost, data: Body,
                   csid: SubmissionId, ctx: Context):
    task_id = _task_id(data)

    def work():
        ctx.check_consent(s.judge_id)
        rec = ProtocolRecords(ctx.storage)
        practice = rec.practice_by_task(task_id)
        if practice is not None and practice.judge_id == s.judge_id:
            raise JudgeAppError(422, f"task_id: a practice {ctx.study.noun} needs a score (practice "
                                     "answers never count)")
        held = rec.claim_for_task(s.judge_id, task_id)
        if held is None:
            raise JudgeAppError(404, "task_id: no such task of yours; load the next "
                                     + ctx.study.noun)
        cap = cant_judge_cap(ctx.assigner.quota, ctx.study.protocol.max_cant_judge)
        ack, replayed = ctx.storage.submit_cant_judge(s.judge_id, held[0], csid, ctx.clock(),
                                                      cap=cap)
        return _public(ack, task_id), replayed

    ack, replayed = await run_in_threadpool(work)
    return json_ok(ack, replayed=replayed)


@router.post("/undo")
async def api_undo(s: JudgePost, csid: SubmissionId,
                   ctx: Context):
    ack, replayed = await run_in_threadpool(
        ctx.storage.undo_last, s.judge_id, csid, ctx.clock(), float(ctx.cfg["undo_window"]),
        float(ctx.assigner.lease))
    ctx.refitter.poke()
    return json_ok(_public(ack, ack.get("claim_id")), replayed=replayed)


@router.post("/exit")
async def api_exit(s: JudgePost, data: Body, ctx: Context):
    """The judge's answer to the exit question, once, after their share."""
    answer = data.get("answer")
    if not isinstance(answer, str) or len(answer) > MAX_EXIT_ANSWER:
        raise JudgeAppError(422, f"answer: expected text of at most {MAX_EXIT_ANSWER} "
                                 "characters")
    if not ctx.study.protocol.exit_question:
        raise JudgeAppError(404, "answer: this study asks no exit question")

    def work():
        rec = ProtocolRecords(ctx.storage)
        n_scores, n_cant = rec.n_effective(s.judge_id)
        cap = cant_judge_cap(ctx.assigner.quota, ctx.study.protocol.max_cant_judge)
        if n_scores + min(n_cant, cap) < ctx.assigner.quota:
            raise JudgeAppError(409, "answer: the exit question comes after your share")
        return rec.record_exit_answer(s.judge_id, answer.strip(), ctx.clock())

    stored = await run_in_threadpool(work)
    return json_ok({"ok": True, "stored": stored})
