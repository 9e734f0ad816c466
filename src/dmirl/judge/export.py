"""Exporting a study's scores: CSV files that ``dmirl learn`` reads unchanged.

``scores.csv`` has one row per effective (not undone) score, with the columns
``dmirl learn --scores`` needs first (``trajectory_id,score``, docs/formats.md)
and then ``judge, judge_name, submitted_at, client_submission_id,
gold_reference``, then the judge's protocol columns (``flagged`` (1 when the
judge missed too many gold items), ``PROLIFIC_PID, STUDY_ID, SESSION_ID,
qualification, exit_answer``; :mod:`dmirl.judge.participants`), then the item's
``origin`` (random, learned, proposed or imported) and the ``fit_id`` of the fit that
made it (empty for random and imported items). "Can't judge"
records go to a separate file
(``scores.cant_judge.csv`` beside it) and never into the scores. The
trajectories (``trajectory_id,t,state``) and the features (``.npy``) can be
written too, so that ``dmirl learn --trajectories T --scores S --features F``
runs on the export alone, and ``psi`` (``.npy``, one row per score, in the scores'
order: ``psi(tau)`` of the scored item) so that ``DMIRL().fit(psi, scores)`` does.

The files are written all or nothing, like every output of the doors
(:class:`dmirl._outdir.OutputFile`): the paths are checked before any work
(:func:`export_targets`), every file's bytes are computed first, then each is
written (and synced) to a temporary file beside it; only when all of them are
complete are they moved into place with :func:`os.replace`, so a failure
(a broken study, a full disk) changes none of them and a reader never sees half
a file. (Only a failing rename, after the first file was already renamed, could
leave a newer file beside an older one.)
"""

from __future__ import annotations

import csv
import io
import os
import time
from pathlib import Path

import numpy as np

from .._outdir import OutputError, OutputFile
from .episode_store import EpisodeRecords, npy_bytes
from .participants import PARTICIPANT_COLUMNS, participant_rows

__all__ = ["safe_cell", "write_scores_csv", "write_cant_judge_csv", "write_trajectories_csv",
           "export_study", "export_targets", "SCORE_COLUMNS", "CANT_COLUMNS"]

SCORE_COLUMNS = ("trajectory_id", "score", "judge", "judge_name", "submitted_at",
                 "client_submission_id", "gold_reference", *PARTICIPANT_COLUMNS,
                 "origin", "fit_id")
CANT_COLUMNS = ("trajectory_id", "judge", "judge_name", "submitted_at", "client_submission_id")
# Every text cell goes through safe_cell (the same way in every file, so the
# trajectory ids of scores.csv and the trajectories CSV still match).


_FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def safe_cell(text) -> str:
    """A text cell a spreadsheet will not run: one that starts with ``=``, ``+``,
    ``-``, ``@``, a tab or a carriage return gets a leading ``'``, unless it is a plain
    number (``-3.5`` stays a number ``dmirl learn`` reads)."""
    s = str(text)
    if s.startswith(_FORMULA_START):
        try:
            float(s)
        except ValueError:
            return "'" + s
    return s


def _iso(t: float) -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(t)) + f".{int((t % 1) * 1e6):06d}Z"


def write_scores_csv(fh, storage, values=None) -> int:
    """Write the effective scores to a text file object; returns the row count.

    ``values`` (one per effective score, in submission order) replaces the raw
    scores (a calibrated export).
    """
    names = {j.id: j.name for j in storage.judges()}
    who = {p["judge"]: [int(p["flagged"]) if k == "flagged" else p[k]
                        for k in PARTICIPANT_COLUMNS] for p in participant_rows(storage)}
    rows = storage.effective_scores()
    origins = EpisodeRecords(storage).origins()
    w = csv.writer(fh)
    w.writerow(SCORE_COLUMNS)
    for i, r in enumerate(rows):
        v = r.value if values is None else values[i]
        w.writerow([safe_cell(r.ext_id), repr(float(v)), r.judge_id,
                    safe_cell(names.get(r.judge_id, "")), _iso(r.submitted_at),
                    safe_cell(r.client_submission_id),
                    "" if r.gold_score is None else repr(float(r.gold_score)),
                    *(safe_cell(c) if isinstance(c, str) else c
                      for c in who.get(r.judge_id, [""] * len(PARTICIPANT_COLUMNS))),
                    *_origin(origins.get(r.trajectory_id))])
    return len(rows)


def _origin(pair) -> list:
    origin, fit_id = pair or ("random", None)
    return [origin, "" if fit_id is None else int(fit_id)]


def write_cant_judge_csv(fh, storage) -> int:
    """Write the effective "can't judge" records; returns the row count."""
    names = {j.id: j.name for j in storage.judges()}
    rows = storage.effective_cant_judge()
    w = csv.writer(fh)
    w.writerow(CANT_COLUMNS)
    for r in rows:
        w.writerow([safe_cell(r.ext_id), r.judge_id, safe_cell(names.get(r.judge_id, "")),
                    _iso(r.submitted_at), safe_cell(r.client_submission_id)])
    return len(rows)


def write_trajectories_csv(fh, ext_ids, sequences) -> int:
    """``trajectory_id,t,state`` rows (docs/formats.md)."""
    w = csv.writer(fh)
    w.writerow(("trajectory_id", "t", "state"))
    for e, seq in zip(ext_ids, sequences):
        for t, s in enumerate(seq):
            w.writerow((safe_cell(e), t, int(s)))
    return len(ext_ids)


def _csv_bytes(writer, *args) -> tuple[bytes, int]:
    buf = io.StringIO(newline="")
    n = writer(buf, *args)
    return buf.getvalue().encode("utf-8"), n


def cant_judge_path(out) -> Path:
    out = Path(out)
    return out.with_name(out.stem + ".cant_judge" + (out.suffix or ".csv"))


def export_targets(out, *, trajectories=None, features=None, psi=None) -> dict:
    """The files an export writes, checked before any work.

    Parameters
    ----------
    out : path
        The scores CSV (``--out``); the "can't judge" records go to its
        :func:`cant_judge_path` sibling.
    trajectories, features : path, optional
        The trajectories CSV (``--trajectories``) and the features ``.npy``
        (``--features``), when wanted.

    Returns
    -------
    targets : dict
        ``"scores"``, ``"cant_judge"`` (and ``"trajectories"``, ``"features"``
        when given) -> :class:`dmirl._outdir.OutputFile`.

    Raises
    ------
    dmirl._outdir.OutputError
        One line naming the option and the path: a directory, a path under a
        file, no permission, or two outputs that are the same file.
    """
    paths = {"scores": (out, "--out"), "cant_judge": (cant_judge_path(out), "--out")}
    if trajectories is not None:
        paths["trajectories"] = (trajectories, "--trajectories")
    if features is not None:
        paths["features"] = (features, "--features")
    if psi is not None:
        paths["psi"] = (psi, "--psi")
    targets: dict[str, OutputFile] = {}
    seen: dict[str, tuple[str, str]] = {}
    for key, (path, option) in paths.items():
        targets[key] = OutputFile(path, option=option)
        real = os.path.realpath(path)
        if real in seen:
            other_option, other = seen[real]
            raise OutputError(f"{option} {path}: is the same file as {other_option} {other}; "
                              "give each output its own file")
        seen[real] = (option, path)
    return targets


def _write_all(items: list) -> None:
    """Write every ``(OutputFile, bytes)`` of ``items``, all files or none.

    Each file's temporary copy is written (and synced) inside the previous one's
    ``writing()``, so every copy is complete before the first is moved in place,
    and a failure is reported by the file it happened in.
    """
    if not items:
        return
    (target, data), rest = items[0], items[1:]
    with target.writing() as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        _write_all(rest)


def export_study(storage, out, *, values=None, trajectories=None, features=None,
                 psi=None) -> dict:
    """Write ``out`` (scores), its ``.cant_judge.csv`` sibling, and optionally the
    trajectories CSV and the features ``.npy``; all of them or none
    (see the module docstring).

    Parameters
    ----------
    storage : dmirl.judge.storage.Storage
        The study.
    out : path
        The scores CSV.
    values : (n_scores,) array, optional
        Replaces the raw scores, one per effective score in submission order
        (a calibrated export).
    trajectories, features : path, optional
        Also write the trajectories CSV and the features ``.npy`` there.
    psi : path, optional
        Also write ``psi`` (n_scores, k) ``.npy`` there: row i is ``psi(tau)`` of the
        item of score i (docs/design.md, "Conventions").

    Returns
    -------
    info : dict with the paths written and the row counts.

    Raises
    ------
    dmirl._outdir.OutputError
        A path cannot be written (checked before anything is read), or writing
        failed; no file was changed.
    """
    targets = export_targets(out, trajectories=trajectories, features=features, psi=psi)
    contents = {}
    contents["scores"], n_scores = _csv_bytes(write_scores_csv, storage, values)
    contents["cant_judge"], n_cant = _csv_bytes(write_cant_judge_csv, storage)
    info = {"scores": str(out), "n_scores": n_scores,
            "cant_judge": str(targets["cant_judge"].path), "n_cant_judge": n_cant}
    if trajectories is not None:
        ext_ids, seqs, _ = storage.trajectories()
        contents["trajectories"], _ = _csv_bytes(write_trajectories_csv, ext_ids, seqs)
        info["trajectories"] = str(trajectories)
    if features is not None:
        raw = storage.blob("features.npy")
        try:  # a sound array, or fail before writing anything
            np.load(io.BytesIO(raw or b""), allow_pickle=False)
        except (OSError, ValueError, EOFError) as exc:
            raise ValueError(f"--features {features}: the study's features are not a "
                             f"readable .npy array ({exc}); nothing was written") from None
        contents["features"] = raw
        info["features"] = str(features)
    if psi is not None:
        from .study import Study

        tids = [r.trajectory_id for r in storage.effective_scores()]
        P = Study(storage).psi
        contents["psi"] = npy_bytes(P[tids] if tids else np.zeros((0, P.shape[1])))
        info["psi"] = str(psi)
    _write_all([(targets[key], data) for key, data in contents.items()])
    return info
