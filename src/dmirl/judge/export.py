"""Exporting a study's scores: CSV files that ``dmirl learn`` reads unchanged.

``scores.csv`` has one row per effective (not undone) score, with the columns
``dmirl learn --scores`` needs first (``trajectory_id,score``, docs/formats.md)
and then ``judge, judge_name, submitted_at, client_submission_id,
gold_reference``. "Can't judge" records go to a separate file
(``scores.cant_judge.csv`` beside it) and never into the scores. The
trajectories (``trajectory_id,t,state``) and the features (``.npy``) can be
written too, so that ``dmirl learn --trajectories T --scores S --features F``
runs on the export alone. Every file is written to a temporary file in the same
directory and moved into place with :func:`os.replace`, so a reader never sees
half a file.
"""

from __future__ import annotations

import csv
import io
import os
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["write_scores_csv", "write_cant_judge_csv", "write_trajectories_csv",
           "export_study", "atomic_write", "SCORE_COLUMNS", "CANT_COLUMNS"]

SCORE_COLUMNS = ("trajectory_id", "score", "judge", "judge_name", "submitted_at",
                 "client_submission_id", "gold_reference")
CANT_COLUMNS = ("trajectory_id", "judge", "judge_name", "submitted_at", "client_submission_id")


def _iso(t: float) -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(t)) + f".{int((t % 1) * 1e6):06d}Z"


def write_scores_csv(fh, storage, values=None) -> int:
    """Write the effective scores to a text file object; returns the row count.

    ``values`` (one per effective score, in submission order) replaces the raw
    scores (a calibrated export).
    """
    names = {j.id: j.name for j in storage.judges()}
    rows = storage.effective_scores()
    w = csv.writer(fh)
    w.writerow(SCORE_COLUMNS)
    for i, r in enumerate(rows):
        v = r.value if values is None else values[i]
        w.writerow([r.ext_id, repr(float(v)), r.judge_id, names.get(r.judge_id, ""),
                    _iso(r.submitted_at), r.client_submission_id,
                    "" if r.gold_score is None else repr(float(r.gold_score))])
    return len(rows)


def write_cant_judge_csv(fh, storage) -> int:
    """Write the effective "can't judge" records; returns the row count."""
    names = {j.id: j.name for j in storage.judges()}
    rows = storage.effective_cant_judge()
    w = csv.writer(fh)
    w.writerow(CANT_COLUMNS)
    for r in rows:
        w.writerow([r.ext_id, r.judge_id, names.get(r.judge_id, ""), _iso(r.submitted_at),
                    r.client_submission_id])
    return len(rows)


def write_trajectories_csv(fh, ext_ids, sequences) -> int:
    """``trajectory_id,t,state`` rows (docs/formats.md)."""
    w = csv.writer(fh)
    w.writerow(("trajectory_id", "t", "state"))
    for e, seq in zip(ext_ids, sequences):
        for t, s in enumerate(seq):
            w.writerow((e, t, int(s)))
    return len(ext_ids)


def atomic_write(path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and :func:`os.replace`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _csv_bytes(writer, *args) -> tuple[bytes, int]:
    buf = io.StringIO(newline="")
    n = writer(buf, *args)
    return buf.getvalue().encode("utf-8"), n


def cant_judge_path(out) -> Path:
    out = Path(out)
    return out.with_name(out.stem + ".cant_judge" + (out.suffix or ".csv"))


def export_study(storage, out, *, values=None, trajectories=None, features=None) -> dict:
    """Write ``out`` (scores), its ``.cant_judge.csv`` sibling, and optionally the
    trajectories CSV and the features ``.npy``; each atomically.

    Returns
    -------
    info : dict with the paths written and the row counts.
    """
    data, n_scores = _csv_bytes(write_scores_csv, storage, values)
    atomic_write(out, data)
    cant, n_cant = _csv_bytes(write_cant_judge_csv, storage)
    cpath = cant_judge_path(out)
    atomic_write(cpath, cant)
    info = {"scores": str(out), "n_scores": n_scores, "cant_judge": str(cpath),
            "n_cant_judge": n_cant}
    if trajectories is not None:
        ext_ids, seqs, _ = storage.trajectories()
        tdata, _ = _csv_bytes(write_trajectories_csv, ext_ids, seqs)
        atomic_write(trajectories, tdata)
        info["trajectories"] = str(trajectories)
    if features is not None:
        raw = storage.blob("features.npy")
        np.load(io.BytesIO(raw), allow_pickle=False)  # a sound array, or fail before writing
        atomic_write(features, raw)
        info["features"] = str(features)
    return info
