"""Wiring of the results page to the analysis modules.

The results page calls three things: :mod:`dmirl.judge.calibration` (raw /
z-score / gold-calibrated scores and the per-trajectory consensus),
:mod:`dmirl.judge.agreement` (Krippendorff's alpha, ICC, per-judge bias and
scale) and :mod:`dmirl.judge.live` (the refit: DM-IRL weights, reward heatmap
and policy arrows over the image, f, floor and roof, the bound report). This
module adapts the app's :class:`~dmirl.judge.results.Snapshot` to their
interfaces (one row per score: ``(judge, trajectory, value)``), and draws the
plain image shown before the first fit.
"""

from __future__ import annotations

import io

import numpy as np


# ------------------------------------------------------------------ calibration
def _rows(snap):
    return list(zip(snap.judge.tolist(), snap.trajectory.tolist(), snap.value.tolist()))


def calibrate(snap, mode, scale=None):
    """Per-score calibrated values ``(m,)`` and a note for the page
    (:func:`dmirl.judge.calibration.calibrate_scores`)."""
    from .calibration import calibrate_scores

    if mode == "gold" and snap.value.size and not np.isfinite(snap.gold_reference).any():
        return snap.value.copy(), "gold: no gold items scored yet, raw scores used"
    return calibrate_scores(snap.judge, snap.value, mode, gold_reference=snap.gold_reference,
                            scale=None if scale is None else (scale.lo, scale.hi))


# -------------------------------------------------------------------- agreement
def agreement(snap) -> dict:
    from .agreement import agreement_summary, ratings_from_rows

    if snap.value.size == 0:
        return {"judges": [], "alpha": None, "alpha_note": "no scores yet", "icc": None,
                "icc_note": ""}
    return agreement_summary(ratings_from_rows(_rows(snap), duplicates="mean"))


# ------------------------------------------------------------------------ refit
def refit(study, trajectory, values, fit_number, time_budget=10.0) -> dict:
    """:func:`dmirl.judge.live.refit_summary`: DM-IRL on one row per score (so repeated
    scores of a trajectory let the bound report estimate the judges' noise)."""
    from .live import refit_summary

    return refit_summary(study, np.asarray(trajectory, dtype=np.int64), values,
                         method=study.config.get("method", "l2"), fit_number=fit_number,
                         time_budget=time_budget)


def _image(study):
    from PIL import Image

    return Image.open(io.BytesIO(study.image_png)).convert("RGB")


def image_only_png(study) -> bytes:
    buf = io.BytesIO()
    _image(study).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()
