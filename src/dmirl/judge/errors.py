"""The requests a study refuses, each with the HTTP status the app answers it with
(the storage raises them; :mod:`dmirl.judge.app` turns them into replies)."""

from __future__ import annotations

__all__ = ["StudyError", "NotFound", "NotClaimed", "ClaimExpired", "Conflict", "CantJudgeCap"]


class StudyError(Exception):
    """A request the study refuses; ``status`` is the HTTP status the app answers with."""

    status = 400


class NotFound(StudyError):
    status = 404


class NotClaimed(StudyError):
    status = 409


class ClaimExpired(StudyError):
    status = 410


class Conflict(StudyError):
    status = 409


class CantJudgeCap(StudyError):
    """More "can't judge" answers than count toward a judge's share."""

    status = 422
