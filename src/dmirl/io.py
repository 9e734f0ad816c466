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
import os
import tokenize
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import numpy as np
import scipy.sparse as sp

from ._typing import ArrayLike
from ._validation import as_features, describe_indices
from .trajectories import TrajectorySet

#: A file name: a str or an ``os.PathLike``.
PathLike = str | os.PathLike[str]

__all__ = [
    "FormatError",
    "check_input_file",
    "csv_rows",
    "describe_lines",
    "is_float",
    "read_features",
    "read_scores",
    "read_states",
    "read_trajectories",
    "read_text",
    "read_transitions",
    "write_csv_columns",
    "write_json",
]


class FormatError(ValueError):
    """A file does not follow the documented format (docs/formats.md)."""


def check_input_file(path: PathLike) -> Path:
    """``path`` as a Path, after checking it names an existing, non-empty regular file.

    Raises
    ------
    FileNotFoundError
        ``"{path}: no such file"``.
    FormatError
        When ``path`` is a directory or an empty file.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
    if path.is_dir():
        raise FormatError(f"{path}: is a directory, not a file")
    if path.stat().st_size == 0:
        raise FormatError(f"{path}: the file is empty")
    return path


def _decode_error(path: PathLike, exc: UnicodeDecodeError,
                  save_as: str = "UTF-8 text") -> FormatError:
    bad = exc.object[exc.start:exc.start + 1]
    byte = f"0x{bad[0]:02x}" if bad else "?"
    return FormatError(f"{path}: not a UTF-8 text file (byte {byte} at offset {exc.start}); "
                       f"save it as {save_as}")


def read_text(path: PathLike) -> str:
    """The text of a UTF-8 file (a byte-order mark is dropped), with one-line errors."""
    path = check_input_file(path)
    try:
        return path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise _decode_error(path, exc) from None


def csv_rows(path: PathLike, strip: bool = True) -> tuple[list[list[str]], np.ndarray]:
    """The non-blank rows of a UTF-8 CSV file, and the file line each one ends on.

    Parameters
    ----------
    path : path
        Checked by :func:`check_input_file`; a byte-order mark is accepted.
    strip : bool
        Strip every cell; without it, callers strip whole columns at once (the
        fast path for big files).

    Returns
    -------
    rows : list of list of str
    lines : (n,) int64 ndarray
        The 1-based file line on which each row ends (the header is line 1;
        blank lines and quoted line breaks count).

    Raises
    ------
    FormatError
        When the file is not UTF-8 text or not readable as CSV.
    """
    path = check_input_file(path)
    rows: list[list[str]] = []
    lines: list[int] = []
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            for row in reader:
                # blank: no fields, or only empty/whitespace ones (checked cheaply first)
                if row and (row[0] or any(row)) and (len(row) > 1 or row[0].strip()):
                    rows.append(row)
                    lines.append(reader.line_num)
    except UnicodeDecodeError as exc:
        raise _decode_error(path, exc, "CSV UTF-8") from None
    except csv.Error as exc:
        raise FormatError(f"{path}: not a readable CSV file ({exc})") from None
    if strip:
        rows = [[c.strip() for c in r] for r in rows]
    return rows, np.array(lines, dtype=np.int64)


def describe_lines(lines: ArrayLike) -> str:
    """``"line 3"`` or ``"lines 3, 7, 9 and 4 more"`` (file line numbers, 1-based)."""
    lines = np.asarray(lines).ravel()
    return ("line " if lines.size == 1 else "lines ") + describe_indices(lines)[3:]


def _read_csv_table(path: Path, required: tuple[str, ...]
                    ) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """``(columns, lines)``: column name -> (n,) str array of stripped cells, and each data
    row's file line."""
    rows, lines = csv_rows(path, strip=False)
    if not rows:
        raise FormatError(f"{path}: the file is empty")
    header, body, lines = [h.strip() for h in rows[0]], rows[1:], lines[1:]
    missing = [c for c in required if c not in header]
    if missing:
        raise FormatError(f"{path}: missing column(s) {', '.join(missing)}; expected "
                          f"a header with {', '.join(required)} (got {', '.join(header)})")
    widths = np.fromiter(map(len, body), dtype=np.int64, count=len(body))
    wrong = widths != len(header)
    if wrong.any():
        i = int(np.argmax(wrong))
        raise FormatError(f"{path}, line {lines[i]}: {widths[i]} fields, expected "
                          f"{len(header)}" + (f" (and {int(wrong.sum()) - 1} more lines)"
                                              if wrong.sum() > 1 else ""))
    if not body:
        raise FormatError(f"{path}: the file has a header but no rows")
    cols = {h: np.char.strip(np.array(col, dtype=str)) for h, col in zip(header, zip(*body))}
    return cols, lines


def _numeric_column(path: PathLike, name: str, values: np.ndarray, lines: np.ndarray,
                    integer: bool = False) -> np.ndarray:
    try:
        arr = np.asarray(values, dtype=str).astype(np.float64)
    except (ValueError, OverflowError):
        bad = [i for i, x in enumerate(values) if not is_float(x)]
        raise FormatError(f"{path}: column {name} has non-numeric values "
                          f"({describe_lines(lines[bad])}: {str(values[bad[0]])!r})") from None
    if not np.all(np.isfinite(arr)):
        raise FormatError(f"{path}: column {name} has NaN or infinite values "
                          f"({describe_lines(lines[~np.isfinite(arr)])})")
    if integer:
        if not np.all(arr == np.round(arr)):
            raise FormatError(f"{path}: column {name} must hold integers "
                              f"({describe_lines(lines[arr != np.round(arr)])})")
        return arr.astype(np.int64)
    return arr


def is_float(x: object) -> bool:
    """Whether numpy parses the string ``x`` as a float (the parser every numeric column uses)."""
    try:
        np.asarray([x], dtype=str).astype(np.float64)
        return True
    except ValueError:
        return False


_NPY_MAGIC = b"\x93NUMPY"
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")


def _load_npy(path: Path) -> np.ndarray:
    """``np.load`` of a .npy file without pickles, with errors that name the file."""
    path = check_input_file(path)
    with path.open("rb") as fh:
        head = fh.read(6)
    if head != _NPY_MAGIC:
        raise FormatError(f"{path}: not a .npy file (it does not start with numpy's .npy "
                          "header); save the array with numpy.save")
    try:
        arr: np.ndarray = np.load(path, allow_pickle=False)
        return arr
    except ValueError as exc:
        if "pickle" in str(exc):
            raise FormatError(f"{path}: holds an object array, which dmirl does not load "
                              "(unpickling can run code); save a numeric array") from None
        raise FormatError(f"{path}: a truncated or corrupt .npy file ({exc})") from None
    except (OSError, EOFError, SyntaxError, tokenize.TokenError) as exc:
        # numpy parses the header with ast.literal_eval: a damaged header is a syntax error
        raise FormatError(f"{path}: a truncated or corrupt .npy file ({exc})") from None


class _Npz:
    """An NPZ archive opened without pickles; member errors name the file."""

    def __init__(self, path: PathLike) -> None:
        self.path = check_input_file(path)
        with self.path.open("rb") as fh:
            head = fh.read(4)
        if head not in _ZIP_MAGIC:
            raise FormatError(f"{self.path}: not an .npz file (not a zip archive); save the "
                              "arrays with numpy.savez")
        try:
            self._z = np.load(self.path, allow_pickle=False)
        except Exception as exc:  # zipfile.BadZipFile, OSError, ValueError, EOFError
            raise FormatError(f"{self.path}: a corrupt .npz file ({exc})") from None
        self.files = list(self._z.files)

    def __contains__(self, name: str) -> bool:
        return name in self.files

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            member: np.ndarray = self._z[name]
            return member
        except ValueError as exc:
            if "pickle" in str(exc):
                raise FormatError(f"{self.path}: array {name!r} is an object array, which "
                                  "dmirl does not load (unpickling can run code); save "
                                  "numeric arrays") from None
            raise FormatError(f"{self.path}: array {name!r} is corrupt ({exc})") from None
        except Exception as exc:  # zlib.error, BadZipFile, EOFError, OSError
            raise FormatError(f"{self.path}: array {name!r} is corrupt ({exc})") from None

    def __enter__(self) -> _Npz:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> Literal[False]:
        self._z.close()
        return False


def read_trajectories(path: PathLike, n_states: int | None = None
                      ) -> tuple[TrajectorySet, list[str]]:
    """Read trajectories from CSV (``trajectory_id,t,state[,action]``) or NPZ.

    CSV rows may come in any order; within each trajectory the time steps
    must be exactly ``0 .. n-1``. NPZ files hold ``states`` as an ``(r, T)``
    int array, or flat ``states`` plus ``offsets`` (r + 1,), and optionally
    ``actions`` (same layout) and ``ids`` (r,). Errors name the file and, for
    CSV, the file's line numbers (the header is line 1).

    Returns
    -------
    trajectories : TrajectorySet
    ids : list of str
        Trajectory identifiers in the order of the set.
    """
    path = Path(path)
    if path.suffix.lower() == ".npz":
        return _read_trajectories_npz(path, n_states)
    cols, lines = _read_csv_table(path, ("trajectory_id", "t", "state"))
    ids_raw = np.array(cols["trajectory_id"])
    t = _numeric_column(path, "t", cols["t"], lines, integer=True)
    states = _numeric_column(path, "state", cols["state"], lines, integer=True)
    actions = (_numeric_column(path, "action", cols["action"], lines, integer=True)
               if "action" in cols else None)
    if actions is not None and actions.min() < 0:
        raise FormatError(f"{path}: column action has negative values "
                          f"({describe_lines(lines[actions < 0])})")
    uniq, first, inverse = np.unique(ids_raw, return_index=True, return_inverse=True)
    # keep trajectories in the order they first appear in the file
    appearance = np.argsort(first)
    order_ids = uniq[appearance]
    rank = np.empty(len(uniq), dtype=np.int64)
    rank[appearance] = np.arange(len(uniq))
    tid = rank[inverse.ravel()]
    n_hi = n_states if n_states is not None else np.inf
    off = (states < 0) | (states >= n_hi)
    if off.any():
        hi = f"[0, {n_states})" if n_states is not None else ">= 0"
        bad_ids = list(dict.fromkeys(ids_raw[off].tolist()))
        n_off = int(off.sum())
        raise FormatError(f"{path}: {n_off} state{'s are' if n_off > 1 else ' is'} out of "
                          f"range {hi} "
                          f"({describe_lines(lines[off])}; trajectory_id "
                          f"{', '.join(map(str, bad_ids[:5]))}"
                          + (" ..." if len(bad_ids) > 5 else "") + ")")
    order = np.lexsort((t, tid))
    tid, t, states = tid[order], t[order], states[order]
    if actions is not None:
        actions = actions[order]
    counts = np.bincount(tid, minlength=len(order_ids))
    expected_t = np.arange(t.size) - np.repeat(np.cumsum(counts) - counts, counts)
    bad = t != expected_t
    if bad.any():
        bad_ids = list(dict.fromkeys(order_ids[tid[bad]].tolist()))
        raise FormatError(f"{path}: time steps t must run 0, 1, ..., n-1 without gaps or "
                          f"repeats within each trajectory; they do not for trajectory_id "
                          f"{', '.join(map(str, bad_ids[:5]))}"
                          + (" ..." if len(bad_ids) > 5 else ""))
    offsets = np.concatenate([[0], np.cumsum(counts)])
    try:
        ts = TrajectorySet(states, offsets, actions, n_states)
    except (TypeError, ValueError) as exc:
        raise FormatError(f"{path}: {exc}") from None
    return ts, [str(x) for x in order_ids]


def _read_trajectories_npz(path: Path, n_states: int | None
                           ) -> tuple[TrajectorySet, list[str]]:
    with _Npz(path) as z:
        if "states" not in z:
            raise FormatError(f"{path}: an NPZ of trajectories needs an array 'states' "
                              f"(found {', '.join(z.files) or 'no arrays'})")
        states = z["states"]
        actions = z["actions"] if "actions" in z else None
        offsets = z["offsets"] if "offsets" in z else None
        stored_ids = z["ids"] if "ids" in z else None
    try:
        if states.ndim == 2:
            ts = TrajectorySet.from_array(states, actions=actions, n_states=n_states)
        elif states.ndim == 1 and offsets is not None:
            ts = TrajectorySet(states, offsets,
                               None if actions is None else actions.ravel(), n_states)
        elif states.ndim == 1:
            raise FormatError(f"{path}: 'states' is 1-D, so an 'offsets' array is needed")
        else:
            raise FormatError(f"{path}: 'states' must be 2-D (r, T) or 1-D with "
                              f"'offsets', got shape {states.shape}")
    except FormatError:
        raise
    except (TypeError, ValueError) as exc:
        raise FormatError(f"{path}: {exc}") from None
    ids = [str(x) for x in np.ravel(stored_ids)] if stored_ids is not None else \
        [str(i) for i in range(len(ts))]
    if len(ids) != len(ts):
        raise FormatError(f"{path}: 'ids' has {len(ids)} entries for {len(ts)} trajectories")
    return ts, ids


def read_scores(path: PathLike, trajectory_ids: Sequence[str]
                ) -> tuple[np.ndarray, np.ndarray, list[str]]:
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
    cols, lines = _read_csv_table(path, ("trajectory_id", "score"))
    scores = _numeric_column(path, "score", cols["score"], lines)
    lookup = {tid: i for i, tid in enumerate(trajectory_ids)}
    scored_ids = cols["trajectory_id"].tolist()
    rows = np.array([lookup.get(x, -1) for x in scored_ids], dtype=np.int64)
    if (rows < 0).any():
        unknown = list(dict.fromkeys(cols["trajectory_id"][rows < 0].tolist()))
        raise FormatError(f"{path}: {len(unknown)} scored trajectory_id(s) do not appear "
                          f"in the trajectories ({describe_lines(lines[rows < 0])}: "
                          f"{', '.join(unknown[:5])}" + (" ..." if len(unknown) > 5 else "")
                          + ")")
    scored = set(scored_ids)
    unscored = [t for t in trajectory_ids if t not in scored]
    return rows, scores, unscored


def read_features(path: PathLike) -> np.ndarray | sp.csr_matrix:
    """Read a feature matrix ``Phi (S, k)`` from .npy, .npz or .csv.

    * ``.npy``: a 2-D array.
    * ``.npz``: a scipy.sparse matrix saved by ``scipy.sparse.save_npz``, or
      an archive with an array ``features`` (or exactly one array).
    * ``.csv``: one row per state, numeric columns; an optional header row;
      if the first header is ``state`` that column gives each row's state
      (rows may then come in any order, every state exactly once).

    Files holding object arrays (pickles) are refused, never unpickled.
    """
    path = check_input_file(path)
    suffix = path.suffix.lower()
    if suffix == ".npy":
        Phi = _load_npy(path)
    elif suffix == ".npz":
        with _Npz(path) as z:
            files = z.files
            if "format" in files and "shape" in files:
                Phi = None
            elif "features" in files:
                Phi = z["features"]
            elif len(files) == 1:
                Phi = z[files[0]]
            else:
                raise FormatError(f"{path}: expected an array named 'features' "
                                  f"(found {', '.join(files) or 'no arrays'})")
        if Phi is None:
            try:
                Phi = sp.load_npz(path)
            except Exception as exc:  # a damaged sparse archive: ValueError, KeyError, ...
                raise FormatError(f"{path}: not a readable scipy.sparse .npz file "
                                  f"({exc})") from None
    elif suffix == ".csv":
        Phi = _read_features_csv(path)
    else:
        raise FormatError(f"{path}: unknown feature file type {suffix!r}; use .npy, .npz "
                          "or .csv")
    try:
        return as_features(Phi, str(path))
    except (TypeError, ValueError) as exc:
        raise FormatError(str(exc)) from None


def _read_features_csv(path: Path) -> np.ndarray:
    rows, lines = csv_rows(path)
    if not rows:
        raise FormatError(f"{path}: the file is empty")
    header = None
    if not all(is_float(c) for c in rows[0]):
        header, rows, lines = rows[0], rows[1:], lines[1:]
    if not rows:
        raise FormatError(f"{path}: the file has a header but no rows")
    widths = np.array([len(r) for r in rows])
    want = len(header) if header is not None else widths[0]
    if (widths != want).any():
        raise FormatError(f"{path}: rows must all have {want} fields "
                          f"({describe_lines(lines[widths != want])} differ)")
    try:
        data = np.asarray(rows, dtype=str).astype(np.float64)
    except ValueError:
        bad = [i for i, r in enumerate(rows) if not all(is_float(c) for c in r)]
        raise FormatError(f"{path}: non-numeric values below the header "
                          f"({describe_lines(lines[bad])})") from None
    if header is not None and header[0].lower() == "state":
        idx = data[:, 0]
        S = data.shape[0]
        if not np.array_equal(np.sort(idx), np.arange(S)):
            raise FormatError(f"{path}: the state column must list every state 0..{S - 1} "
                              "exactly once")
        data = data[np.argsort(idx), 1:]
    return data


def read_states(path: PathLike, n_states: int) -> np.ndarray:
    """Read a set of states (``dmirl learn --scale-states``) from .npy or .csv.

    * ``.npy``: a 1-D integer array of states, or a boolean mask of length ``S``.
    * ``.csv``: a column ``state`` (one state a row, header required).

    Returns
    -------
    states : (m,) int ndarray
        Sorted, without repeats, every one in ``[0, n_states)``.
    """
    path = check_input_file(path)
    suffix = path.suffix.lower()
    if suffix == ".npy":
        arr = _load_npy(path)
        if arr.ndim != 1:
            raise FormatError(f"{path}: expected a 1-D array of states, got shape {arr.shape}")
        if arr.dtype == bool:
            if arr.size != n_states:
                raise FormatError(f"{path}: a boolean mask must have one entry per state "
                                  f"({n_states}), got {arr.size}")
            states = np.flatnonzero(arr)
        elif np.issubdtype(arr.dtype, np.integer):
            states = arr.astype(np.int64)
        else:
            raise FormatError(f"{path}: expected integer states or a boolean mask, got "
                              f"dtype {arr.dtype}")
        lines = None
    elif suffix == ".csv":
        cols, lines = _read_csv_table(path, ("state",))
        states = _numeric_column(path, "state", cols["state"], lines, integer=True)
    else:
        raise FormatError(f"{path}: unknown state file type {suffix!r}; use .npy or .csv")
    bad = (states < 0) | (states >= n_states)
    if bad.any():
        where = describe_lines(lines[bad]) if lines is not None else \
            describe_indices(bad)
        raise FormatError(f"{path}: {int(bad.sum())} states outside [0, {n_states}) "
                          f"({where})")
    if states.size == 0:
        raise FormatError(f"{path}: no states")
    return np.unique(states)


def read_transitions(path: PathLike) -> np.ndarray | list[np.ndarray]:
    """Read the learner's dynamics from NPZ: ``next_state (A, S)`` or ``P (A, S, S)``.

    Returns the ``transitions`` argument of :class:`dmirl.TabularMDP`.
    """
    path = Path(path)
    with _Npz(path) as z:
        if "next_state" in z:
            return np.asarray(z["next_state"])
        if "P" in z:
            P = np.asarray(z["P"])
            if not np.issubdtype(P.dtype, np.number) or P.ndim != 3:
                raise FormatError(f"{path}: 'P' must be a numeric (A, S, S) array, got "
                                  f"{P.dtype} of shape {P.shape}")
            return list(P.astype(np.float64))
        raise FormatError(f"{path}: expected an array 'next_state' (A, S) or 'P' (A, S, S) "
                          f"(found {', '.join(z.files) or 'no arrays'})")


def write_csv_columns(path: PathLike, columns: Mapping[str, ArrayLike]) -> None:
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


def write_json(path: PathLike, obj: Any) -> None:
    Path(path).write_text(json.dumps(obj, indent=2, default=_json_default) + "\n")


def _json_default(o: object) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    raise TypeError(type(o).__name__)
