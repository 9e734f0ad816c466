"""The study protocol's records: example and practice walks, qualification, exit answers,
the open study link's seats (SQLAlchemy Core, the tables of schema version 2).

:class:`ProtocolRecords` queries a :class:`~dmirl.judge.storage.Storage`'s database
through its engines and keeps the storage rules (numbered in
:mod:`dmirl.judge.storage`; rules 10-12 are this module's):

10. **Practice is never a score.** A practice answer is a row of
    ``dmirl_practice`` (never of ``dmirl_scores``), written once per practice
    walk handed out: a conditional ``UPDATE ... WHERE answered_at IS NULL``; a
    retry with the same ``client_submission_id`` replays the acknowledgement,
    another answer is a :class:`~dmirl.judge.storage.Conflict`.
11. **Decided once.** A judge's qualification (passed or failed) and exit answer
    are each written once: later writes change nothing.
12. **One seat per participant.** A participant of the open study link (by
    Prolific id, or an anonymous id) gets one judge: ``participant`` is unique;
    seats are numbered 1, 2, ... with a unique key, so two joins racing for the
    last seat cannot both get it, and no seat beyond ``max_judges`` is made.
"""

from __future__ import annotations

import json
import secrets
from typing import NamedTuple

import sqlalchemy as sa
from sqlalchemy.exc import IntegrityError

from .schema import (
    cant_judge_table,
    claims_log_table,
    judge_protocol_table,
    judges_table,
    open_seats_table,
    practice_table,
    protocol_items_table,
    scores_table,
    trajectories_table,
)
from .storage import Conflict, NotClaimed, effective, hash_token

__all__ = ["ProtocolRecords", "ProtocolItem", "task_token"]


def _n_effective(t):
    return (sa.select(sa.func.count()).select_from(t)
            .where((t.c.judge_id == sa.bindparam("judge_id")) & effective(t)).scalar_subquery())


# Statements of every request, built once.
_N_EFFECTIVE = sa.select(_n_effective(scores_table), _n_effective(cant_judge_table))
_FIRST = claims_log_table.alias("first")
_CLAIM_FOR_TASK = sa.select(
    claims_log_table.c.trajectory_id,
    sa.select(sa.func.min(_FIRST.c.claimed_at)).where(
        (_FIRST.c.judge_id == claims_log_table.c.judge_id)
        & (_FIRST.c.trajectory_id == claims_log_table.c.trajectory_id)).scalar_subquery()
).where((claims_log_table.c.claim_id == sa.bindparam("task_id"))
        & (claims_log_table.c.judge_id == sa.bindparam("judge_id")))


def task_token() -> str:
    """A fresh opaque task id, the shape of every claim id (24 URL-safe characters)."""
    return secrets.token_urlsafe(18)


class ProtocolItem(NamedTuple):
    """An example or practice walk: its id, place in the order, states and reference score."""

    id: int
    position: int
    states: list
    reference: float


class ProtocolRecords:
    """The protocol's queries on a study's database.

    Parameters
    ----------
    storage : Storage
        The study; its ``engine`` takes the writes and its ``reader`` the reads.
    """

    def __init__(self, storage):
        self.storage = storage
        self.engine, self.read = storage.engine, storage.read

    # ------------------------------------------------------------- the items
    def add_protocol_items(self, kind: str, sequences, references) -> int:
        """Append example (``kind="anchor"``) or practice (``"practice"``) walks with their
        reference scores; returns how many."""
        if kind not in ("anchor", "practice"):
            raise ValueError(f"kind: expected 'anchor' or 'practice', got {kind!r}")
        p = protocol_items_table
        with self.engine.begin() as conn:
            start = conn.execute(sa.select(sa.func.coalesce(sa.func.max(p.c.position), -1))
                                 .where(p.c.kind == kind)).scalar() + 1
            rows = [{"kind": kind, "position": start + i,
                     "states": json.dumps([int(x) for x in seq]), "reference": float(ref)}
                    for i, (seq, ref) in enumerate(zip(sequences, references))]
            if rows:
                conn.execute(p.insert(), rows)
        return len(rows)

    def protocol_items(self, kind: str) -> list:
        """The items of ``kind`` in order: rows ``id, position, states (list), reference``."""
        p = protocol_items_table
        with self.read() as conn:
            rows = conn.execute(sa.select(p).where(p.c.kind == kind)
                                .order_by(p.c.position)).all()
        return [ProtocolItem(r.id, r.position, json.loads(r.states), r.reference) for r in rows]

    # --------------------------------------------------------------- practice
    def practice_task(self, judge_id: int, now: float):
        """The judge's open practice walk (handed out now if none is), or None when every
        practice walk is answered. A row of ``dmirl_practice``."""
        pr, p = practice_table, protocol_items_table
        for _ in range(3):
            with self.read() as conn:
                row = conn.execute(sa.select(pr).where(
                    (pr.c.judge_id == judge_id) & pr.c.answered_at.is_(None))
                    .order_by(pr.c.id).limit(1)).first()
                if row is not None:
                    return row
                item = conn.execute(sa.select(p.c.id).where(
                    (p.c.kind == "practice")
                    & p.c.id.not_in(sa.select(pr.c.item_id).where(pr.c.judge_id == judge_id)))
                    .order_by(p.c.position).limit(1)).scalar()
            if item is None:
                return None
            try:
                with self.engine.begin() as conn:
                    conn.execute(pr.insert().values(judge_id=judge_id, item_id=item,
                                                    task_id=task_token(), issued_at=now))
            except IntegrityError:
                pass  # the same judge's other request handed it out first: read it
        raise RuntimeError("practice: could not hand out a practice walk")

    def practice_by_task(self, task_id: str):
        """The practice row of an opaque task id, with the item's ``reference`` and
        ``states``; None for an unknown id."""
        pr, p = practice_table, protocol_items_table
        with self.read() as conn:
            return conn.execute(sa.select(pr, p.c.reference, p.c.states)
                                .join(p, p.c.id == pr.c.item_id)
                                .where(pr.c.task_id == str(task_id))).first()

    def answer_practice(self, judge_id: int, task_id: str, value: float, csid: str,
                        now: float):
        """Store a practice answer once (rule 10); returns ``(ack, replayed)``.

        The acknowledgement carries the reference score (the page's feedback).
        """
        pr = practice_table
        row = self.practice_by_task(task_id)
        if row is None or row.judge_id != judge_id:
            raise NotClaimed("task_id: this walk is not assigned to you")

        def ack(r, v, at, c):
            return {"ok": True, "kind": "practice", "task_id": r.task_id, "value": float(v),
                    "reference": float(r.reference), "submitted_at": at,
                    "client_submission_id": c}

        if row.answered_at is None:
            with self.engine.begin() as conn:
                n = conn.execute(pr.update().where(
                    (pr.c.id == row.id) & pr.c.answered_at.is_(None)).values(
                    value=float(value), answered_at=now, client_submission_id=csid)).rowcount
            if n == 1:
                return ack(row, value, now, csid), False
            row = self.practice_by_task(task_id)
        if row.client_submission_id == csid and abs(row.value - float(value)) < 1e-12:
            return ack(row, row.value, row.answered_at, csid), True
        raise Conflict("task_id: you have already answered this practice walk")

    def practice_answers(self, judge_id: int | None = None) -> list:
        """Answered practice walks (``judge_id, value, reference, answered_at``), in order."""
        pr, p = practice_table, protocol_items_table
        q = (sa.select(pr.c.judge_id, pr.c.value, p.c.reference, pr.c.answered_at)
             .join(p, p.c.id == pr.c.item_id).where(pr.c.answered_at.is_not(None)))
        if judge_id is not None:
            q = q.where(pr.c.judge_id == judge_id)
        with self.read() as conn:
            return conn.execute(q.order_by(pr.c.id)).all()

    # ------------------------------------------------- qualification and exit
    def judge_protocol(self, judge_id: int):
        """The judge's ``qualified, decided_at, exit_answer, exit_at`` row, or None."""
        jp = judge_protocol_table
        with self.read() as conn:
            return conn.execute(sa.select(jp).where(jp.c.judge_id == judge_id)).first()

    def judge_protocols(self) -> dict:
        """Every judge's protocol row, by judge id."""
        with self.read() as conn:
            return {r.judge_id: r for r in conn.execute(sa.select(judge_protocol_table)).all()}

    def _protocol_write(self, judge_id, column, values):
        jp = judge_protocol_table
        with self.engine.begin() as conn:
            if conn.execute(sa.select(jp.c.judge_id).where(jp.c.judge_id == judge_id)).first():
                conn.execute(jp.update().where(
                    (jp.c.judge_id == judge_id) & jp.c[column].is_(None)).values(values))
                return
        try:
            with self.engine.begin() as conn:
                conn.execute(jp.insert().values(judge_id=judge_id, **values))
        except IntegrityError:  # a concurrent first write: write into its row
            with self.engine.begin() as conn:
                conn.execute(jp.update().where(
                    (jp.c.judge_id == judge_id) & jp.c[column].is_(None)).values(values))

    def decide_qualification(self, judge_id: int, passed: bool, now: float) -> bool:
        """Record the judge's qualification once (rule 11); returns the stored decision."""
        self._protocol_write(judge_id, "qualified", {"qualified": bool(passed),
                                                     "decided_at": now})
        return bool(self.judge_protocol(judge_id).qualified)

    def record_exit_answer(self, judge_id: int, text: str, now: float) -> bool:
        """Store the judge's exit answer once (rule 11); False when one was stored before."""
        before = self.judge_protocol(judge_id)
        if before is not None and before.exit_answer is not None:
            return False
        self._protocol_write(judge_id, "exit_answer", {"exit_answer": str(text),
                                                       "exit_at": now})
        return True

    # ------------------------------------------------------------- counting
    def n_effective(self, judge_id: int) -> tuple[int, int]:
        """The judge's effective ``(scores, "can't judge" records)``."""
        with self.read() as conn:
            n_scores, n_cant = conn.execute(_N_EFFECTIVE, {"judge_id": judge_id}).one()
            return int(n_scores), int(n_cant)

    def gold_answers(self, judge_id: int) -> list:
        """The judge's effective scores on gold items: ``(value, gold_score)`` pairs."""
        sc, t = scores_table, trajectories_table
        with self.read() as conn:
            return [tuple(r) for r in conn.execute(
                sa.select(sc.c.value, t.c.gold_score).join(t, t.c.id == sc.c.trajectory_id)
                .where((sc.c.judge_id == judge_id) & t.c.gold_score.is_not(None)
                       & effective(sc)).order_by(sc.c.id)).all()]

    def claim_for_task(self, judge_id: int, task_id: str):
        """``(trajectory_id, first_seen)`` of the judge's claim ``task_id``: the
        trajectory, and when the judge was first handed it (any claim); None if the
        judge never held that claim."""
        with self.read() as conn:
            row = conn.execute(_CLAIM_FOR_TASK, {"task_id": str(task_id),
                                                 "judge_id": judge_id}).first()
        return None if row is None else (int(row[0]), float(row[1]))

    # ------------------------------------------------------------ open link
    def open_seat(self, participant: str, name: str, params: dict, max_judges, now: float):
        """The judge of an open-link participant, made on their first join (rule 12).

        Returns ``(judge_id, new)``, or ``(None, False)`` when the study is full
        (``max_judges`` seats taken; None for no limit).
        """
        o = open_seats_table
        for _ in range(20):
            with self.read() as conn:
                jid = conn.execute(sa.select(o.c.judge_id).where(
                    o.c.participant == participant)).scalar()
                if jid is not None:
                    return int(jid), False
                taken = int(conn.execute(sa.select(sa.func.coalesce(
                    sa.func.max(o.c.seat), 0))).scalar())
            if max_judges is not None and taken >= int(max_judges):
                return None, False
            try:
                with self.engine.begin() as conn:
                    jid = conn.execute(judges_table.insert().values(
                        name=str(name), token_hash=hash_token(task_token() + task_token()),
                        created_at=now, params=json.dumps(params))).inserted_primary_key[0]
                    conn.execute(o.insert().values(seat=taken + 1, participant=participant,
                                                   judge_id=jid, created_at=now))
                return int(jid), True
            except IntegrityError:
                continue  # another join took that seat, or this participant joined twice
        raise RuntimeError("open link: could not give the participant a seat")

    def open_seats(self) -> dict:
        """``judge_id -> (seat, participant)`` of every open-link participant."""
        o = open_seats_table
        with self.read() as conn:
            return {r.judge_id: (r.seat, r.participant)
                    for r in conn.execute(sa.select(o).order_by(o.c.seat)).all()}

