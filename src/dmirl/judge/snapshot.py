"""The effective scores at one moment, and what the ratings code makes of them.

A :class:`Snapshot` holds one row per effective score ``(judge, trajectory,
value, gold reference)``; the results page and ``dmirl judge export`` read
calibrated values and agreement statistics off it (:mod:`dmirl.ratings`).
"""

from __future__ import annotations

import copy
import hashlib
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Snapshot", "snapshot", "calibrated_values", "agreement_of"]


@dataclass(frozen=True)
class Snapshot:
    """The effective scores at one moment (one row per score).

    Attributes
    ----------
    judge : (m,) int ndarray
    trajectory : (m,) int ndarray
        Trajectory ids (rows of ``Study.psi``).
    value : (m,) float ndarray
    gold_reference : (m,) float ndarray
        The item's reference score for gold items, NaN otherwise.
    counter : int
        The storage change counter it was taken at.
    """

    judge: np.ndarray
    trajectory: np.ndarray
    value: np.ndarray
    gold_reference: np.ndarray
    counter: int


def snapshot(storage) -> Snapshot:
    """The storage's effective scores now (:meth:`~dmirl.judge.storage.Storage.effective_scores`)."""
    counter = storage.change_counter()
    rows = storage.effective_scores()
    return Snapshot(np.array([r.judge_id for r in rows], dtype=np.int64),
                    np.array([r.trajectory_id for r in rows], dtype=np.int64),
                    np.array([r.value for r in rows], dtype=np.float64),
                    np.array([np.nan if r.gold_score is None else r.gold_score for r in rows],
                             dtype=np.float64),
                    counter)


def calibrated_values(snap: Snapshot, mode: str, scale=None):
    """Per-score calibrated values and a note for the page.

    Parameters
    ----------
    snap : Snapshot
    mode : {"raw", "zscore", "gold", "model"}
        (:func:`dmirl.ratings.calibrate_scores`).
    scale : Scale, optional
        The study's scale; its range bounds the note's out-of-range count.

    Returns
    -------
    values : (m,) float ndarray
        Row i is the calibrated ``snap.value[i]``.
    note : str
    """
    from ..ratings import calibrate_scores

    if mode == "gold" and snap.value.size and not np.isfinite(snap.gold_reference).any():
        return snap.value.copy(), "gold: no gold items scored yet, raw scores used"
    return calibrate_scores(snap.judge, snap.value, mode, gold_reference=snap.gold_reference,
                            scale=None if scale is None else (scale.lo, scale.hi),
                            items=snap.trajectory)


#: The latest ``(digest of the scores, agreement)``: a refit whose scores did not change
#: (another calibration chosen) reuses it.
_LATEST_AGREEMENT: list[tuple[bytes, dict[str, Any]]] = []


def agreement_of(snap: Snapshot) -> dict:
    """:func:`dmirl.ratings.agreement_summary` of the snapshot (a judge's repeats averaged;
    the bootstrap seeded, so the same scores give the same intervals).

    The statistics depend on the raw scores only, so the latest result is kept and
    returned again (a copy) while the ``(judge, trajectory, value)`` rows are the same.
    """
    from ..ratings import agreement_summary, ratings_from_rows

    if snap.value.size == 0:
        return {"judges": [], "alpha": None, "alpha_ci": None, "alpha_note": "no scores yet",
                "icc_reml": None, "icc_reml_note": "no scores yet", "icc": None,
                "icc_note": "", "warnings": []}
    digest = hashlib.sha256()
    for a in (snap.judge, snap.trajectory, snap.value):
        arr = np.ascontiguousarray(a)
        digest.update(f"{arr.dtype.str}{arr.shape}".encode())
        digest.update(arr.tobytes())
    key = digest.digest()
    latest = _LATEST_AGREEMENT[0] if _LATEST_AGREEMENT else None
    if latest is not None and latest[0] == key:
        return copy.deepcopy(latest[1])
    rows = zip(snap.judge.tolist(), snap.trajectory.tolist(), snap.value.tolist())
    out = agreement_summary(ratings_from_rows(rows, duplicates="mean"))
    _LATEST_AGREEMENT[:] = [(key, copy.deepcopy(out))]
    return out
