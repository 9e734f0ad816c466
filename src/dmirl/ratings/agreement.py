"""Agreement between judges: Krippendorff's alpha, ICC, per-judge bias and scale.

How far raters agree (the judge app's results page shows these numbers).
Everything works on one layout: a ratings matrix ``X`` of shape
``(n_judges, n_items)`` with NaN where a judge did not score an item (items
are trajectories).

API
---
:func:`ratings_from_rows`
    Long-form rows ``(judge, item, value)`` -> :class:`Ratings` (the matrix and
    the judge and item labels of its rows and columns).
:func:`krippendorff_alpha`
    Krippendorff's alpha at the interval level over every item scored by at
    least two judges (all overlapping scores), any missing pattern.
:func:`largest_crossed_subset`
    The largest fully crossed block (judges x items, every cell scored).
:func:`icc`
    Shrout & Fleiss ICC(2,1), ICC(3,1) (and the k-judge averages ICC(2,k),
    ICC(3,k)) on that block, as an :class:`ICCResult`.
:func:`judge_bias`
    Per judge: counts, bias and spread of its scores against the consensus
    (mean of the *other* judges on the same item), and its scale (slope of
    its scores on the consensus), as :class:`JudgeBias` rows.
:func:`agreement_summary`
    All of the above in one plain dict, strict-JSON (NaN -> None), for a page.

Conventions
-----------
"Can't judge" records are not ratings: leave them out of the rows. A
statistic that is not defined on the data (fewer than two overlapping items,
no spread at all) is NaN, never an exception; :func:`agreement_summary` says
why in words.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ._rows import row_triplet, sorted_labels

__all__ = [
    "ICCResult",
    "JudgeBias",
    "Ratings",
    "agreement_summary",
    "icc",
    "judge_bias",
    "krippendorff_alpha",
    "largest_crossed_subset",
    "ratings_from_rows",
]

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


def _as_ratings(ratings, name="ratings") -> np.ndarray:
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


# ---------------------------------------------------------------------------
# Krippendorff's alpha


def krippendorff_alpha(ratings) -> float:
    """Krippendorff's alpha, interval level, over all overlapping scores.

    ``alpha = 1 - D_o / D_e`` with the squared-difference metric
    ``delta(a, b) = (a - b)^2`` (Krippendorff, *Content Analysis*, ch. 12;
    "Computing Krippendorff's alpha-reliability", 2011). Only items scored
    by at least two judges are pairable; with ``m_u`` scores in item u and
    ``n = sum_u m_u`` pairable scores,

    ``D_o = (1/n) sum_u sum_{a != b in u} (v_a - v_b)^2 / (m_u - 1)``,
    ``D_e = sum_{a != b over all pairable} (v_a - v_b)^2 / (n (n - 1))``,

    and ``sum_{a != b} (v_a - v_b)^2 = 2 (m sum v^2 - (sum v)^2)``, so it is
    computed from per-item sums without forming pairs or the coincidence
    matrix.

    Parameters
    ----------
    ratings : (n_judges, n_items) array or Ratings
        NaN for missing scores.

    Returns
    -------
    alpha : float
        1 is perfect agreement, 0 chance level, negative systematic
        disagreement. NaN when fewer than two items are pairable or when all
        pairable scores are equal (``D_e = 0``).
    """
    X = _as_ratings(ratings)
    have = np.isfinite(X)
    m = have.sum(axis=0)
    keep = m >= 2
    if keep.sum() < 1:
        return float("nan")
    V = np.where(have, X, 0.0)[:, keep]
    m = m[keep].astype(np.float64)
    s1 = V.sum(axis=0)
    s2 = (V * V).sum(axis=0)
    n = m.sum()
    within = 2.0 * (m * s2 - s1 * s1) / (m - 1.0)  # per item, already / (m_u - 1)
    D_o = within.sum() / n
    S1, S2 = s1.sum(), s2.sum()
    D_e = 2.0 * (n * S2 - S1 * S1) / (n * (n - 1.0))
    if D_e <= 1e-12 * max(1.0, S2 / n):
        return float("nan")
    return float(1.0 - D_o / D_e)


# ---------------------------------------------------------------------------
# the fully crossed block and the ICC


def largest_crossed_subset(ratings, min_judges: int = 2, min_items: int = 2,
                           max_candidates: int = 20000):
    """The largest fully crossed block: judges x items with every cell scored.

    Largest means the most scores (``n_judges * n_items``); ties go to more
    items (then to a fixed, reproducible order of the judge sets). The judge side of an optimal block
    can always be taken *closed* (the set of all judges who scored every one
    of its items), and every closed set is an intersection of some items'
    judge sets, so the candidates are those intersections (a closure under
    pairwise intersection, as in formal concept analysis); each is scored by
    how many items it covers. This is exact unless more than
    ``max_candidates`` closed sets exist, in which case the search stops
    adding candidates and ``exact`` is False (the best block among those
    found is returned).

    Parameters
    ----------
    ratings : (n_judges, n_items) array or Ratings
    min_judges, min_items : int
        Smallest block worth returning (the ICC needs 2 x 2).
    max_candidates : int

    Returns
    -------
    judges : (j,) int ndarray
        Row indices of the block (empty when no block of the minimum size).
    items : (i,) int ndarray
        Column indices.
    exact : bool
    """
    X = _as_ratings(ratings)
    have = np.isfinite(X)
    nj, ni = have.shape
    empty = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), True)
    if nj < min_judges or ni < min_items:
        return empty
    # judge sets of items as Python ints (bit j = judge j), any number of judges
    weights = [1 << j for j in range(nj)]
    masks = [sum(w for w, h in zip(weights, col) if h) for col in have.T.tolist()]
    base = {mk for mk in masks if mk.bit_count() >= min_judges}
    closed = set(base)
    frontier = set(base)
    exact = True
    while frontier and exact:
        new = set()
        for a in frontier:
            for b in base:
                c = a & b
                if c.bit_count() >= min_judges and c not in closed:
                    new.add(c)
                    if len(closed) + len(new) >= max_candidates:
                        exact = False
                        break
            if not exact:
                break
        closed |= new
        frontier = new
    if not closed:
        return empty
    cand = sorted(closed)
    C = np.array([[(c >> j) & 1 for j in range(nj)] for c in cand], dtype=np.int64)  # (c, nj)
    # item i covers candidate c when every judge of c scored it
    covered = (C @ (~have).astype(np.int64)) == 0  # (c, ni)
    n_items = covered.sum(axis=1)
    n_judges = C.sum(axis=1)
    ok = n_items >= min_items
    if not ok.any():
        return empty
    cells = np.where(ok, n_judges * n_items, -1)
    # most cells, then most items; lexsort's last key is primary
    order = np.lexsort((-n_items, -cells))
    best = order[0]
    return (np.flatnonzero(C[best]).astype(np.int64),
            np.flatnonzero(covered[best]).astype(np.int64), exact)


@dataclass(frozen=True)
class ICCResult:
    """Intraclass correlations of a fully crossed block (Shrout & Fleiss 1979).

    Attributes
    ----------
    icc2_1, icc3_1 : float
        Single-judge reliability, two-way random (ICC(2,1), absolute
        agreement) and two-way mixed (ICC(3,1), consistency) models.
    icc2_k, icc3_k : float
        Reliability of the mean of the block's k judges.
    n_judges, n_items : int
        Size of the block.
    judges, items : tuple of int
        Row and column indices of the block in the ratings matrix.
    msr, msc, mse : float
        Mean squares of items (targets), judges and residual.
    exact : bool
        Whether the block is certainly the largest (see
        :func:`largest_crossed_subset`).
    """

    icc2_1: float
    icc3_1: float
    icc2_k: float
    icc3_k: float
    n_judges: int
    n_items: int
    judges: tuple
    items: tuple
    msr: float
    msc: float
    mse: float
    exact: bool = True


def _icc_of_block(Y: np.ndarray):
    """Two-way ANOVA mean squares and the ICCs of a complete (n_items, k) table."""
    n, k = Y.shape
    grand = Y.mean()
    ss_rows = k * ((Y.mean(axis=1) - grand) ** 2).sum()
    ss_cols = n * ((Y.mean(axis=0) - grand) ** 2).sum()
    ss_tot = ((Y - grand) ** 2).sum()
    ss_err = ss_tot - ss_rows - ss_cols
    msr = ss_rows / (n - 1)
    msc = ss_cols / (k - 1)
    mse = max(ss_err, 0.0) / ((n - 1) * (k - 1))

    def ratio(num, den):
        return float(num / den) if den > 1e-15 * max(1.0, abs(num)) else float("nan")

    icc21 = ratio(msr - mse, msr + (k - 1) * mse + k * (msc - mse) / n)
    icc31 = ratio(msr - mse, msr + (k - 1) * mse)
    icc2k = ratio(msr - mse, msr + (msc - mse) / n)
    icc3k = ratio(msr - mse, msr)
    return icc21, icc31, icc2k, icc3k, float(msr), float(msc), float(mse)


def icc(ratings, block=None) -> ICCResult | None:
    """ICC(2,1) and ICC(3,1) (Shrout & Fleiss 1979) on the largest crossed block.

    With ``n`` items, ``k`` judges and the two-way ANOVA mean squares of items
    (MSR), judges (MSC) and residual (MSE):

    * ``ICC(2,1) = (MSR - MSE) / (MSR + (k-1) MSE + k (MSC - MSE) / n)``
    * ``ICC(3,1) = (MSR - MSE) / (MSR + (k-1) MSE)``
    * ``ICC(2,k) = (MSR - MSE) / (MSR + (MSC - MSE) / n)``
    * ``ICC(3,k) = (MSR - MSE) / MSR``

    Parameters
    ----------
    ratings : (n_judges, n_items) array or Ratings
    block : (judges, items) index arrays, optional
        Use this fully crossed block instead of searching for the largest.

    Returns
    -------
    ICCResult or None
        None when no crossed block of at least 2 judges x 2 items exists. A
        coefficient whose denominator vanishes (no variance at all) is NaN.
    """
    X = _as_ratings(ratings)
    if block is None:
        jj, ii, exact = largest_crossed_subset(X)
    else:
        jj = np.asarray(block[0], dtype=np.int64)
        ii = np.asarray(block[1], dtype=np.int64)
        exact = True
        if jj.size < 2 or ii.size < 2:
            raise ValueError("block: needs at least 2 judges and 2 items")
        if not np.isfinite(X[np.ix_(jj, ii)]).all():
            raise ValueError("block: is not fully crossed (some judge did not score "
                             "some item of it)")
    if jj.size < 2:
        return None
    Y = X[np.ix_(jj, ii)].T  # (n_items, k)
    icc21, icc31, icc2k, icc3k, msr, msc, mse = _icc_of_block(Y)
    return ICCResult(icc21, icc31, icc2k, icc3k, int(jj.size), int(ii.size),
                     tuple(int(j) for j in jj), tuple(int(i) for i in ii),
                     msr, msc, mse, bool(exact))


# ---------------------------------------------------------------------------
# per-judge bias and scale


@dataclass(frozen=True)
class JudgeBias:
    """One judge's scores against the consensus of the others.

    Attributes
    ----------
    judge : label
    n_scores : int
        Scores the judge gave.
    n_shared : int
        Of those, on items some other judge scored too.
    bias : float
        Mean of ``score - consensus`` over shared items (positive: scores
        high). NaN without shared items.
    spread : float
        Standard deviation (ddof=1) of ``score - consensus``; NaN below 2
        shared items.
    scale : float
        Least-squares slope of the judge's scores on the consensus (1: same
        scale; below 1: compresses it; negative: reverses it). NaN below 2
        shared items or without spread in the consensus.
    correlation : float
        Pearson correlation of scores and consensus (NaN when undefined).
    mean : float
        Mean of all the judge's scores (NaN without scores).
    """

    judge: object
    n_scores: int
    n_shared: int
    bias: float
    spread: float
    scale: float
    correlation: float
    mean: float


def judge_bias(ratings, judges=None) -> list[JudgeBias]:
    """Per-judge bias and scale against the consensus on shared items.

    The consensus for judge j on item i is the mean of the *other* judges'
    scores of item i (leaving j out, so that a judge is not compared with
    itself); only items with at least one other score count as shared.

    Parameters
    ----------
    ratings : (n_judges, n_items) array or Ratings
    judges : sequence, optional
        Labels of the rows (default: the Ratings' labels, else 0..n-1).

    Returns
    -------
    list of JudgeBias, one per row of ``ratings``.
    """
    X = _as_ratings(ratings)
    if judges is None:
        judges = ratings.judges if isinstance(ratings, Ratings) else tuple(range(X.shape[0]))
    if len(judges) != X.shape[0]:
        raise ValueError(f"judges: {len(judges)} labels for {X.shape[0]} rows")
    have = np.isfinite(X)
    V = np.where(have, X, 0.0)
    tot, cnt = V.sum(axis=0), have.sum(axis=0)
    others_n = cnt[None, :] - have  # (nj, ni)
    shared = have & (others_n > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        cons = np.where(shared, (tot[None, :] - V) / np.maximum(others_n, 1), np.nan)
    out = []
    for j in range(X.shape[0]):
        s = shared[j]
        x, c = X[j, s], cons[j, s]
        n_sh = int(s.sum())
        d = x - c
        bias = float(d.mean()) if n_sh else float("nan")
        spread = float(d.std(ddof=1)) if n_sh >= 2 else float("nan")
        scale = corr = float("nan")
        if n_sh >= 2:
            cc, xc = c - c.mean(), x - x.mean()
            vc, vx = float(cc @ cc), float(xc @ xc)
            if vc > 1e-12 * max(1.0, float(c @ c)):
                scale = float(cc @ xc) / vc
                if vx > 1e-12 * max(1.0, float(x @ x)):
                    corr = float(cc @ xc) / math.sqrt(vc * vx)
        n_sc = int(have[j].sum())
        mean = float(X[j, have[j]].mean()) if n_sc else float("nan")
        out.append(JudgeBias(judges[j], n_sc, n_sh, bias, spread, scale, corr, mean))
    return out


# ---------------------------------------------------------------------------
# one summary for a page


def _clean(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def agreement_summary(ratings, duplicates: str = "last") -> dict:
    """Everything the results page shows about agreement, as strict-JSON values.

    Parameters
    ----------
    ratings : Ratings, (n_judges, n_items) ndarray, or long-form rows
        Anything that is not a Ratings or an ndarray (a list, a generator) is
        read as rows ``(judge, item, value)`` by :func:`ratings_from_rows`.
    duplicates : {"error", "last", "mean"}
        For rows: a judge's repeated score of an item (default: the last one).

    Returns
    -------
    dict with keys
        ``n_judges``, ``n_items``, ``n_scores``, ``n_pairable_items`` (items
        with >= 2 scores), ``alpha`` (float or None), ``alpha_note`` (why it
        is None, else ""), ``icc`` (dict of :class:`ICCResult` fields with
        judge and item *labels*, or None), ``icc_note``, and ``judges`` (a list
        of :class:`JudgeBias` dicts). NaN becomes None.
    """
    if not isinstance(ratings, (Ratings, np.ndarray)):
        ratings = ratings_from_rows(ratings, duplicates=duplicates)
    X = _as_ratings(ratings)
    J = ratings.judges if isinstance(ratings, Ratings) else tuple(range(X.shape[0]))
    I = ratings.items if isinstance(ratings, Ratings) else tuple(range(X.shape[1]))
    have = np.isfinite(X)
    pairable = int((have.sum(axis=0) >= 2).sum())
    a = krippendorff_alpha(X)
    if pairable == 0:
        a_note = "no item has been scored by two judges yet"
    elif not math.isfinite(a):
        a_note = "all overlapping scores are equal: alpha is undefined"
    else:
        a_note = ""
    res = icc(X)
    if res is None:
        icc_d, icc_note = None, "no fully crossed block of 2 judges x 2 items yet"
    else:
        icc_d = {k: _clean(v) for k, v in res.__dict__.items()}
        icc_d["judges"] = [J[j] for j in res.judges]
        icc_d["items"] = [I[i] for i in res.items]
        icc_note = "" if math.isfinite(res.icc2_1) else "no variance in the block"
    rows = [{k: _clean(v) for k, v in b.__dict__.items()} for b in judge_bias(X, J)]
    return {
        "n_judges": int(X.shape[0]), "n_items": int(X.shape[1]),
        "n_scores": int(have.sum()), "n_pairable_items": pairable,
        "alpha": _clean(a), "alpha_note": a_note,
        "icc": icc_d, "icc_note": icc_note, "judges": rows,
    }
