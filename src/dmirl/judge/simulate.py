"""Synthetic judges through a running server's HTTP API (``dmirl judge simulate``).

Each synthetic judge is a new judge of the study who does what a browser does
(:class:`~dmirl.judge.client.JudgeClient`): opens its invitation link, consents,
asks for the next task, answers the practice items, scores its share, and says
"can't judge" at a set rate; so a researcher can pilot a study end to end, and
the tests drive the app the same way.

The judge model is the paper's synthetic expert (docs/design.md, "Scores and
noise"; :mod:`dmirl.ratings.synthetic`): the true score of an item (a terrain
walk's ``sum_t gamma^t R(s_t)`` under the terrain's true reward, an episode's
discounted environment return) with multiplicative noise ``eta``, mapped
linearly onto the scale (the study's lowest true score to the scale's lowest
value, its highest to the highest, as gold references are), then a per-judge
affine bias (slope ``exp(N(0, bias))`` about the scale's middle, offset
``N(0, bias) x`` the scale's span), quantised into ``bins`` bins of the scale
when asked, and put on the nearest value of the scale.

The truth is read from the study database, by the task's id (which item a claim
is of); the server is only talked to over HTTP.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import sqlalchemy as sa

from ..ratings.synthetic import multiplicative_noise, quantise, true_scores
from .client import JudgeClient
from .episode_store import EpisodeRecords
from .loop import SPEC_KEY
from .protocol_store import ProtocolRecords
from .schema import slots_table
from .study import Study

__all__ = ["simulate_judges", "true_item_scores", "synthetic_value"]


def true_item_scores(study, storage) -> tuple[np.ndarray, dict]:
    """The true score of every item and of every practice item.

    Returns
    -------
    v : (r,) ndarray
        By trajectory id.
    practice : dict
        Protocol item id -> true score.
    """
    rec = ProtocolRecords(storage)
    items = rec.protocol_items("practice")
    if study.kind == "episodes":
        eps = EpisodeRecords(storage)
        got = eps.returns()
        if any(x is None for x in got.values()) or len(got) < len(study.sequences):
            raise ValueError("--db: synthetic judges score episodes by their environment "
                             "return, and some episodes of this study have none")
        v = np.array([got[i] for i in range(len(study.sequences))], dtype=np.float64)
        practice = {}
        for it in items:
            e = eps.of_protocol_item(it.id)
            practice[it.id] = float(e.env_return) if e and e.env_return is not None else 0.0
        return v, practice
    if study.true_reward is None:
        raise ValueError("--db: synthetic judges need the study's true reward, and this "
                         "terrain has none")
    R, g = study.true_reward, study.gamma
    v = true_scores([np.asarray(s) for s in study.sequences], R, g)
    practice = {it.id: float(true_scores([np.asarray(it.states)], R, g)[0]) for it in items}
    return v, practice


def synthetic_value(x, *, v_range, scale, eta, slope, offset, bins, rng) -> float:
    """One synthetic judge's score of an item whose true score is ``x`` (module docstring).

    Parameters
    ----------
    x : float
        The true score.
    v_range : (lo, hi)
        The study's lowest and highest true scores (mapped onto the scale's ends).
    scale : Scale
    eta : float
        Multiplicative noise level.
    slope, offset : float
        The judge's affine bias.
    bins : int or None
    rng : Generator
    """
    noisy = float(multiplicative_noise(np.array([float(x)]), eta, rng)[0]) if eta > 0 else x
    lo_v, hi_v = v_range
    span = hi_v - lo_v if hi_v > lo_v else 1.0
    lo, hi = float(scale.lo), float(scale.hi)
    y = lo + (hi - lo) * (noisy - lo_v) / span
    mid = 0.5 * (lo + hi)
    y = slope * (y - mid) + mid + offset
    if bins:
        y = float(quantise(np.array([y]), int(bins), lo, hi)[0])
    values = np.asarray(scale.values, dtype=np.float64)
    return float(values[np.argmin(np.abs(values - y))])


def simulate_judges(storage, base_url, *, n_judges: int, eta: float = 0.25, bins=None,
                    bias: float = 0.0, cant_judge_rate: float = 0.0, rng=0, pause=None,
                    log=print, max_waits: int = 100, timeout: float = 30.0) -> dict:
    """Run ``n_judges`` new synthetic judges, one after the other, through the server.

    Parameters
    ----------
    storage : Storage
        The study the server at ``base_url`` serves (judges are added to it, and the
        truth is read from it).
    base_url : str
    n_judges : int
    eta, bins, bias : float, int or None, float
        The judge model (module docstring).
    cant_judge_rate : float in [0, 1)
        Share of real tasks answered with "can't judge".
    rng : int, Generator or None
    pause : float, optional
        Seconds each judge watches a task before answering (default the study's
        minimum viewing time).
    log : callable
        Gets one line per judge.
    max_waits : int
        Times a judge asks again (every 0.2 s) when the pool is empty before it
        stops: 100, 20 s, covers other judges' claims on the last walks
        being answered or released (or a live loop's round) on a loaded machine.
        A judge stops at once when no claim is held by anyone and the server's
        loop (if any) owes no round: then only new scores could free a task.

    Returns
    -------
    report : dict
        ``n_scores``, ``n_cant_judge``, ``n_practice``, ``judges`` (one dict per
        judge), ``complete`` (every ordinary item has its k scores) and ``errors``.
    """
    study = Study(storage)
    scale = study.scale
    v, v_practice = true_item_scores(study, storage)
    v_range = (float(v.min()), float(v.max())) if v.size else (0.0, 1.0)
    gen = np.random.default_rng(rng)
    wait = study.protocol.min_view if pause is None else float(pause)
    rec = ProtocolRecords(storage)
    report: dict[str, Any] = {"n_scores": 0, "n_cant_judge": 0, "n_practice": 0, "judges": [], "errors": []}
    # every judge exists before the first asks for a task: a share is counted over them
    made = [storage.add_judge(f"synthetic-{j + 1}") for j in range(int(n_judges))]
    for j, (jid, token) in enumerate(made):
        slope = float(np.exp(gen.normal(0.0, bias))) if bias > 0 else 1.0
        offset = float(gen.normal(0.0, bias) * (scale.hi - scale.lo)) if bias > 0 else 0.0
        me = {"judge": jid, "scores": 0, "cant_judge": 0, "practice": 0, "end": None,
              "slope": slope, "offset": offset}
        c = JudgeClient(base_url, token, timeout=timeout).login()
        try:
            c.post("/api/consent", {"agree": True})
            waits = 0
            while True:
                status, d = c.next()
                if status != 200:
                    report["errors"].append((jid, "next", status, d))
                    me["end"] = f"error {status}"
                    break
                state = d.get("state")
                if state in ("done", "failed", "closed", "paused", "full"):
                    me["end"] = state
                    break
                if state == "empty":
                    if _settled(storage):  # nothing can free a task for this judge
                        me["end"] = "complete" if _complete(storage, study)[0] else "empty"
                        break
                    waits += 1
                    if waits > max_waits:
                        me["end"] = "empty"
                        break
                    time.sleep(0.2)
                    continue
                task_id = d["task"]["task_id"]
                if wait > 0:
                    time.sleep(wait)
                if state == "practice":
                    item = rec.practice_by_task(task_id)
                    x = v_practice.get(item.item_id, 0.0)
                else:
                    held = rec.claim_for_task(jid, task_id)
                    if held[0] >= v.size:  # an item the live loop added since
                        study.reload_trajectories()
                        v, _ = true_item_scores(study, storage)
                    x = v[held[0]]
                    if cant_judge_rate > 0 and gen.random() < cant_judge_rate:
                        r = c.post("/api/cant-judge", {"task_id": task_id,
                                                       "client_submission_id": c.new_id()})
                        if r.status_code == 200:
                            me["cant_judge"] += 1
                            continue
                value = synthetic_value(x, v_range=v_range, scale=scale, eta=eta, slope=slope,
                                        offset=offset, bins=bins, rng=gen)
                status, ack, _, _ = c.score(task_id, value)
                if status != 200:
                    report["errors"].append((jid, "score", status, ack))
                    continue
                me["practice" if state == "practice" else "scores"] += 1
        finally:
            c.close()
        for key, total in (("scores", "n_scores"), ("cant_judge", "n_cant_judge"),
                           ("practice", "n_practice")):
            report[total] += me[key]
        report["judges"].append(me)
        log(f"judge {jid} (synthetic-{j + 1}, slope {slope:.2f}, offset {offset:+.2f}): "
            f"{me['scores']} scores, {me['cant_judge']} can't judge, {me['practice']} "
            f"practice; {me['end']}")
    report["complete"] = _complete(storage, study)[0]
    return report


def _complete(storage, study) -> tuple[bool, int]:
    """Whether every ordinary item has its k effective scores, and the number of
    effective scores (the pool reloaded first: a live loop may have grown it)."""
    study.reload_trajectories()
    ordinary = np.array([g is None for g in study.gold_scores], dtype=bool)
    counts = np.zeros(len(study.sequences), dtype=int)
    rows = storage.effective_scores()
    for row in rows:
        counts[row.trajectory_id] += 1
    return bool(np.all(counts[ordinary] >= int(study.config["k"]))), len(rows)


def _settled(storage) -> bool:
    """No claim is held (so none can be answered or released) and no loop is served
    (so no item is about to join the pool)."""
    s = slots_table
    now = time.time()
    with storage.read() as conn:
        held = conn.execute(sa.select(sa.func.count()).select_from(s).where(
            s.c.done_kind.is_(None) & s.c.judge_id.is_not(None)
            & (s.c.lease_expires_at >= now))).scalar()
    # with a served loop, wait as long as asked: a round's items reach the other
    # workers only when they next reload the pool
    return not held and not (storage.state(SPEC_KEY, "") or "")
