"""Reading and writing the files practitioners bring (formats: docs/formats.md).

Part of the ground floor, but kept apart from the algorithms: it turns files
into the core's arrays and back, with errors that name the file, the column
and the offending rows. It imports only core types; the algorithm modules
(mdp, trajectories, estimators, ...) never import it, while the terrain floor
and the doors (CLI, judge app) do.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from ._validation import as_features, describe_indices
from .trajectories import TrajectorySet

__all__ = [
    "read_features",
    "read_scores",
    "read_trajectories",
    "read_transitions",
    "write_csv_columns",
]


class FormatError(ValueError):
    """A file does not follow the documented format (docs/formats.md)."""


def _read_csv_table(path: Path, required: tuple[str, ...]) -> dict[str, list[str]]:
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
    with path.open(newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise FormatError(f"{path}: the file is empty") from None
        missing = [c for c in required if c not in header]
        if missing:
            raise FormatError(f"{path}: missing column(s) {', '.join(missing)}; expected "
                              f"a header with {', '.join(required)} (got {', '.join(header)})")
        cols: dict[str, list[str]] = {h: [] for h in header}
        for lineno, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != len(header):
                raise FormatError(f"{path}, line {lineno}: {len(row)} fields, expected "
                                  f"{len(header)}")
            for h, c in zip(header, row):
                cols[h].append(c.strip())
    if not cols[required[0]]:
        raise FormatError(f"{path}: the file has a header but no rows")
    return cols


def _numeric_column(path, name, values, integer=False):
    try:
        arr = np.array([float(x) for x in values])
    except ValueError:
        bad = [i for i, x in enumerate(values) if not _is_float(x)]
        raise FormatError(f"{path}: column {name} has non-numeric values "
                          f"(data rows {describe_indices(np.array(bad))[3:]}: "
                          f"{values[bad[0]]!r})") from None
    if not np.all(np.isfinite(arr)):
        raise FormatError(f"{path}: column {name} has NaN or infinite values (data rows "
                          f"{describe_indices(~np.isfinite(arr))[3:]})")
    if integer:
        if not np.all(arr == np.round(arr)):
            raise FormatError(f"{path}: column {name} must hold integers (data rows "
                              f"{describe_indices(arr != np.round(arr))[3:]})")
        return arr.astype(np.int64)
    return arr


def _is_float(x):
    try:
        float(x)
        return True
    except ValueError:
        return False


def read_trajectories(path, n_states: int | None = None):
    """Read trajectories from CSV (``trajectory_id,t,state[,action]``) or NPZ.

    CSV rows may come in any order; within each trajectory the time steps
    must be exactly ``0 .. n-1``. NPZ files hold ``states`` as an ``(r, T)``
    int array, or flat ``states`` plus ``offsets`` (r + 1,), and optionally
    ``actions`` (same layout) and ``ids`` (r,).

    Returns
    -------
    trajectories : TrajectorySet
    ids : list of str
        Trajectory identifiers in the order of the set.
    """
    path = Path(path)
    if path.suffix.lower() == ".npz":
        return _read_trajectories_npz(path, n_states)
    cols = _read_csv_table(path, ("trajectory_id", "t", "state"))
    ids_raw = np.array(cols["trajectory_id"])
    t = _numeric_column(path, "t", cols["t"], integer=True)
    states = _numeric_column(path, "state", cols["state"], integer=True)
    actions = (_numeric_column(path, "action", cols["action"], integer=True)
               if "action" in cols else None)
    uniq, first = np.unique(ids_raw, return_index=True)
    # keep trajectories in the order they first appear in the file
    order_ids = uniq[np.argsort(first)]
    rank = {u: i for i, u in enumerate(order_ids)}
    tid = np.array([rank[x] for x in ids_raw])
    order = np.lexsort((t, tid))
    tid, t, states = tid[order], t[order], states[order]
    if actions is not None:
        actions = actions[order]
    counts = np.bincount(tid, minlength=len(order_ids))
    expected_t = np.arange(t.size) - np.repeat(np.cumsum(counts) - counts, counts)
    bad = t != expected_t
    if bad.any():
        bad_ids = sorted({order_ids[i] for i in tid[bad]})
        raise FormatError(f"{path}: time steps t must run 0, 1, ..., n-1 without gaps or "
                          f"repeats within each trajectory; they do not for trajectory_id "
                          f"{', '.join(map(str, bad_ids[:5]))}"
                          + (" ..." if len(bad_ids) > 5 else ""))
    if states.min() < 0 or (n_states is not None and states.max() >= n_states):
        hi = f"[0, {n_states})" if n_states is not None else ">= 0"
        off = (states < 0) | (states >= (n_states if n_states is not None else np.inf))
        bad_ids = sorted({order_ids[i] for i in tid[off]})
        raise FormatError(f"{path}: {int(off.sum())} states are out of range {hi} (in "
                          f"trajectory_id {', '.join(map(str, bad_ids[:5]))})")
    offsets = np.concatenate([[0], np.cumsum(counts)])
    ts = TrajectorySet(states, offsets, actions, n_states)
    return ts, [str(x) for x in order_ids]


def _read_trajectories_npz(path: Path, n_states):
    with np.load(path, allow_pickle=False) as z:
        if "states" not in z:
            raise FormatError(f"{path}: an NPZ of trajectories needs an array 'states' "
                              f"(found {', '.join(z.files)})")
        states = z["states"]
        actions = z["actions"] if "actions" in z else None
        if states.ndim == 2:
            ts = TrajectorySet.from_array(states, actions=actions, n_states=n_states)
        elif "offsets" in z:
            ts = TrajectorySet(states, z["offsets"],
                               None if actions is None else actions.ravel(), n_states)
        else:
            raise FormatError(f"{path}: 'states' is 1-D, so an 'offsets' array is needed")
        ids = [str(x) for x in z["ids"]] if "ids" in z else [str(i) for i in range(len(ts))]
    if len(ids) != len(ts):
        raise FormatError(f"{path}: 'ids' has {len(ids)} entries for {len(ts)} trajectories")
    return ts, ids


def read_scores(path, trajectory_ids):
    """Read scores from CSV ``trajectory_id,score`` and align them with trajectories.

    A trajectory may be scored several times (one row each); every score
    becomes one regression row.

    Returns
    -------
    rows : (m,) int ndarray
        Index into the trajectory set of each score.
    scores : (m,) ndarray
    unscored : list of str
        Trajectory ids that have no score (the caller warns about them).
    """
    path = Path(path)
    cols = _read_csv_table(path, ("trajectory_id", "score"))
    scores = _numeric_column(path, "score", cols["score"])
    lookup = {tid: i for i, tid in enumerate(trajectory_ids)}
    unknown = sorted({x for x in cols["trajectory_id"] if x not in lookup})
    if unknown:
        raise FormatError(f"{path}: {len(unknown)} scored trajectory_id(s) do not appear "
                          f"in the trajectories: {', '.join(unknown[:5])}"
                          + (" ..." if len(unknown) > 5 else ""))
    rows = np.array([lookup[x] for x in cols["trajectory_id"]], dtype=np.int64)
    scored = set(cols["trajectory_id"])
    unscored = [t for t in trajectory_ids if t not in scored]
    return rows, scores, unscored


def read_features(path):
    """Read a feature matrix ``Phi (S, k)`` from .npy, .npz or .csv.

    * ``.npy``: a 2-D array.
    * ``.npz``: a scipy.sparse matrix saved by ``scipy.sparse.save_npz``, or
      an archive with an array ``features`` (or exactly one array).
    * ``.csv``: one row per state, numeric columns; an optional header row;
      if the first header is ``state`` that column gives each row's state
      (rows may then come in any order, every state exactly once).
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".npy":
        Phi = np.load(path, allow_pickle=False)
    elif suffix == ".npz":
        with np.load(path, allow_pickle=False) as z:
            files = z.files
            if "format" in files and "shape" in files:
                Phi = None
            elif "features" in files:
                Phi = z["features"]
            elif len(files) == 1:
                Phi = z[files[0]]
            else:
                raise FormatError(f"{path}: expected an array named 'features' "
                                  f"(found {', '.join(files)})")
        if Phi is None:
            Phi = sp.load_npz(path)
    elif suffix == ".csv":
        Phi = _read_features_csv(path)
    else:
        raise FormatError(f"{path}: unknown feature file type {suffix!r}; use .npy, .npz "
                          "or .csv")
    try:
        return as_features(Phi, f"{path.name}")
    except (TypeError, ValueError) as exc:
        raise FormatError(f"{path}: {exc}") from None


def _read_features_csv(path: Path) -> np.ndarray:
    with path.open(newline="") as fh:
        rows = [r for r in csv.reader(fh) if r and any(c.strip() for c in r)]
    if not rows:
        raise FormatError(f"{path}: the file is empty")
    header = None
    if not all(_is_float(c) for c in rows[0]):
        header, rows = [c.strip() for c in rows[0]], rows[1:]
    widths = {len(r) for r in rows}
    if len(widths) != 1:
        raise FormatError(f"{path}: rows have different numbers of fields {sorted(widths)}")
    try:
        data = np.array([[float(c) for c in r] for r in rows])
    except ValueError:
        raise FormatError(f"{path}: non-numeric values outside the header row") from None
    if header is not None and header[0].lower() == "state":
        idx = data[:, 0]
        S = data.shape[0]
        if not np.array_equal(np.sort(idx), np.arange(S)):
            raise FormatError(f"{path}: the state column must list every state 0..{S - 1} "
                              "exactly once")
        data = data[np.argsort(idx), 1:]
    return data


def read_transitions(path):
    """Read the learner's dynamics from NPZ: ``next_state (A, S)`` or ``P (A, S, S)``.

    Returns the ``transitions`` argument of :class:`dmirl.TabularMDP`.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
    with np.load(path, allow_pickle=False) as z:
        if "next_state" in z:
            return np.asarray(z["next_state"])
        if "P" in z:
            return list(np.asarray(z["P"], dtype=np.float64))
        raise FormatError(f"{path}: expected an array 'next_state' (A, S) or 'P' (A, S, S) "
                          f"(found {', '.join(z.files)})")


def write_csv_columns(path, columns: dict) -> None:
    """Write equal-length columns (name -> 1-D sequence) as a CSV with a header."""
    path = Path(path)
    names = list(columns)
    data = [np.asarray(columns[n]) for n in names]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for row in zip(*data):
            w.writerow([repr(float(x)) if isinstance(x, (float, np.floating)) else x
                        for x in row])


def write_json(path, obj) -> None:
    Path(path).write_text(json.dumps(obj, indent=2, default=_json_default) + "\n")


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    raise TypeError(type(o).__name__)
