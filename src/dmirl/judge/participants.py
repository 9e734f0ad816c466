"""Who took part and how: one row per judge for the admin page and the export.

The row of a judge holds their study-site parameters (``PROLIFIC_PID``,
``STUDY_ID``, ``SESSION_ID``), their open-link seat, practice answers near the
reference, the qualification, gold misses and the flag
(:class:`~dmirl.judge.protocol.Protocol`), their "can't judge" count and their
exit answer.
"""

from __future__ import annotations

import json
from collections import defaultdict

from .protocol import Protocol, gold_misses
from .protocol_store import ProtocolRecords
from .scale import Scale

__all__ = ["participant_rows", "PARTICIPANT_COLUMNS"]

#: The protocol columns of the scores export, after the score columns.
PARTICIPANT_COLUMNS = ("flagged", "PROLIFIC_PID", "STUDY_ID", "SESSION_ID", "qualification",
                       "exit_answer")


def participant_rows(storage) -> list[dict]:
    """One dict per judge (in id order); keys: ``judge, name, PROLIFIC_PID, STUDY_ID,
    SESSION_ID, seat, practice, practice_near, qualification, gold, gold_misses,
    flagged, cant_judge, exit_answer``.

    ``qualification`` is ``"passed"``, ``"failed"``, ``"pending"`` (practice not
    finished) or ``""`` when the study has no qualification rule.
    """
    cfg = storage.config()
    proto = Protocol.from_config(cfg, Scale.from_dict(cfg["scale"]))
    rec = ProtocolRecords(storage)
    protos, seats = rec.judge_protocols(), rec.open_seats()
    practice = defaultdict(list)
    for a in rec.practice_answers():
        practice[a.judge_id].append((a.value, a.reference))
    gold = defaultdict(list)
    for r in storage.effective_scores():
        if r.gold_score is not None:
            gold[r.judge_id].append((r.value, r.gold_score))
    cant: defaultdict[int, int] = defaultdict(int)
    for r in storage.effective_cant_judge():
        cant[r.judge_id] += 1
    out = []
    for j in storage.judges():
        params = json.loads(j.params or "{}")
        jp = protos.get(j.id)
        if not proto.qualifying:
            qual = ""
        elif jp is None or jp.qualified is None:
            qual = "pending"
        else:
            qual = "passed" if jp.qualified else "failed"
        tol = proto.qualify_tol if proto.qualifying else None
        near = (sum(abs(v - r) <= tol + 1e-9 for v, r in practice[j.id])
                if tol is not None else None)
        out.append({
            "judge": j.id, "name": j.name,
            "PROLIFIC_PID": params.get("PROLIFIC_PID", ""),
            "STUDY_ID": params.get("STUDY_ID", ""), "SESSION_ID": params.get("SESSION_ID", ""),
            "seat": seats.get(j.id, (None, None))[0],
            "practice": len(practice[j.id]), "practice_near": near,
            "qualification": qual, "gold": len(gold[j.id]),
            "gold_misses": gold_misses(gold[j.id], proto.gold_tolerance),
            "flagged": proto.flagged(gold[j.id]), "cant_judge": cant[j.id],
            "exit_answer": "" if jp is None or jp.exit_answer is None else jp.exit_answer,
        })
    return out
