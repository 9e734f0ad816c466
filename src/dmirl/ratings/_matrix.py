"""The ratings matrix every agreement statistic reads, and the warning they share.

A ratings matrix ``X`` has shape ``(n_judges, n_items)`` with NaN where a judge
did not score an item (items are trajectories); :class:`Ratings` carries it
with the judge and item labels of its rows and columns.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ._rows import row_triplet, sorted_labels

__all__ = ["MIN_ITEMS", "FewItemsWarning", "Ratings", "as_ratings", "ratings_from_rows"]

#: An agreement estimate on fewer items with 2+ scores than this warns.
MIN_ITEMS = 10


class FewItemsWarning(UserWarning):
    """An agreement estimate rests on fewer than :data:`MIN_ITEMS` items scored
    by two or more judges: its value (and even its interval) says little."""


_DUPLICATES = ("error", "last", "mean")


# ---------------------------------------------------------------------------
# data


@dataclass(frozen=True, eq=False)
class Ratings:
    """A ratings matrix with its labels.

    Attributes
    ----------
    values : (n_judges, n_items) float64 ndarray, read-only
        ``values[j, i]`` is judge ``judges[j]``'s score of item ``items[i]``,
        NaN where there is none.
    judges : tuple
        Judge labels, sorted.
    items : tuple
        Item (trajectory) labels, sorted.
    """

    values: np.ndarray
    judges: tuple
    items: tuple

    @property
    def n_scores(self) -> int:
        return int(np.isfinite(self.values).sum())


def ratings_from_rows(rows: Iterable, duplicates: str = "error") -> Ratings:
    """Build the ratings matrix from long-form rows.

    Parameters
    ----------
    rows : iterable of (judge, item, value) or mappings
        One row per score; a mapping row has keys ``judge``, ``item`` (or
        ``trajectory``) and ``value``. Labels are any hashable values.
    duplicates : {"error", "last", "mean"}
        What to do when a judge scored an item twice: raise (default: no
        silent data loss), keep the last row, or average.

    Returns
    -------
    Ratings
    """
    if duplicates not in _DUPLICATES:
        raise ValueError(f"duplicates: must be one of {_DUPLICATES}, got {duplicates!r}")
    judges, items, values = [], [], []
    for i, row in enumerate(rows):
        judge, item, value = row_triplet(row, i)
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ValueError(f"rows[{i}]: value must be a real number, got {value!r} "
                             "(leave \"can't judge\" records out of the ratings)")
        if not math.isfinite(float(value)):
            raise ValueError(f"rows[{i}]: value is not finite ({value!r})")
        judges.append(judge)
        items.append(item)
        values.append(float(value))
    J, I = sorted_labels(judges), sorted_labels(items)
    jpos = {j: n for n, j in enumerate(J)}
    ipos = {it: n for n, it in enumerate(I)}
    rj = np.array([jpos[j] for j in judges], dtype=np.int64)
    ri = np.array([ipos[it] for it in items], dtype=np.int64)
    v = np.array(values, dtype=np.float64)
    X = np.full((len(J), len(I)), np.nan)
    if v.size:
        flat = rj * len(I) + ri
        counts = np.bincount(flat, minlength=X.size)
        if duplicates == "error" and np.any(counts > 1):
            c = int(np.argmax(counts > 1))
            raise ValueError(f"rows: judge {J[c // len(I)]!r} scored item {I[c % len(I)]!r} "
                             f"{counts[c]} times ({int((counts > 1).sum())} such pairs); "
                             "pass duplicates='last' or 'mean'")
        if duplicates == "mean":
            sums = np.bincount(flat, weights=v, minlength=X.size)
            have = counts > 0
            X.ravel()[have] = sums[have] / counts[have]
        else:  # fancy assignment keeps the last of repeated indices
            X.ravel()[flat] = v
    X.setflags(write=False)
    return Ratings(X, J, I)


def as_ratings(ratings, name="ratings") -> np.ndarray:
    if isinstance(ratings, Ratings):
        return np.asarray(ratings.values, dtype=np.float64)
    try:
        X = np.asarray(ratings, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected an (n_judges, n_items) numeric array with NaN "
                        "for missing scores, or a Ratings") from None
    if X.ndim != 2:
        raise ValueError(f"{name}: expected an (n_judges, n_items) array, got shape "
                         f"{X.shape}")
    if np.isinf(X).any():
        raise ValueError(f"{name}: contains infinite values (use NaN for missing)")
    return X
