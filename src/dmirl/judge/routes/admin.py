"""The admin's results page, its JSON API, the reward map and the scores export."""

from __future__ import annotations

import io
import os

from fastapi import APIRouter
from fastapi.responses import Response
from starlette.concurrency import run_in_threadpool

from ..deps import AdminPost, AdminSession, Body, Context, JudgeAppError, json_ok
from ..export import write_scores_csv
from ..participants import participant_rows
from ..results import CALIBRATIONS
from ..storage import STUDY_STATES

router = APIRouter(prefix="/admin")


@router.get("")
def admin_page(s: AdminSession, ctx: Context):
    refitter, study = ctx.refitter, ctx.study
    boot = {"csrf": s.csrf, "calibrations": list(CALIBRATIONS),
            "state": ctx.storage.study_state()}
    return ctx.page("admin.html", boot=boot, results=refitter.summary(),
                    judges=refitter.judge_table(), calibrations=CALIBRATIONS,
                    calibration=refitter.calibration, study=study.public_config(),
                    has_truth=study.true_reward is not None,
                    participants=participant_rows(ctx.storage))


@router.get("/api/results")
def admin_results(_s: AdminSession, ctx: Context):
    return json_ok({"ok": True, "results": ctx.refitter.summary(),
                    "judges": ctx.refitter.judge_table(),
                    "calibration": ctx.refitter.calibration, "state": ctx.storage.study_state(),
                    "worker": os.getpid()})


@router.get("/reward.png")
def admin_reward(_s: AdminSession, ctx: Context):
    return Response(ctx.refitter.png(), media_type="image/png",
                    headers={"Cache-Control": "no-store"})


@router.post("/api/calibration")
async def admin_calibration(_s: AdminPost, data: Body,
                            ctx: Context):
    mode = data.get("mode")
    if not isinstance(mode, str) or mode not in CALIBRATIONS:
        raise JudgeAppError(422, f"mode: expected one of {', '.join(CALIBRATIONS)}")
    ctx.refitter.set_calibration(mode)
    return json_ok({"ok": True, "mode": mode})


@router.post("/api/state")
async def admin_state(_s: AdminPost, data: Body, ctx: Context):
    """Open, pause or close the study (``{"state": "open" | "paused" | "closed"}``)."""
    state = data.get("state")
    if not isinstance(state, str) or state not in STUDY_STATES:
        raise JudgeAppError(422, f"state: expected one of {', '.join(STUDY_STATES)}")
    await run_in_threadpool(ctx.storage.set_study_state, state, ctx.clock())
    return json_ok({"ok": True, "state": state})


@router.post("/api/judges")
async def admin_new_judge(_s: AdminPost,
                          data: Body, ctx: Context):
    name = data.get("name")
    if not isinstance(name, str) or not name.strip() or len(name) > 200:
        raise JudgeAppError(422, "name: expected 1-200 characters")
    jid, token = await run_in_threadpool(ctx.storage.add_judge, name.strip())
    return json_ok({"ok": True, "judge_id": jid, "name": name.strip(),
                    "link": ctx.link(f"/join/{token}")})


@router.get("/export.csv")
def admin_export(_s: AdminSession, ctx: Context):
    buf = io.StringIO()
    write_scores_csv(buf, ctx.storage)
    return Response(buf.getvalue(), media_type="text/csv",
                    headers={"Content-Disposition": 'attachment; filename="scores.csv"',
                             "Cache-Control": "no-store"})
