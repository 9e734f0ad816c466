"""The operator's SQL of :class:`dmirl.judge.storage.Storage` (a mixin): the study's
mutable state, sessions that expire and end, revocations, and the status report.

The state lives in ``dmirl_state`` (one row per key, migration 3), so every worker
process of one study reads the same values: the study state (:data:`STUDY_STATES`),
the calibration mode, the latest refit and the refit lease (docs/design.md,
"The judge app").
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from contextlib import AbstractContextManager

import sqlalchemy as sa

from .schema import (
    admins_table,
    cant_judge_table,
    judges_table,
    scores_table,
    sessions_table,
    slots_table,
    state_table,
)
from .tokens import hash_token

__all__ = ["LifecycleStore", "STUDY_STATES"]

#: What a study can be: judges get tasks (open), keep their claims but get none
#: (paused), or see the completion page (closed).
STUDY_STATES = ("open", "paused", "closed")


_LIVE_SESSION = (sa.select(sessions_table, judges_table.c.revoked_at.label("judge_revoked"))
                 .outerjoin(judges_table, judges_table.c.id == sessions_table.c.judge_id)
                 .where(sessions_table.c.id_hash == sa.bindparam("h")))


class LifecycleStore:
    """Mixin of :class:`~dmirl.judge.storage.Storage` (uses its engines)."""

    # set by Storage.__init__ (the engines of dmirl.judge.engines)
    engine: sa.engine.Engine
    read: Callable[[], AbstractContextManager[sa.engine.Connection]]
    effective_rows: Callable[[sa.Table], sa.ColumnElement[bool]]

    # ---------------------------------------------------------------- state rows
    def state(self, key: str, default=None):
        """The value (text) of a state key, or ``default``."""
        with self.read() as conn:
            v = conn.execute(sa.select(state_table.c.value).where(
                state_table.c.key == key)).scalar()
        return default if v is None else v

    def set_state(self, key: str, value: str, now=None) -> None:
        """Set a state key (added or replaced), in one transaction."""
        st = state_table
        now = time.time() if now is None else now
        with self.engine.begin() as conn:
            if not conn.execute(st.update().where(st.c.key == key).values(
                    value=str(value), updated_at=now)).rowcount:
                conn.execute(st.insert().values(key=key, value=str(value), updated_at=now))

    def states(self, keys) -> dict:
        """The values of several state keys in one read: ``{key: text}`` for those set."""
        with self.read() as conn:
            return dict(conn.execute(sa.select(state_table.c.key, state_table.c.value).where(
                state_table.c.key.in_(list(keys)))).all())

    def set_states(self, values: dict, now=None) -> None:
        """Set several state keys (added or replaced) in one transaction, so a reader
        sees all of them or none."""
        st = state_table
        now = time.time() if now is None else now
        with self.engine.begin() as conn:
            for key, value in values.items():
                if not conn.execute(st.update().where(st.c.key == key).values(
                        value=str(value), updated_at=now)).rowcount:
                    conn.execute(st.insert().values(key=key, value=str(value), updated_at=now))

    def take_lease(self, key: str, owner: str, seconds: float, now=None) -> bool:
        """Hold the lease ``key`` for ``seconds`` if it is free, expired or ``owner``'s.

        One conditional ``UPDATE`` (its ``updated_at`` is the expiry), so of two
        processes asking at once only one gets it (the same argument as a slot's claim).
        """
        st = state_table
        now = time.time() if now is None else now
        with self.engine.begin() as conn:
            n = conn.execute(st.update().where(
                (st.c.key == key) & ((st.c.updated_at < now) | (st.c.value == owner)))
                .values(value=owner, updated_at=now + float(seconds))).rowcount
            if n:
                return True
            try:
                with conn.begin_nested():
                    conn.execute(st.insert().values(key=key, value=owner,
                                                    updated_at=now + float(seconds)))
                return True
            except sa.exc.IntegrityError:
                return False

    def release_lease(self, key: str, owner: str) -> None:
        st = state_table
        with self.engine.begin() as conn:
            conn.execute(st.update().where((st.c.key == key) & (st.c.value == owner))
                         .values(updated_at=0.0))

    def study_state(self) -> str:
        """``"open"``, ``"paused"`` or ``"closed"``."""
        return self.state("study_state", "open")

    def set_study_state(self, value: str, now=None) -> None:
        if value not in STUDY_STATES:
            raise ValueError(f"state: expected one of {', '.join(STUDY_STATES)}, got {value!r}")
        self.set_state("study_state", value, now)

    # ------------------------------------------------------------------ sessions
    def live_session(self, session_id: str, now: float, ttl: float, touch: bool = True):
        """The session if it has not ended, was used within ``ttl`` seconds and its
        principal is not revoked; None otherwise. With ``touch``, its last use slides
        forward (at most one write a minute per session, :meth:`touch_due`); without,
        the caller records it in its own transaction (``submit_score(touch=)``)."""
        s = sessions_table
        with self.read() as conn:
            row = conn.execute(_LIVE_SESSION, {"h": hash_token(session_id)}).first()
        if row is None or row.ended_at is not None or row.judge_revoked is not None:
            return None
        seen = row.created_at if row.last_seen_at is None else row.last_seen_at
        if now - seen > ttl:
            return None
        if touch and self.touch_due(row, now, ttl):
            with self.engine.begin() as conn:
                conn.execute(s.update().where(s.c.id_hash == row.id_hash).values(
                    last_seen_at=now))
        return row

    @staticmethod
    def touch_due(row, now: float, ttl: float) -> bool:
        """Whether a live session's last use should be moved to ``now`` (a minute, or a
        tenth of the TTL, since the last write)."""
        seen = row.created_at if row.last_seen_at is None else row.last_seen_at
        return now - seen > min(60.0, ttl / 10.0)

    def end_session(self, session_id: str, now=None) -> None:
        """Log out: the session is over (its row stays)."""
        s = sessions_table
        with self.engine.begin() as conn:
            conn.execute(s.update().where((s.c.id_hash == hash_token(session_id))
                                          & s.c.ended_at.is_(None))
                         .values(ended_at=time.time() if now is None else now))

    def revoke_judge(self, judge_id: int, now=None) -> int:
        """Revoke a judge's link and end its sessions; its claims go back to the pool
        (its stored scores stay). Returns the number of sessions ended."""
        now = time.time() if now is None else now
        with self.engine.begin() as conn:
            if not conn.execute(judges_table.update().where(judges_table.c.id == judge_id)
                                .values(revoked_at=now)).rowcount:
                raise ValueError(f"--judge: no judge {judge_id} in this study")
            slots = slots_table
            conn.execute(slots.update().where((slots.c.judge_id == judge_id)
                                              & slots.c.done_kind.is_(None)).values(
                judge_id=None, claim_id=None, claimed_at=None, lease_expires_at=None))
            return conn.execute(sessions_table.update().where(
                (sessions_table.c.judge_id == judge_id) & sessions_table.c.ended_at.is_(None))
                .values(ended_at=now)).rowcount

    def revoke_admins(self, now=None) -> int:
        """Revoke every admin link and end the admin sessions (``invite --admin`` makes
        a new link). Returns the number of sessions ended."""
        now = time.time() if now is None else now
        with self.engine.begin() as conn:
            conn.execute(admins_table.update().where(admins_table.c.revoked_at.is_(None))
                         .values(revoked_at=now))
            return conn.execute(sessions_table.update().where(
                sessions_table.c.is_admin & sessions_table.c.ended_at.is_(None))
                .values(ended_at=now)).rowcount

    # -------------------------------------------------------------------- status
    def status(self, quota: int, now=None, expiring: float = 60.0) -> dict:
        """What ``dmirl judge status`` prints (strict JSON).

        Judges done (``quota`` tasks), in progress, not started, revoked and flagged;
        ordinary trajectories by their number of effective scores; claims held now
        and those whose lease ends within ``expiring`` seconds; the last fit and its
        agreement (from the shared refit result).
        """
        effective = self.effective_rows
        now = time.time() if now is None else now
        sc, c, s, j = scores_table, cant_judge_table, slots_table, judges_table
        with self.read() as conn:
            done: dict[int, int] = {}
            for table in (sc, c):
                for jid, n in conn.execute(sa.select(table.c.judge_id, sa.func.count())
                                           .where(effective(table))
                                           .group_by(table.c.judge_id)):
                    done[jid] = done.get(jid, 0) + int(n)
            judges = conn.execute(sa.select(j)).all()
            held = conn.execute(sa.select(s.c.judge_id, s.c.lease_expires_at).where(
                s.c.done_kind.is_(None) & s.c.judge_id.is_not(None)
                & (s.c.lease_expires_at >= now))).all()
            per_traj: dict[int, int] = dict(conn.execute(
                sa.select(sc.c.trajectory_id, sa.func.count()).where(effective(sc))
                .group_by(sc.c.trajectory_id)).all())
            ordinary = conn.execute(sa.select(s.c.trajectory_id).distinct().where(
                s.c.slot_no >= 0)).scalars().all()
        holding = {r.judge_id for r in held}
        counts = {"total": len(judges), "done": 0, "in_progress": 0, "not_started": 0,
                  "revoked": 0, "flagged": 0}
        for r in judges:
            if r.revoked_at is not None:
                counts["revoked"] += 1
            elif done.get(r.id, 0) >= quota:
                counts["done"] += 1
            elif done.get(r.id, 0) > 0 or r.id in holding:
                counts["in_progress"] += 1
            else:
                counts["not_started"] += 1
            flagged = getattr(r, "flagged", None) if "flagged" in r._fields else None
            counts["flagged"] += bool(flagged)
        by_n: dict[str, int] = {}
        for t in ordinary:
            n = int(per_traj.get(t, 0))
            by_n[str(n)] = by_n.get(str(n), 0) + 1
        fit = json.loads(self.state("refit_summary", "null") or "null")
        last_fit = None if not fit else {
            k: fit.get(k) for k in ("fit_no", "n_scores", "calibration", "fitted_at",
                                    "seconds", "f", "error")}
        return {"state": self.study_state(), "judges": counts,
                "trajectories_by_scores": dict(sorted(by_n.items(), key=lambda kv: int(kv[0]))),
                "leases": {"held": len(held),
                           "expiring": sum(r.lease_expires_at < now + expiring for r in held),
                           "expiring_within_s": expiring},
                "last_fit": last_fit, "agreement": None if not fit else fit.get("agreement"),
                "calibration": self.state("calibration", "raw")}
