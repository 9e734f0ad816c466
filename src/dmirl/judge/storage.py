"""Durable storage of a judging study (SQLAlchemy Core; SQLite or any SQLAlchemy URL).

All SQL of the judge app lives here and in the operator's mixin
:mod:`dmirl.judge._lifecycle` (state, sessions, revocations, status; the tables are
declared in :mod:`dmirl.judge.schema`). The rules it keeps (docs/design.md, "The judge app"),
each pinned by a test in ``tests/judge/test_storage*.py``:

1. **Durable commits.** SQLite runs in WAL mode with ``synchronous=FULL`` (a
   commit returns only after the log is on disk), and every write is one
   transaction, begun with ``BEGIN IMMEDIATE`` on SQLite so that concurrent
   writers queue on the lock instead of failing.
2. **Append-only records.** Rows of ``dmirl_scores`` and ``dmirl_cant_judge``
   are never updated or deleted; an undo is a new row in ``dmirl_audit``.
3. **Effective records.** A score or "can't judge" counts while it has no undo row
   (:func:`effective`); counts, the pool, the refit and exports read only these.
4. **Idempotent submissions.** Every state-changing submission carries a
   ``client_submission_id``; ``dmirl_submissions`` has a unique key on
   ``(judge_id, client_submission_id)``, so a retry is answered with the
   original acknowledgement and stores nothing twice, also when two copies race
   (the second insert waits on the unique index and then fails). The same id
   with another submission is a :class:`Conflict`.
5. **The acknowledgement commits with its record.** The submission row, the
   record and its acknowledgement are written in one transaction, and the app
   answers after the commit: a crash leaves nothing, or a record whose retry
   replays its acknowledgement.
6. **One judge per slot.** Each ordinary trajectory has ``k`` slots. A claim is
   one conditional ``UPDATE`` that re-checks the slot is open
   (:func:`open_slot`): atomic on SQLite (one writer) and on PostgreSQL (READ
   COMMITTED re-evaluates the WHERE clause on the row's newest version), so of
   two judges who saw the last open slot only one gets it.
7. **Leases.** A claim expires after its lease; its unfinished slot is open
   again, and the judge can score only through a live claim it holds
   (:func:`held_by`): a late submission is :class:`ClaimExpired` and stores
   nothing.
8. **One slot per judge and trajectory.** A unique key on ``(trajectory_id,
   judge_id)`` keeps a judge from holding two slots of one trajectory, so an
   ordinary trajectory is scored by ``k`` different judges. Gold trajectories
   get one slot per judge, made on demand.
9. **Versioned schema.** ``dmirl_schema_migrations`` records the applied numbered
   migrations (:data:`~dmirl.judge.schema.MIGRATIONS`); opening a database applies
   the missing ones in order and refuses a database newer than the code.

Rules 10-12 (practice answers are never scores, qualification and exit answers
are decided once, one open-link seat per participant) are kept by the study
protocol's queries, :mod:`dmirl.judge.protocol_store`.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from typing import Any

import sqlalchemy as sa
from sqlalchemy.exc import IntegrityError

from ._lifecycle import STUDY_STATES, LifecycleStore
from .engines import ReadPin, database_url, make_engines, mask_url
from .errors import CantJudgeCap, ClaimExpired, Conflict, NotClaimed, NotFound, StudyError
from .schema import (
    ITEM_ORIGINS,
    MIGRATIONS,
    SCHEMA_VERSION,
    admins_table,
    audit_table,
    blobs_table,
    cant_judge_table,
    claims_log_table,
    config_table,
    judges_table,
    migrations_table,
    scores_table,
    sessions_table,
    slots_table,
    submissions_table,
    trajectories_table,
)
from .tokens import hash_token, new_token

__all__ = [
    "Storage",
    "STUDY_STATES",
    "Claim",
    "StudyError",
    "NotFound",
    "NotClaimed",
    "ClaimExpired",
    "Conflict",
    "CantJudgeCap",
    "MIGRATIONS",
    "SCHEMA_VERSION",
    "database_url",
    "mask_url",
    "effective",
    "hash_token",
    "held_by",
    "open_slot",
]


@dataclass(frozen=True)
class Claim:
    """A judge's current hold on one trajectory slot."""

    claim_id: str
    trajectory_id: int
    ext_id: str
    slot_id: int
    claimed_at: float
    lease_expires_at: float
    gold: bool


# ------------------------------------------------------------------ the rules' predicates
def open_slot(now: float):
    """Slots anyone may claim at ``now``: unfinished, and free or with an expired lease.

    Rules 6 and 7: every claim re-checks it in its ``UPDATE``.
    """
    s = slots_table
    return s.c.done_kind.is_(None) & (s.c.judge_id.is_(None) | (s.c.lease_expires_at < now))


def held_by(judge_id: int | sa.BindParameter[Any], now: float | sa.BindParameter[Any]):
    """Slots the judge holds at ``now``: its claim, unfinished, the lease not over (rule 7)."""
    s = slots_table
    return (s.c.judge_id == judge_id) & s.c.done_kind.is_(None) & (s.c.lease_expires_at >= now)


_UNDO_TARGET = {"dmirl_scores": "score", "dmirl_cant_judge": "cant"}


def effective(table):
    """Rows of ``table`` (the scores or the "can't judge" records) that no undo row
    marks (rule 3)."""
    a = audit_table
    return ~sa.exists().where((a.c.target_kind == _UNDO_TARGET[table.name])
                              & (a.c.target_id == table.c.id))


# The statements of the score's transaction, built once (SQLAlchemy caches their
# compiled form; psycopg prepares them on the server after a few uses).
_P = sa.bindparam
_SUBMISSION = sa.select(submissions_table).where(
    (submissions_table.c.judge_id == _P("judge_id"))
    & (submissions_table.c.client_submission_id == _P("csid")))
_INSERT_SUBMISSION = submissions_table.insert()
_ACK_SUBMISSION = submissions_table.update().where(submissions_table.c.id == _P("sub")).values(
    target_id=_P("b_target"), ack=_P("b_ack"))
_TOUCH_SESSION = sessions_table.update().where(sessions_table.c.id_hash == _P("h")).values(
    last_seen_at=_P("b_now"))
_HELD_SLOT = (sa.select(slots_table, trajectories_table.c.ext_id)
              .join(trajectories_table, trajectories_table.c.id == slots_table.c.trajectory_id)
              .where((slots_table.c.trajectory_id == _P("trajectory_id"))
                     & held_by(_P("judge_id"), _P("now"))))
_INSERT_SCORE = scores_table.insert()
_FINISH_SCORE = slots_table.update().where(
    (slots_table.c.id == _P("slot")) & (slots_table.c.claim_id == _P("claim"))
    & held_by(_P("b_judge"), _P("now"))).values(done_kind="score", done_id=_P("b_done"))


# ---------------------------------------------------------------------------- storage
class Storage(LifecycleStore):
    """A study's database.

    Parameters
    ----------
    db : str or path
        An SQLAlchemy URL (``postgresql+psycopg://user@host:port/db``) or the path
        of an SQLite file.
    create : bool
        Create the file (SQLite) and the schema if absent. Without it, a missing
        SQLite file is an error (a typo must not start an empty study).
    """

    def __init__(self, db, *, create: bool = False, pool_size: int = 10):
        self.url = database_url(db)
        self.is_sqlite = self.url.startswith("sqlite")
        if self.is_sqlite:
            path = sa.engine.make_url(self.url).database
            if not create and path not in (None, "", ":memory:"):
                from pathlib import Path
                if not Path(path).exists():
                    raise FileNotFoundError(f"--db: {path}: no such study database "
                                            "(make one with dmirl judge init)")
        self.engine, self._reader = make_engines(self.url, pool_size)
        self._pin = ReadPin(self.engine, self._reader)
        #: A connection for reads, one in a write transaction, and the block that keeps
        #: one connection for a request (:class:`dmirl.judge.engines.ReadPin`).
        self.read, self.write, self.pinned = self._pin.read, self._pin.write, self._pin.pinned
        self.migrate(create=create)
        self._config: dict | None = None

    @property
    def reader(self):
        """The engine for reads (on SQLite a second pool whose transactions take no write
        lock; on PostgreSQL the engine's pool in autocommit mode)."""
        return self._reader
    #: The rows of a table that count (rule 3), for the mixin's queries.
    effective_rows = staticmethod(effective)

    def close(self):
        self.engine.dispose()
        if self.is_sqlite:
            self._reader.dispose()

    # ------------------------------------------------------------------- schema
    def schema_version(self) -> int:
        with self.read() as conn:
            if not sa.inspect(conn).has_table("dmirl_schema_migrations"):
                return 0
            v = conn.execute(sa.select(sa.func.max(migrations_table.c.version))).scalar()
            return int(v or 0)

    def _applied_versions(self) -> set:
        with self.read() as conn:
            return set(conn.execute(sa.select(migrations_table.c.version)).scalars())

    def migrate(self, create: bool = False) -> int:
        """Apply the missing migrations; returns the schema version."""
        current = self.schema_version()
        if current > SCHEMA_VERSION:
            raise RuntimeError(f"database schema version {current} is newer than this dmirl "
                               f"(version {SCHEMA_VERSION}); upgrade dmirl")
        if current == 0 and not create:
            raise ValueError(f"--db: {mask_url(self.url)} holds no dmirl study (make one with "
                             "dmirl judge init)")
        applied = self._applied_versions() if current else set()
        for version, name, fn in MIGRATIONS:
            if version in applied:  # by number, not "above the highest": 2 and 3 are
                continue  # independent, and either may have been applied first
            with self.engine.begin() as conn:
                migrations_table.create(conn, checkfirst=True)
                fn(conn)
                conn.execute(migrations_table.insert().values(
                    version=version, name=name, applied_at=time.time()))
        return SCHEMA_VERSION

    # ---------------------------------------------------------------- the study
    def init_study(self, config: dict, blobs: dict) -> None:
        """Write the study's configuration and blobs (image, features) once."""
        with self.engine.begin() as conn:
            if conn.execute(sa.select(sa.func.count()).select_from(config_table)).scalar():
                raise ValueError(f"--db: {mask_url(self.url)} already holds a study")
            conn.execute(config_table.insert(), [{"key": k, "value": json.dumps(v)}
                                                 for k, v in config.items()])
            if blobs:
                conn.execute(blobs_table.insert(), [{"name": k, "data": bytes(v)}
                                                    for k, v in blobs.items()])
        self._config = None

    def config(self) -> dict:
        if self._config is None:
            with self.read() as conn:
                rows = conn.execute(sa.select(config_table)).all()
            self._config = {r.key: json.loads(r.value) for r in rows}
        return self._config

    def set_config(self, key: str, value) -> None:
        """Set one configuration entry (JSON-encodable ``value``), added or replaced."""
        c = config_table
        with self.engine.begin() as conn:
            if not conn.execute(c.update().where(c.c.key == key).values(
                    value=json.dumps(value))).rowcount:
                conn.execute(c.insert().values(key=key, value=json.dumps(value)))
        self._config = None

    def blob(self, name: str) -> bytes | None:
        with self.read() as conn:
            return conn.execute(sa.select(blobs_table.c.data).where(
                blobs_table.c.name == name)).scalar()

    def add_trajectories(self, ext_ids, sequences, gold_scores=None, now=None,
                         origin: str = "random", fit_id: int | None = None,
                         within=None) -> int:
        """Append trajectories (and the ``k`` slots of each ordinary one).

        Parameters
        ----------
        ext_ids : sequence of str
            Their identifiers (unique in the study; used in exports).
        sequences : sequence of (n_i,) int arrays
            The visited states.
        gold_scores : sequence of float or None, optional
            A reference score per trajectory for gold items, None for ordinary ones.
        origin, fit_id : str and int, optional
            What made them (:data:`~dmirl.judge.schema.ITEM_ORIGINS`) and from which fit.
        within : callable, optional
            ``within(conn, ids)`` writes what belongs to the new trajectories (an
            episode's frames) in the same transaction, so no judge can claim one
            before it is complete; ``ids`` are their ids, in order.

        Returns
        -------
        n : int, the number added.
        """
        now = time.time() if now is None else now
        k = int(self.config()["k"])
        gold_scores = [None] * len(ext_ids) if gold_scores is None else list(gold_scores)
        if origin not in ITEM_ORIGINS:
            raise ValueError(f"origin: must be one of {', '.join(ITEM_ORIGINS)}, got {origin!r}")
        with self.engine.begin() as conn:
            start = conn.execute(sa.select(sa.func.coalesce(
                sa.func.max(trajectories_table.c.id), -1))).scalar_one() + 1
            existing = set(conn.execute(sa.select(trajectories_table.c.ext_id)).scalars())
            dup = [e for e in ext_ids if str(e) in existing]
            if dup or len(set(map(str, ext_ids))) != len(ext_ids):
                raise ValueError(f"trajectory ids must be unique in the study; repeated: "
                                 f"{', '.join(map(str, (dup or list(ext_ids))[:5]))}")
            rows, slots = [], []
            for i, (e, seq, g) in enumerate(zip(ext_ids, sequences, gold_scores)):
                tid = start + i
                states = [int(x) for x in seq]
                rows.append({"id": tid, "ext_id": str(e), "states": json.dumps(states),
                             "n_steps": len(states), "created_at": now, "origin": origin,
                             "gold_score": None if g is None else float(g), "fit_id": fit_id})
                if g is None:
                    slots += [{"trajectory_id": tid, "slot_no": j} for j in range(k)]
            if rows:
                conn.execute(trajectories_table.insert(), rows)
            if slots:
                conn.execute(slots_table.insert(), slots)
            if within is not None:
                within(conn, [r["id"] for r in rows])
        return len(rows)

    def trajectories(self):
        """All trajectories: ``(ext_ids, state lists, gold scores (None for ordinary))``."""
        with self.read() as conn:
            rows = conn.execute(sa.select(trajectories_table).order_by(
                trajectories_table.c.id)).all()
        return ([r.ext_id for r in rows], [json.loads(r.states) for r in rows],
                [r.gold_score for r in rows])

    def trajectory(self, tid: int):
        with self.read() as conn:
            return conn.execute(sa.select(trajectories_table).where(
                trajectories_table.c.id == tid)).first()

    def trajectory_by_ext(self, ext_id: str):
        with self.read() as conn:
            return conn.execute(sa.select(trajectories_table).where(
                trajectories_table.c.ext_id == str(ext_id))).first()

    # --------------------------------------------------------------- principals
    def add_judge(self, name: str, now=None) -> tuple[int, str]:
        """A new judge; returns ``(judge_id, token)`` (only the token's hash is stored)."""
        token = new_token()
        with self.engine.begin() as conn:
            key = conn.execute(judges_table.insert().values(
                name=str(name), token_hash=hash_token(token),
                created_at=time.time() if now is None else now, params="{}")
            ).inserted_primary_key
        assert key is not None, "an INSERT of one row has its primary key"
        return int(key[0]), token

    def add_admin(self) -> str:
        token = new_token()
        with self.engine.begin() as conn:
            conn.execute(admins_table.insert().values(token_hash=hash_token(token),
                                                      created_at=time.time()))
        return token

    def principal_for_token(self, token: str):
        """``("judge", judge_id)``, ``("admin", None)`` or None for an unknown token."""
        h = hash_token(token)
        with self.read() as conn:
            jid = conn.execute(sa.select(judges_table.c.id).where(
                (judges_table.c.token_hash == h) & judges_table.c.revoked_at.is_(None))).scalar()
            if jid is not None:
                return ("judge", int(jid))
            if conn.execute(sa.select(admins_table.c.id).where(
                    (admins_table.c.token_hash == h) & admins_table.c.revoked_at.is_(None))
                    ).scalar() is not None:
                return ("admin", None)
        return None

    def new_session(self, judge_id, is_admin: bool, now=None) -> tuple[str, str]:
        """A server-side session; returns ``(session_id, csrf_token)``."""
        sid, csrf = new_token(32), new_token(24)
        now = time.time() if now is None else now
        with self.engine.begin() as conn:
            conn.execute(sessions_table.insert().values(
                id_hash=hash_token(sid), judge_id=judge_id, is_admin=bool(is_admin),
                csrf=csrf, created_at=now, last_seen_at=now))
        return sid, csrf

    def session(self, session_id: str):
        with self.read() as conn:
            return conn.execute(sa.select(sessions_table).where(
                sessions_table.c.id_hash == hash_token(session_id))).first()

    def judge(self, judge_id: int):
        with self.read() as conn:
            return conn.execute(sa.select(judges_table).where(
                judges_table.c.id == judge_id)).first()

    def judges(self):
        with self.read() as conn:
            return conn.execute(sa.select(judges_table).order_by(judges_table.c.id)).all()

    def set_judge_params(self, judge_id: int, params: dict) -> None:
        """Store external study parameters (PROLIFIC_PID, ...) with the judge (merged)."""
        with self.engine.begin() as conn:
            old = conn.execute(sa.select(judges_table.c.params).where(
                judges_table.c.id == judge_id)).scalar()
            merged = {**json.loads(old or "{}"), **params}
            conn.execute(judges_table.update().where(judges_table.c.id == judge_id)
                         .values(params=json.dumps(merged)))

    def record_consent(self, judge_id: int, now=None) -> None:
        with self.engine.begin() as conn:
            conn.execute(judges_table.update().where(
                (judges_table.c.id == judge_id) & judges_table.c.consent_at.is_(None))
                .values(consent_at=time.time() if now is None else now))

    # --------------------------------------------------------------- assignment
    def current_claims(self, judge_id: int, now: float) -> list[Claim]:
        """The judge's unexpired, unfinished claims, newest first."""
        s, t = slots_table, trajectories_table
        with self.read() as conn:
            rows = conn.execute(
                sa.select(s.c.id, s.c.claim_id, s.c.trajectory_id, s.c.claimed_at,
                          s.c.lease_expires_at, t.c.ext_id, t.c.gold_score)
                .join(t, t.c.id == s.c.trajectory_id)
                .join(claims_log_table, claims_log_table.c.claim_id == s.c.claim_id)
                .where(held_by(judge_id, now))
                # newest claim first (the log's id orders claims made at the same time)
                .order_by(claims_log_table.c.id.desc())).all()
        return [Claim(r.claim_id, r.trajectory_id, r.ext_id, r.id, r.claimed_at,
                      r.lease_expires_at, r.gold_score is not None) for r in rows]

    def claimable(self, judge_id: int, now: float) -> tuple[list[int], list[int]]:
        """Trajectories this judge may claim now: ``(ordinary ids, gold ids)``.

        Ordinary: a slot is open, and the judge has no live or finished slot on the
        trajectory and has not said "can't judge" on it. Gold: the judge has no live
        or finished slot on it and has not said "can't judge" on it.
        """
        s, t, c = slots_table, trajectories_table, cant_judge_table
        mine = sa.select(s.c.trajectory_id).where(
            (s.c.judge_id == judge_id)
            & (s.c.done_kind.is_not(None) | (s.c.lease_expires_at >= now)))
        cant = sa.select(c.c.trajectory_id).where((c.c.judge_id == judge_id) & effective(c))
        with self.read() as conn:
            ordinary = conn.execute(
                sa.select(s.c.trajectory_id).distinct().where(
                    (s.c.slot_no >= 0) & open_slot(now) & s.c.trajectory_id.not_in(mine)
                    & s.c.trajectory_id.not_in(cant))
                .order_by(s.c.trajectory_id)).scalars().all()
            gold = conn.execute(
                sa.select(t.c.id).where(
                    t.c.gold_score.is_not(None) & t.c.id.not_in(mine) & t.c.id.not_in(cant))
                .order_by(t.c.id)).scalars().all()
        return list(ordinary), list(gold)

    def try_claim(self, judge_id: int, trajectory_id: int, now: float, lease: float):
        """Claim a slot of ``trajectory_id`` for the judge; the :class:`Claim` or None.

        None when another judge took the last open slot first (the caller tries
        another trajectory).
        """
        s, t = slots_table, trajectories_table
        claim_id = new_token(18)
        expires = now + float(lease)
        try:
            with self.write() as conn:
                tr = conn.execute(sa.select(t.c.ext_id, t.c.gold_score).where(
                    t.c.id == trajectory_id)).first()
                if tr is None:
                    return None
                gold = tr.gold_score is not None
                if gold and conn.execute(sa.select(s.c.id).where(
                        (s.c.trajectory_id == trajectory_id)
                        & (s.c.slot_no == -judge_id))).first() is None:
                    sid = conn.execute(s.insert().values(
                        trajectory_id=trajectory_id, slot_no=-judge_id, judge_id=judge_id,
                        claim_id=claim_id, claimed_at=now, lease_expires_at=expires)
                    ).inserted_primary_key[0]
                else:
                    sid = self._take_slot(conn, judge_id, trajectory_id, claim_id, now, expires)
                    if sid is None:
                        return None
                conn.execute(claims_log_table.insert().values(
                    claim_id=claim_id, judge_id=judge_id, trajectory_id=trajectory_id,
                    slot_id=sid, claimed_at=now, lease_expires_at=expires))
        except IntegrityError:
            return None  # a concurrent claim by the same judge on this trajectory (rule 8)
        return Claim(claim_id, trajectory_id, tr.ext_id, int(sid), now, expires, gold)

    def _take_slot(self, conn, judge_id, trajectory_id, claim_id, now, expires):
        """Claim an open slot of the trajectory in ``conn``: its id, or None if none is open.

        The judge's own expired slot comes first (rule 8 forbids it a second one),
        then the judge's gold slot or the ordinary slots in order.
        """
        s = slots_table
        sid = conn.execute(
            sa.select(s.c.id).where(
                (s.c.trajectory_id == trajectory_id)
                & ((s.c.slot_no >= 0) | (s.c.slot_no == -judge_id)) & open_slot(now))
            .order_by(sa.case((s.c.judge_id == judge_id, 0), else_=1), s.c.slot_no)
            .limit(1)).scalar()
        if sid is None:
            return None
        # re-check the slot is open: another judge may have claimed it since the select
        n = conn.execute(s.update().where((s.c.id == sid) & open_slot(now)).values(
            judge_id=judge_id, claim_id=claim_id, claimed_at=now,
            lease_expires_at=expires)).rowcount
        return sid if n == 1 else None

    def n_done(self, judge_id: int) -> int:
        """Effective scores plus effective "can't judge" records of the judge."""
        with self.read() as conn:
            return sum(int(conn.execute(sa.select(sa.func.count()).select_from(table).where(
                (table.c.judge_id == judge_id) & effective(table))).scalar_one())
                for table in (scores_table, cant_judge_table))

    # -------------------------------------------------------------- submissions
    def _replay(self, judge_id, csid, fingerprint):
        with self.read() as conn:
            row = conn.execute(_SUBMISSION, {"judge_id": judge_id, "csid": csid}).first()
        if row is None:
            return None
        if row.fingerprint != fingerprint:
            raise Conflict(f"client_submission_id {csid!r} was already used for a different "
                           "submission")
        return json.loads(row.ack)

    def _submit(self, judge_id, csid, kind, fingerprint, now, record, touch=None):
        """Store a submission once per ``client_submission_id``; ``(ack, replayed)``.

        ``record(conn, submission_id) -> (target_id, ack)`` writes the record. The
        submission row (inserted first: a retry fails on its unique index, and a racing
        copy waits on it until the first commits, then fails; either is answered from
        the stored row), the record and the acknowledgement are one transaction and one
        commit (rules 4 and 5). ``touch``: the hash of a session whose last use moves to
        ``now`` in the same transaction.
        """
        try:
            with self.write() as conn:
                sub = conn.execute(_INSERT_SUBMISSION, {
                    "judge_id": judge_id, "client_submission_id": csid, "kind": kind,
                    "fingerprint": fingerprint, "ack": "", "created_at": now}
                ).inserted_primary_key[0]
                target_id, ack = record(conn, sub)
                conn.execute(_ACK_SUBMISSION, {"sub": sub, "b_target": target_id,
                                               "b_ack": json.dumps(ack)})
                if touch is not None:
                    conn.execute(_TOUCH_SESSION, {"h": touch, "b_now": now})
        except IntegrityError:
            # this submission was stored before (a retry), or a copy committed first
            replay = self._replay(judge_id, csid, fingerprint)
            if replay is None:
                raise
            return replay, True
        return ack, False

    def _held_slot(self, conn, judge_id, trajectory_id, now):
        """The judge's live slot on the trajectory (with the trajectory's ``ext_id``), or
        the right error."""
        s = slots_table
        row = conn.execute(_HELD_SLOT, {"trajectory_id": trajectory_id, "judge_id": judge_id,
                                        "now": now}).first()
        if row is not None:
            return row
        ever = conn.execute(sa.select(sa.func.count()).select_from(claims_log_table).where(
            (claims_log_table.c.judge_id == judge_id)
            & (claims_log_table.c.trajectory_id == trajectory_id))).scalar()
        done = conn.execute(sa.select(sa.func.count()).select_from(s).where(
            (s.c.trajectory_id == trajectory_id) & (s.c.judge_id == judge_id)
            & s.c.done_kind.is_not(None))).scalar()
        if done:
            raise Conflict("trajectory_id: you have already scored this trajectory (undo it "
                           "first to change the score)")
        if ever:
            raise ClaimExpired("trajectory_id: your claim on this trajectory expired and it "
                               "went back to the pool; load the next one")
        raise NotClaimed("trajectory_id: this trajectory is not assigned to you")

    def _finish_slot(self, conn, slot, judge_id, now, values: dict) -> None:
        """Update the judge's held slot; :class:`ClaimExpired` if the claim ended meanwhile."""
        s = slots_table
        n = conn.execute(s.update().where(
            (s.c.id == slot.id) & (s.c.claim_id == slot.claim_id) & held_by(judge_id, now))
            .values(values)).rowcount
        if n != 1:
            raise ClaimExpired("trajectory_id: your claim on this trajectory expired "
                               "while you submitted; load the next one")

    def _ext_id(self, conn, trajectory_id) -> str:
        return conn.execute(sa.select(trajectories_table.c.ext_id).where(
            trajectories_table.c.id == trajectory_id)).scalar()

    def submit_score(self, judge_id: int, trajectory_id: int, value: float, csid: str,
                     now: float, touch: str | None = None):
        """Store one score (one transaction, one commit); returns ``(ack, replayed)``.

        Raises :class:`NotClaimed`, :class:`ClaimExpired` or :class:`Conflict`
        (nothing is stored then). ``touch``: a session's hash whose last use is
        recorded in the same transaction (:meth:`live_session` with ``touch=False``).
        """
        fp = json.dumps(["score", int(trajectory_id), float(value)])

        def record(conn, _sub):
            slot = self._held_slot(conn, judge_id, trajectory_id, now)
            score_id = conn.execute(_INSERT_SCORE, {
                "judge_id": judge_id, "trajectory_id": trajectory_id, "value": float(value),
                "submitted_at": now, "client_submission_id": csid,
                "claim_id": slot.claim_id}).inserted_primary_key[0]
            n = conn.execute(_FINISH_SCORE, {"slot": slot.id, "claim": slot.claim_id,
                                             "b_judge": judge_id, "now": now,
                                             "b_done": score_id}).rowcount
            if n != 1:
                raise ClaimExpired("trajectory_id: your claim on this trajectory expired "
                                   "while you submitted; load the next one")
            return score_id, {"ok": True, "kind": "score", "score_id": int(score_id),
                              "trajectory_id": slot.ext_id,
                              "value": float(value), "submitted_at": now,
                              "client_submission_id": csid}

        return self._submit(judge_id, csid, "score", fp, now, record, touch)

    def submit_cant_judge(self, judge_id: int, trajectory_id: int, csid: str, now: float,
                          cap: int | None = None):
        """Record "can't judge" (its own table; the slot goes back to the pool).

        With ``cap``, a judge who already has ``cap`` effective "can't judge"
        records is refused (:class:`CantJudgeCap`); the count is taken in the
        record's transaction, after a retry's replay.
        """
        fp = json.dumps(["cant", int(trajectory_id)])

        def record(conn, _sub):
            if cap is not None:
                c = cant_judge_table
                n = conn.execute(sa.select(sa.func.count()).select_from(c).where(
                    (c.c.judge_id == judge_id) & effective(c))).scalar()
                if n >= cap:
                    raise CantJudgeCap(f"cant_judge: you have used all {cap} \"can't judge\" "
                                       "answers of your share; please give this walk a score")
            slot = self._held_slot(conn, judge_id, trajectory_id, now)
            cid = conn.execute(cant_judge_table.insert().values(
                judge_id=judge_id, trajectory_id=trajectory_id, submitted_at=now,
                client_submission_id=csid, claim_id=slot.claim_id)).inserted_primary_key[0]
            self._finish_slot(conn, slot, judge_id, now, {
                "judge_id": None, "claim_id": None, "claimed_at": None,
                "lease_expires_at": None})
            return cid, {"ok": True, "kind": "cant_judge", "cant_judge_id": int(cid),
                         "trajectory_id": slot.ext_id,
                         "submitted_at": now, "client_submission_id": csid}

        return self._submit(judge_id, csid, "cant", fp, now, record)

    def undo_last(self, judge_id: int, csid: str, now: float, window: float, lease: float):
        """Undo the judge's last score or "can't judge" if it is at most ``window`` s old.

        An audit row marks it undone (the record stays); the trajectory goes back to
        the judge under a new claim (an undone score's own slot; after an undone
        "can't judge", an open slot if one is left), so the next page asks again.
        """
        fp = json.dumps(["undo"])

        def record(conn, sub):
            st, s = submissions_table, slots_table
            last = conn.execute(sa.select(st).where(
                (st.c.judge_id == judge_id) & st.c.kind.in_(("score", "cant"))
                & (st.c.id != sub)).order_by(st.c.id.desc()).limit(1)).first()
            if last is None:
                raise Conflict("undo: there is nothing to undo")
            table = scores_table if last.kind == "score" else cant_judge_table
            tid, live = conn.execute(sa.select(
                table.c.trajectory_id, effective(table).label("live")).where(
                table.c.id == last.target_id)).one()
            if not live:
                raise Conflict("undo: your last submission was already undone")
            if now - last.created_at > window:
                raise Conflict(f"undo: too late; a submission can be undone for {window:g} s")
            conn.execute(audit_table.insert().values(judge_id=judge_id, kind="undo",
                                                     target_kind=last.kind,
                                                     target_id=last.target_id, at=now,
                                                     client_submission_id=csid))
            claim_id = new_token(18)
            if last.kind == "score":
                slot_id = conn.execute(sa.select(s.c.id).where(
                    (s.c.done_kind == "score") & (s.c.done_id == last.target_id))).scalar()
                conn.execute(s.update().where(s.c.id == slot_id).values(
                    done_kind=None, done_id=None, judge_id=judge_id, claim_id=claim_id,
                    claimed_at=now, lease_expires_at=now + lease))
            else:  # the slot went back to the pool: take one again if one is still open
                slot_id = self._take_slot(conn, judge_id, tid, claim_id, now, now + lease)
            if slot_id is not None:
                conn.execute(claims_log_table.insert().values(
                    claim_id=claim_id, judge_id=judge_id, trajectory_id=tid, slot_id=slot_id,
                    claimed_at=now, lease_expires_at=now + lease))
            return last.target_id, {
                "ok": True, "kind": "undo",
                "undone": "score" if last.kind == "score" else "cant_judge",
                "undone_id": int(last.target_id), "trajectory_id": self._ext_id(conn, tid),
                "claim_id": claim_id if slot_id is not None else None,
                "at": now, "client_submission_id": csid}

        return self._submit(judge_id, csid, "undo", fp, now, record)

    # ------------------------------------------------------------------ reading
    def effective_scores(self):
        """Scores without an undo, in submission order.

        Returns
        -------
        rows : list of Row
            With ``id, judge_id, trajectory_id, ext_id, value, submitted_at,
            client_submission_id, gold_score``.
        """
        sc, t = scores_table, trajectories_table
        with self.read() as conn:
            return conn.execute(
                sa.select(sc.c.id, sc.c.judge_id, sc.c.trajectory_id, t.c.ext_id, sc.c.value,
                          sc.c.submitted_at, sc.c.client_submission_id, t.c.gold_score)
                .join(t, t.c.id == sc.c.trajectory_id).where(effective(sc))
                .order_by(sc.c.id)).all()

    def effective_cant_judge(self):
        """"Can't judge" records without an undo, in submission order (``id, judge_id,
        trajectory_id, ext_id, submitted_at, client_submission_id``)."""
        c, t = cant_judge_table, trajectories_table
        with self.read() as conn:
            return conn.execute(
                sa.select(c.c.id, c.c.judge_id, c.c.trajectory_id, t.c.ext_id,
                          c.c.submitted_at, c.c.client_submission_id)
                .join(t, t.c.id == c.c.trajectory_id).where(effective(c))
                .order_by(c.c.id)).all()

    def all_score_rows(self):
        """Every score row ever stored (undone ones too), for audits and tests."""
        with self.read() as conn:
            return conn.execute(sa.select(scores_table).order_by(scores_table.c.id)).all()

    def change_counter(self) -> int:
        """A number that grows with every stored submission (drives the refit)."""
        with self.read() as conn:
            return int(conn.execute(sa.select(sa.func.coalesce(
                sa.func.max(submissions_table.c.id), 0))).scalar_one())

    def integrity_check(self) -> str:
        """``PRAGMA integrity_check`` on SQLite ("ok" when sound); "ok" elsewhere."""
        if not self.is_sqlite:
            return "ok"
        with self.read() as conn:
            return str(conn.exec_driver_sql("PRAGMA integrity_check").scalar())

