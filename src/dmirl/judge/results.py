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

import base64
import json
import logging
import os
import secrets
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from .fitted import model_from_text, model_to_text
from .snapshot import Snapshot, agreement_of, calibrated_values, snapshot

__all__ = ["Refitter", "Snapshot", "CALIBRATIONS", "snapshot", "compute_results"]

log = logging.getLogger("dmirl.judge")

#: The ``dmirl_state`` keys every process shares: the calibration mode, and the latest
#: fit's summary, picture, key ``(counter, calibration)``, estimator and number.
CALIBRATION_KEY, SUMMARY_KEY, PNG_KEY, FIT_KEY = ("calibration", "refit_summary",
                                                   "refit_png", "refit_key")
MODEL_KEY, FIT_NO_KEY = "refit_model", "refit_no"
#: The lease row: at most one process refits at a time.
LEASE_KEY = "refit_lease"

#: Calibrations offered on the results page (docs/judge.md).
CALIBRATIONS = {
    "raw": "raw scores",
    "zscore": "per-judge z-scores (mean 0, spread 1 per judge, mapped back to the scale)",
    "gold": "gold-calibrated (a linear map per judge fitted on its gold items)",
    "model": "rater model (each judge's offset, stretch and noise fitted with the items' "
             "scores, RaterDMIRL)",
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
                        method=study.config.get("method", "auto"), fit_number=fit_number,
                        time_budget=time_budget)
    summary = {**fit["summary"], "n_scores": int(snap.value.size),
               "n_trajectories_scored": int(np.unique(snap.trajectory).size),
               "calibration": calibration, "calibration_note": cal_note,
               "agreement": agreement, "fit_no": fit_number}
    return {"summary": summary, "png": fit["png"], "model": fit.get("model")}


class Refitter:
    """The background refit loop of a running app (thread-safe readers).

    Several worker processes may serve one study: everything they share is in the
    database (``dmirl_state``): the calibration mode, and the latest fit (its summary,
    its picture, the key ``(counter, calibration)`` it was made for and the fitted
    estimator, :mod:`dmirl.judge.fitted`), written in one transaction with its number.
    Exactly one process fits at a time, the one holding the refit lease
    (:data:`LEASE_KEY`, a conditional ``UPDATE``, not a file lock). Every process
    serves the latest fit: the readers (:meth:`summary`, :meth:`png`, :meth:`model`,
    the last for model-based assignment) first compare the stored fit number with
    their own (one small read) and load the stored fit when it is newer.
    """

    def __init__(self, storage, study, poll: float = 0.5, min_interval: float = 2.0):
        self.storage, self.study, self.poll = storage, study, float(poll)
        self.min_interval = float(min_interval)
        self.time_budget = 10.0  # seconds per fit (dmirl.judge.live skips late stages)
        self.owner = f"{os.getpid()}-{secrets.token_hex(4)}"
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._fit_no = 0
        self._latest: dict[str, Any] | None = None  # from compute_results plus fit metadata
        self._seen: tuple | None = None  # (counter, calibration) of the latest fit
        self.latest_model: Any = None
        #: Hooks of the live loop (:mod:`dmirl.judge.loop`): ``on_poll()`` in every
        #: process before each look for new scores, ``on_fit(snap, fit_no, model)``
        #: after a fit, still under the refit lease.
        self.on_poll: Callable[[], object] | None = None
        self.on_fit: Callable[[Snapshot, int, object], object] | None = None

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

    @property
    def calibration(self) -> str:
        """The calibration mode, shared by every process (``dmirl_state``)."""
        return self.storage.state(CALIBRATION_KEY, "raw")

    def set_calibration(self, mode: str):
        if mode not in CALIBRATIONS:
            raise ValueError(f"mode: expected one of {', '.join(CALIBRATIONS)}, got {mode!r}")
        self.storage.set_state(CALIBRATION_KEY, mode)
        self._wake.set()

    def load_shared(self) -> bool:
        """Take the stored fit if it is newer than this process's; True if it was."""
        number = self.storage.state(FIT_NO_KEY)
        if number is None:
            return False
        with self._lock:
            if int(number) <= self._fit_no:
                return False
        shared = self.storage.states([SUMMARY_KEY, PNG_KEY, FIT_KEY, MODEL_KEY])
        summary = json.loads(shared.get(SUMMARY_KEY) or "{}")
        try:
            model = model_from_text(shared.get(MODEL_KEY))
        except ValueError:
            log.exception("the stored fitted model cannot be read")
            model = None
        png, key = shared.get(PNG_KEY), json.loads(shared.get(FIT_KEY) or "null")
        with self._lock:
            if int(summary.get("fit_no", 0)) <= self._fit_no:
                return False  # this process loaded or made a newer one meanwhile
            self._fit_no = int(summary.get("fit_no", 0))
            self._latest = {"summary": summary,
                            "png": base64.b64decode(png) if png else None, "model": model}
            self._seen = None if key is None else tuple(key)
            self.latest_model = model
        return True

    def _fresh(self) -> None:
        try:
            self.load_shared()
        except Exception:  # the storage may be busy for a moment: serve what is here
            log.exception("loading the shared fit")

    def refit_now(self) -> bool:
        """Fit once if anything changed since the last fit and this process holds the
        refit lease; True if it fitted."""
        self.load_shared()
        # the key first (two small reads): the snapshot reads every score
        key = (self.storage.change_counter(), self.calibration)
        if key == self._seen:
            return False
        if not self.storage.take_lease(LEASE_KEY, self.owner, 3.0 * self.time_budget + 30.0):
            return False  # another process is fitting; its result is loaded next time
        try:
            self.load_shared()  # it may have finished just before the lease was taken
            if key == self._seen:
                return False
            snap = snapshot(self.storage)
            fitted = self._fit(snap, (snap.counter, key[1]))
            if fitted and self.on_fit is not None:
                try:  # a fresh lease for the loop's round (its walks are made in it)
                    self.storage.take_lease(LEASE_KEY, self.owner,
                                            3.0 * self.time_budget + 30.0)
                    self.on_fit(snap, self._fit_no, self.latest_model)
                except Exception:  # the loop's failure must not stop the refits
                    log.exception("live loop")
            return fitted
        finally:
            self.storage.release_lease(LEASE_KEY, self.owner)

    def _fit(self, snap, key) -> bool:
        t0 = time.perf_counter()
        try:
            out = compute_results(self.study, snap, key[1], self._fit_no + 1,
                                  self.time_budget)
            error = None
        except Exception as exc:  # shown on the page; the app keeps serving
            log.exception("refit failed")
            out, error = None, f"{type(exc).__name__}: {exc}"
        elapsed = time.perf_counter() - t0
        with self._lock:
            self._fit_no += 1
            if out is None:
                prev = self._latest or {"summary": {}, "png": None, "model": None}
                self._latest = {**prev, "summary": {**prev["summary"], "error": error,
                                                    "fit_no": self._fit_no}}
            else:
                out["summary"].update(fit_no=self._fit_no, fitted_at=time.time(),
                                      seconds=round(elapsed, 3), error=None)
                self._latest = out
                self.latest_model = out.get("model")
            self._seen = key
            latest, fit_no = self._latest, self._fit_no
        shared = {SUMMARY_KEY: json.dumps(latest["summary"]), FIT_KEY: json.dumps(list(key)),
                  FIT_NO_KEY: str(fit_no)}
        if latest.get("png") is not None:
            shared[PNG_KEY] = base64.b64encode(latest["png"]).decode("ascii")
        if out is not None:
            shared[MODEL_KEY] = model_to_text(latest.get("model")) or ""
        self.storage.set_states(shared)  # one transaction: readers see the whole fit
        return True

    def _run(self):
        while not self._stop.is_set():
            t0 = time.monotonic()
            try:
                if self.on_poll is not None:
                    self.on_poll()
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
    def model(self):
        """The latest fit's estimator (None before a fit that made one), loaded from the
        database when another process fitted it (for model-based assignment)."""
        self._fresh()
        with self._lock:
            return self.latest_model

    def summary(self) -> dict:
        self._fresh()
        with self._lock:
            if self._latest is None:
                return {"fit_no": 0, "n_scores": 0, "calibration": self.calibration,
                        "note": "no fit yet"}
            return dict(self._latest["summary"])

    def png(self) -> bytes:
        self._fresh()
        with self._lock:
            png = None if self._latest is None else self._latest.get("png")
        if png is None:
            png = _plain_image_png(self.study)
        return png

    def judge_table(self) -> list:
        """Per judge: name, counts, can't-judge count, gold count, bias and scale, and
        whether they consented (None when the study asks for no consent)."""
        with self._lock:
            agreement = None if self._latest is None else \
                self._latest["summary"].get("agreement")
        per_judge: dict[Any, dict] = {}
        if agreement:
            for row in agreement.get("judges", []) or []:
                per_judge[row.get("judge")] = row
        scores = self.storage.effective_scores()
        cant = self.storage.effective_cant_judge()
        asks_consent = bool(self.study.config.get("consent_text"))
        out = []
        for j in self.storage.judges():
            mine = [r for r in scores if r.judge_id == j.id]
            row = per_judge.get(j.id, {})
            out.append({"judge": j.id, "name": j.name, "n_scores": len(mine),
                        "n_gold": sum(r.gold_score is not None for r in mine),
                        "n_cant_judge": sum(r.judge_id == j.id for r in cant),
                        "bias": row.get("bias"), "scale": row.get("scale"),
                        "spread": row.get("spread"), "n_shared": row.get("n_shared"),
                        "consent": (j.consent_at is not None) if asks_consent else None})
        return out


def _plain_image_png(study) -> bytes:
    """The study's image alone, shown before the first fit."""
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.open(io.BytesIO(study.image_png)).convert("RGB").save(buf, format="PNG",
                                                                 compress_level=1)
    return buf.getvalue()
