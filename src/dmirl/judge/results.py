"""The admin results page's data: a background refit of the reward as scores come in.

:class:`Refitter` runs one daemon thread. Whenever the study's submissions
change (or the admin picks another calibration) it takes a snapshot of the
effective scores, maps them with the chosen calibration
(:mod:`dmirl.ratings.calibration`: ``raw``, per-judge ``zscore``, or ``gold``:
a linear map per judge fitted on its gold items), refits DM-IRL and draws the
reward heatmap and the learned policy over the image (:mod:`dmirl.judge.live`),
and computes agreement (:mod:`dmirl.ratings.agreement`). Fits are numbered;
the page shows which fit it shows, on how many scores, and when. A fit runs
on a snapshot, so a slow fit never blocks a judge; when several scores arrive
during a fit, the next fit takes all of them at once (fits coalesce), so the
work is bounded by one fit at a time whatever the rate of scores.
"""

from __future__ import annotations

import logging
import threading
import time

import numpy as np

from .snapshot import Snapshot, agreement_of, calibrated_values, snapshot

__all__ = ["Refitter", "Snapshot", "CALIBRATIONS", "snapshot", "compute_results"]

log = logging.getLogger("dmirl.judge")

#: Calibrations offered on the results page (docs/judge.md).
CALIBRATIONS = {
    "raw": "raw scores",
    "zscore": "per-judge z-scores (mean 0, spread 1 per judge, mapped back to the scale)",
    "gold": "gold-calibrated (a linear map per judge fitted on its gold items)",
}


def compute_results(study, snap: Snapshot, calibration: str = "raw", fit_number: int = 1,
                    time_budget: float = 10.0) -> dict:
    """One refit on a snapshot.

    Returns
    -------
    out : dict with ``summary`` (strict-JSON page data), ``png`` (bytes of the
        reward map) and ``model`` (the fitted estimator or None).
    """
    from .live import refit_summary

    values, cal_note = calibrated_values(snap, calibration, study.scale)
    agreement = agreement_of(snap)
    # one row per score, so repeated scores of a trajectory let the bound report
    # estimate the judges' noise
    fit = refit_summary(study, np.asarray(snap.trajectory, dtype=np.int64), values,
                        method=study.config.get("method", "l2"), fit_number=fit_number,
                        time_budget=time_budget)
    summary = {**fit["summary"], "n_scores": int(snap.value.size),
               "n_trajectories_scored": int(np.unique(snap.trajectory).size),
               "calibration": calibration, "calibration_note": cal_note,
               "agreement": agreement, "fit_no": fit_number}
    return {"summary": summary, "png": fit["png"], "model": fit.get("model")}


class Refitter:
    """The background refit loop of a running app (thread-safe readers)."""

    def __init__(self, storage, study, poll: float = 0.5, min_interval: float = 2.0):
        self.storage, self.study, self.poll = storage, study, float(poll)
        self.min_interval = float(min_interval)
        self.time_budget = 10.0  # seconds per fit (dmirl.judge.live skips late stages)
        self.calibration = "raw"
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread = None
        self._fit_no = 0
        self._latest = None  # dict from compute_results plus fit metadata
        self._seen = None  # (counter, calibration) of the latest fit
        self.latest_model = None

    # ----------------------------------------------------------- control
    def start(self):
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="dmirl-refit", daemon=True)
            self._thread.start()

    def stop(self):
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=30)
            self._thread = None

    def poke(self):
        """Ask for a refit soon (after a score)."""
        self._wake.set()

    def set_calibration(self, mode: str):
        if mode not in CALIBRATIONS:
            raise ValueError(f"mode: expected one of {', '.join(CALIBRATIONS)}, got {mode!r}")
        self.calibration = mode
        self._wake.set()

    def refit_now(self) -> bool:
        """Fit once if anything changed since the last fit; True if it fitted."""
        snap = snapshot(self.storage)
        key = (snap.counter, self.calibration)
        if key == self._seen:
            return False
        t0 = time.perf_counter()
        try:
            out = compute_results(self.study, snap, self.calibration, self._fit_no + 1,
                                  self.time_budget)
            error = None
        except Exception as exc:  # shown on the page; the app keeps serving
            log.exception("refit failed")
            out, error = None, f"{type(exc).__name__}: {exc}"
        elapsed = time.perf_counter() - t0
        with self._lock:
            self._fit_no += 1
            if out is None:
                prev = self._latest or {"summary": {}, "png": None}
                self._latest = {**prev, "summary": {**prev["summary"], "error": error}}
            else:
                out["summary"].update(fit_no=self._fit_no, fitted_at=time.time(),
                                      seconds=round(elapsed, 3), error=None)
                self._latest = out
                self.latest_model = out.get("model")
            self._seen = key
        return True

    def _run(self):
        while not self._stop.is_set():
            t0 = time.monotonic()
            try:
                fitted = self.refit_now()
            except Exception:  # the storage may be busy or gone for a moment
                log.exception("refit loop")
                fitted = False
            if fitted:
                # under a stream of scores the fits coalesce: wait at least min_interval
                # and twice the fit's own time, so fits take at most a third of the CPU
                # that the judges' requests need
                spent = time.monotonic() - t0
                self._stop.wait(max(self.min_interval - spent, 2.0 * spent))
            self._wake.wait(self.poll)
            self._wake.clear()

    # ---------------------------------------------------------- readers
    def summary(self) -> dict:
        with self._lock:
            if self._latest is None:
                return {"fit_no": 0, "n_scores": 0, "calibration": self.calibration,
                        "note": "no fit yet"}
            return dict(self._latest["summary"])

    def png(self) -> bytes:
        with self._lock:
            png = None if self._latest is None else self._latest.get("png")
        if png is None:
            png = _plain_image_png(self.study)
        return png

    def judge_table(self) -> list:
        """Per judge: name, counts, can't-judge count, gold count, bias and scale."""
        with self._lock:
            agreement = None if self._latest is None else \
                self._latest["summary"].get("agreement")
        per_judge = {}
        if agreement:
            for row in agreement.get("judges", []) or []:
                per_judge[row.get("judge")] = row
        scores = self.storage.effective_scores()
        cant = self.storage.effective_cant_judge()
        out = []
        for j in self.storage.judges():
            mine = [r for r in scores if r.judge_id == j.id]
            row = per_judge.get(j.id, {})
            out.append({"judge": j.id, "name": j.name, "n_scores": len(mine),
                        "n_gold": sum(r.gold_score is not None for r in mine),
                        "n_cant_judge": sum(r.judge_id == j.id for r in cant),
                        "bias": row.get("bias"), "scale": row.get("scale"),
                        "spread": row.get("spread"), "n_shared": row.get("n_shared"),
                        "consent": j.consent_at is not None})
        return out


def _plain_image_png(study) -> bytes:
    """The study's image alone, shown before the first fit."""
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.open(io.BytesIO(study.image_png)).convert("RGB").save(buf, format="PNG",
                                                                 compress_level=1)
    return buf.getvalue()
