"""Agreement between judges: Krippendorff's alpha, ICC, per-judge bias and scale.

How far raters agree (the judge app's results page, ``dmirl judge status`` and
``dmirl judge export`` show these numbers). Everything works on one layout: a
ratings matrix ``X`` of shape ``(n_judges, n_items)`` with NaN where a judge did
not score an item (items are trajectories).

API
---
:func:`ratings_from_rows`
    Long-form rows ``(judge, item, value)`` -> :class:`Ratings` (the matrix and
    the judge and item labels of its rows and columns).
:func:`krippendorff_alpha`, :func:`alpha_interval`
    Krippendorff's alpha (interval or ordinal level) over every item scored by
    at least two judges, any missing pattern; with a bootstrap interval over
    items (:mod:`dmirl.ratings.alpha`).
:func:`icc_reml`
    ICC(A,1) and ICC(C,1) (and their k-judge averages) from *every* score, by
    REML on the crossed random-effects model, with profile-likelihood
    intervals, as a :class:`MixedICC` (:mod:`dmirl.ratings.crossed`). The ICC
    to read on an incomplete design.
:func:`largest_crossed_subset`
    The largest fully crossed block (judges x items, every cell scored).
:func:`icc`
    Shrout & Fleiss ICC(2,1), ICC(3,1) (and the k-judge averages ICC(2,k),
    ICC(3,k)) on that block, as an :class:`ICCResult` (kept for complete
    designs; on a sparse one the block is small and these are noise).
:func:`judge_bias`
    Per judge: counts, bias and spread of its scores against the consensus
    (mean of the *other* judges on the same item), and its scale (slope of
    its scores on the consensus), as :class:`JudgeBias` rows.
:func:`agreement_summary`
    All of the above in one plain dict, strict-JSON (NaN -> None), for a page;
    :func:`agreement_lines` is its text for a terminal, :func:`format_stat` one
    number of it.

Conventions
-----------
"Can't judge" records are not ratings: leave them out of the rows. A
statistic that is not defined on the data (fewer than two overlapping items,
no spread at all) is NaN, never an exception; :func:`agreement_summary` says
why in words. An estimate resting on fewer than :data:`MIN_ITEMS` (10) items
with 2+ scores warns (:class:`FewItemsWarning`); the summary lists those
warnings instead of raising them.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from ._matrix import MIN_ITEMS, FewItemsWarning, Ratings, as_ratings, ratings_from_rows
from .alpha import AlphaInterval, alpha_interval, krippendorff_alpha
from .crossed import MixedICC, icc_reml

__all__ = [
    "MIN_ITEMS",
    "AlphaInterval",
    "FewItemsWarning",
    "ICCResult",
    "JudgeBias",
    "MixedICC",
    "Ratings",
    "agreement_lines",
    "agreement_summary",
    "alpha_interval",
    "format_stat",
    "icc",
    "icc_reml",
    "judge_bias",
    "krippendorff_alpha",
    "largest_crossed_subset",
    "ratings_from_rows",
]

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
    X = as_ratings(ratings)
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

    Warns
    -----
    FewItemsWarning
        When the block has fewer than 10 items.
    """
    X = as_ratings(ratings)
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
    if ii.size < MIN_ITEMS:
        warnings.warn(f"ICC of the crossed block: rests on {ii.size} items (fewer than "
                      f"{MIN_ITEMS}); treat it as a rough guess (icc_reml uses every score)",
                      FewItemsWarning, stacklevel=2)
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
    X = as_ratings(ratings)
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
    if isinstance(x, tuple):
        return [_clean(v) for v in x]
    return x


#: Most distinct pairable values for which the summary also gives ordinal alpha.
MAX_ORDINAL_VALUES = 50


def agreement_summary(ratings, duplicates: str = "last", *, confidence: float = 0.95,
                      n_boot: int = 1000, rng=0, ordinal: bool | None = None) -> dict:
    """Everything the results page shows about agreement, as strict-JSON values.

    Parameters
    ----------
    ratings : Ratings, (n_judges, n_items) ndarray, or long-form rows
        Anything that is not a Ratings or an ndarray (a list, a generator) is
        read as rows ``(judge, item, value)`` by :func:`ratings_from_rows`.
    duplicates : {"error", "last", "mean"}
        For rows: a judge's repeated score of an item (default: the last one).
    confidence : float in (0, 1)
        Level of every interval.
    n_boot : int
        Bootstrap resamples for alpha's intervals.
    rng : numpy.random.Generator, int or None
        Seed of the bootstrap (default 0: the same scores give the same page).
    ordinal : bool, optional
        Also give ordinal alpha; by default when the pairable scores take at
        most :data:`MAX_ORDINAL_VALUES` distinct values (a discrete scale).

    Returns
    -------
    dict with keys
        ``n_judges``, ``n_items``, ``n_scores``, ``n_pairable_items`` (items
        with >= 2 scores), ``confidence``;
        ``alpha`` (interval level, float or None), ``alpha_ci`` ([lo, hi] or
        None), ``alpha_ordinal``, ``alpha_ordinal_ci`` (None when not
        discrete), ``alpha_n_boot``, ``alpha_note`` (why alpha is None, else "");
        ``icc_reml`` (dict of :class:`MixedICC` fields, intervals as lists),
        ``icc_reml_note``;
        ``icc`` (dict of :class:`ICCResult` fields of the largest crossed block
        with judge and item *labels*, or None), ``icc_note``;
        ``warnings`` (the :class:`FewItemsWarning` messages, as text) and
        ``judges`` (a list of :class:`JudgeBias` dicts). NaN becomes None.
    """
    if not isinstance(ratings, (Ratings, np.ndarray)):
        ratings = ratings_from_rows(ratings, duplicates=duplicates)
    X = as_ratings(ratings)
    J = ratings.judges if isinstance(ratings, Ratings) else tuple(range(X.shape[0]))
    I = ratings.items if isinstance(ratings, Ratings) else tuple(range(X.shape[1]))
    have = np.isfinite(X)
    pair = have.sum(axis=0) >= 2
    pairable = int(pair.sum())
    if ordinal is None:
        ordinal = np.unique(X[:, pair][have[:, pair]]).size <= MAX_ORDINAL_VALUES
    rng = np.random.default_rng(rng)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", FewItemsWarning)
        ai = alpha_interval(X, "interval", confidence, n_boot, rng)
        ao = alpha_interval(X, "ordinal", confidence, n_boot, rng) if ordinal else None
        mixed = icc_reml(X, confidence)
        res = icc(X)
    notes = []
    for w in caught:
        if issubclass(w.category, FewItemsWarning):
            if str(w.message) not in notes:
                notes.append(str(w.message))
        else:  # anything else goes on as it came
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if pairable == 0:
        a_note = "no item has been scored by two judges yet"
    elif not math.isfinite(ai.alpha):
        a_note = "all overlapping scores are equal: alpha is undefined"
    else:
        a_note = ""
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
        "confidence": float(confidence),
        "alpha": _clean(ai.alpha), "alpha_ci": _ci(ai.ci), "alpha_note": a_note,
        "alpha_ordinal": None if ao is None else _clean(ao.alpha),
        "alpha_ordinal_ci": None if ao is None else _ci(ao.ci),
        "alpha_n_boot": int(n_boot),
        "icc_reml": {k: _clean(v) for k, v in mixed.__dict__.items()},
        "icc_reml_note": mixed.note,
        "icc": icc_d, "icc_note": icc_note, "warnings": notes, "judges": rows,
    }


def _ci(ci):
    lo, hi = ci
    return None if not (math.isfinite(lo) and math.isfinite(hi)) else [float(lo), float(hi)]


def format_stat(x, digits: int = 3) -> str:
    """One statistic as text: ``digits`` significant digits, ``"0"`` within 1e-12 of
    0 (floating-point dust such as 1.84e-16 is not a finding), ``"–"`` for None/NaN."""
    if x is None or isinstance(x, bool):
        return "–" if x is None else str(x)
    if isinstance(x, int | np.integer):
        return str(int(x))
    x = float(x)
    if not math.isfinite(x):
        return "–"
    if abs(x) < 1e-12:
        return "0"
    return f"{x:.{digits}g}"


def _with_ci(x, ci):
    if x is None:
        return "–"
    if not ci or ci[0] is None or ci[1] is None:
        return format_stat(x)
    return f"{format_stat(x)} [{format_stat(ci[0])}, {format_stat(ci[1])}]"


def agreement_lines(summary: dict) -> list[str]:
    """The text of an :func:`agreement_summary` dict (``dmirl judge status``, export).

    Returns
    -------
    lines : list of str
        ICC(A,1) and ICC(C,1) with their intervals (and the k-judge
        reliabilities), alpha with its interval(s), the crossed block, and the
        warnings and notes, each line without a trailing newline.
    """
    if not summary:
        return ["agreement: none yet"]
    pct = f"{100 * float(summary.get('confidence', 0.95)):g}%"
    out = []
    m = summary.get("icc_reml") or {}
    if m.get("icc_a1") is not None:
        out.append(f"ICC(A,1) {_with_ci(m['icc_a1'], m.get('icc_a1_ci'))}, ICC(C,1) "
                   f"{_with_ci(m.get('icc_c1'), m.get('icc_c1_ci'))} (one judge; REML on all "
                   f"{m['n_scores']} scores of {m['n_items']} items by {m['n_judges']} judges, "
                   f"{pct} profile-likelihood intervals)")
        out.append(f"ICC(A,k) {_with_ci(m.get('icc_ak'), m.get('icc_ak_ci'))}, ICC(C,k) "
                   f"{_with_ci(m.get('icc_ck'), m.get('icc_ck_ci'))} (the mean of "
                   f"k = {format_stat(m.get('k'))} judges per item)")
    else:
        out.append("ICC: " + (summary.get("icc_reml_note") or "not available"))
    if summary.get("alpha") is not None:
        text = (f"Krippendorff's alpha: interval "
                f"{_with_ci(summary['alpha'], summary.get('alpha_ci'))}")
        if summary.get("alpha_ordinal") is not None:
            text += (f", ordinal "
                     f"{_with_ci(summary['alpha_ordinal'], summary.get('alpha_ordinal_ci'))}")
        out.append(text + f" ({pct} bootstrap over the {summary.get('n_pairable_items')} "
                   f"items with 2+ scores, {summary.get('alpha_n_boot')} resamples)")
    else:
        out.append("Krippendorff's alpha: " + (summary.get("alpha_note") or "not available"))
    b = summary.get("icc")
    if b:
        out.append(f"largest fully crossed block ({len(b.get('judges') or [])} judges x "
                   f"{len(b.get('items') or [])} items): ICC(2,1) {format_stat(b.get('icc2_1'))}, "
                   f"ICC(3,1) {format_stat(b.get('icc3_1'))}")
    out.extend(f"warning: {w}" for w in summary.get("warnings") or [])
    return out
