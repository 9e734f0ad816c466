"""Many judges at once against a running server (the concurrency test and the benchmark).

:func:`run_judges` starts one thread per judge; each asks for a task, scores
it, and sometimes (``duplicate_every``) submits the same score again with the
same ``client_submission_id`` (a double click), or (``stall_every``) waits past
its lease before submitting (an expired claim, which must get a 410 and then
go on). With ``pace`` a judge works at a human pace: one score every ``lo`` to
``hi`` seconds (uniform, seeded), starting at a random moment of the first
interval. Every response is recorded, so the caller can compare what was
acknowledged with what the database holds, and every request's time is kept by
endpoint (``latency["next"]``, ``latency["score"]``).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import numpy as np

from .client import JudgeClient

__all__ = ["run_judges", "LoadResult"]


@dataclass
class LoadResult:
    acks: dict = field(default_factory=dict)  # csid -> ack json (first 2xx)
    replays: int = 0  # duplicates answered with the original ack
    replay_mismatch: int = 0  # a duplicate whose ack differed (must be 0)
    expired: int = 0  # 410 on a stalled claim (expected)
    expired_unplanned: int = 0  # 410 on a claim that expired while its request queued
    errors: list = field(default_factory=list)  # anything unexpected
    latencies: list = field(default_factory=list)  # seconds per request
    latency: dict = field(default_factory=lambda: {"next": [], "score": []})  # by endpoint
    seconds: float = 0.0
    requests: int = 0


def run_judges(base, tokens, *, scores_per_judge, scale_values, duplicate_every=7,
               stall_every=0, stall_seconds=0.0, deadline=300.0, rng=0,
               pace=None, idle_timeout=10.0) -> LoadResult:
    """Run the judges concurrently until each has ``scores_per_judge`` acknowledged scores
    (or its share is done, or the server had nothing for it for ``idle_timeout``
    seconds, or ``deadline`` seconds pass).

    ``pace``: ``(lo, hi)`` seconds from one score of a judge to its next, or None
    for no pause (a burst)."""
    res = LoadResult()
    lock = threading.Lock()
    seeds = np.random.SeedSequence(rng).spawn(len(tokens))
    t_end = time.time() + deadline

    def timed(fn, *a):
        t0 = time.perf_counter()
        out = fn(*a)
        dt = time.perf_counter() - t0
        with lock:
            res.latencies.append(dt)
            res.latency[fn.__name__].append(dt)
            res.requests += 1
        return out

    def judge(i, token):
        gen = np.random.default_rng(seeds[i])
        c = JudgeClient(base, token).login()
        done = n = 0
        idle_since = None
        if pace is not None:
            time.sleep(gen.uniform(0, pace[1]))  # judges do not start in step
        t_next = time.perf_counter()
        try:
            while done < scores_per_judge and time.time() < t_end:
                if pace is not None:
                    time.sleep(max(0.0, t_next - time.perf_counter()))
                    t_next = time.perf_counter() + gen.uniform(*pace)
                status, d = timed(c.next)
                if status != 200:
                    with lock:
                        res.errors.append(("next", status, d))
                    return
                if d["state"] == "done":
                    return  # its share is scored
                if d["state"] != "task":
                    idle_since = time.perf_counter() if idle_since is None else idle_since
                    if time.perf_counter() - idle_since > idle_timeout:
                        return  # nothing left for this judge
                    time.sleep(0.25)  # other judges' claims may still expire or finish
                    continue
                idle_since = None
                n += 1
                tid = d["task"]["task_id"]
                value = float(gen.choice(scale_values))
                if stall_every and n % stall_every == 0:
                    time.sleep(stall_seconds)
                    status, ack, csid, _ = timed(c.score, tid, value)
                    if status == 410:
                        with lock:
                            res.expired += 1
                        continue
                else:
                    status, ack, csid, _ = timed(c.score, tid, value)
                if status == 410:
                    # the claim outlived its lease while the request queued (a loaded
                    # server): the documented refusal, nothing stored, go on
                    with lock:
                        res.expired_unplanned += 1
                    continue
                if status != 200:
                    with lock:
                        res.errors.append(("score", status, ack))
                    continue
                with lock:
                    res.acks[csid] = ack
                done += 1
                if duplicate_every and n % duplicate_every == 0:
                    s2, ack2, _, _ = timed(c.score, tid, value, csid)
                    with lock:
                        if s2 == 200 and ack2 == ack:
                            res.replays += 1
                        else:
                            res.replay_mismatch += 1
                            res.errors.append(("duplicate", s2, ack2))
        except Exception as exc:  # a dropped connection is an error here
            with lock:
                res.errors.append(("exception", type(exc).__name__, str(exc)))
        finally:
            c.close()

    t0 = time.perf_counter()
    threads = [threading.Thread(target=judge, args=(i, t)) for i, t in enumerate(tokens)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(deadline + 60)
    res.seconds = time.perf_counter() - t0
    return res
