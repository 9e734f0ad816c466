"""From many judges' scores to one consensus score per trajectory, ready for DM-IRL.

Judges differ in where they sit on the scale (bias) and how much of it they
use (scale); DM-IRL regresses one score per trajectory on its discounted
feature sums, so the judges' scores are first mapped onto a common scale, then
averaged per trajectory. Every mapping is a per-judge affine map
``calibrated = slope_j * score + intercept_j``; three are offered:

``"raw"``
    The identity for every judge: the consensus is the plain mean.
``"zscore"``
    Standardise each judge's scores by the judge's own mean ``m_j`` and
    standard deviation ``s_j`` (ddof=0), then map back to the study's scale
    with the pooled mean ``m`` and standard deviation ``s`` of *all* scores:
    ``m + s (score - m_j) / s_j``. Fallbacks: a judge with fewer than 2
    scores keeps its raw scores (one score says nothing about the judge's
    scale); a judge whose scores are all equal has no scale either and is
    shifted only, onto ``m`` (its scores carry no ranking information).
``"gold"``
    Fit, by least squares, the line taking the judge's scores of *gold*
    trajectories to their reference scores, and apply it to all the judge's
    scores. Fallbacks: with fewer than 2 gold items (or 2 or more all scored
    alike, so the slope is not identified) the judge is shifted only, by the
    mean of ``reference - score`` over its gold items; with no gold item at
    all it keeps its raw scores. A fitted slope is used as it is, even when
    it is negative (the judge then reads the scale backwards on the gold
    items); the per-judge ``rule`` says which case applied.

``"model"``
    Fit the rater model of :class:`dmirl.RaterDMIRL` -- score = ``a_j + b_j
    f_i + noise_j`` with ``f_i`` the item's latent score (one-hot item
    features) -- and map every judge's scores by ``(score - a_j) / b_j``; then
    one affine map for everybody puts the result back on the study's scale
    (the pooled mean and standard deviation of the raw scores; the model fixes
    the latent scale only up to such a map). Unlike ``"zscore"`` it separates a
    judge's bias from the items the judge happened to see (a judge who saw only
    good trajectories is not shifted down). The rule names judges with fewer
    than 3 scores (their map is mostly the prior's). Cost: the fit's dual form is
    cubic in the number of scores (a few thousand at most).

The consensus of a trajectory is the mean of its judges' calibrated scores
(gold trajectories included; drop them before fitting if their reference
scores should not leak into the learning). API: :func:`calibrate` ->
:class:`Calibration` (``items``, ``consensus``, ``counts``, per-judge
``slope``/``intercept``/``rule``, and :meth:`Calibration.scores_for` to line the
consensus up with a trajectory order). :func:`calibrate_scores` is the same
per-score map on parallel arrays, for callers that fit on one row per score.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from ._rows import row_triplet, sorted_labels

__all__ = ["METHODS", "Calibration", "calibrate", "calibrate_scores"]

METHODS = ("raw", "zscore", "gold", "model")


@dataclass(frozen=True, eq=False)
class Calibration:
    """The result of :func:`calibrate`.

    Attributes
    ----------
    method : str
        One of :data:`METHODS`.
    items : tuple
        Trajectory labels with at least one score, sorted.
    consensus : (n_items,) float64 ndarray, read-only
        Mean calibrated score of each item.
    counts : (n_items,) int64 ndarray, read-only
        Number of scores averaged into each consensus.
    judges : tuple
        Judge labels, sorted.
    slope, intercept : (n_judges,) float64 ndarray, read-only
        Per-judge affine map ``slope * score + intercept``.
    rule : tuple of str
        Per judge, which rule produced its map (the fallbacks of the module
        docstring are named here).
    n_gold : (n_judges,) int64 ndarray, read-only
        Gold items each judge scored (zeros unless ``method="gold"``).
    values : (N,) float64 ndarray, read-only
        Calibrated value of every input row, in input order.
    """

    method: str
    items: tuple
    consensus: np.ndarray
    counts: np.ndarray
    judges: tuple
    slope: np.ndarray
    intercept: np.ndarray
    rule: tuple
    n_gold: np.ndarray
    values: np.ndarray

    def scores_for(self, items) -> np.ndarray:
        """Consensus scores lined up with ``items``: (len(items),), NaN for unscored ones.

        Use it to build the ``v`` that goes with a trajectory set in a fixed order.
        """
        pos = {it: n for n, it in enumerate(self.items)}
        return np.array([self.consensus[pos[it]] if it in pos else np.nan for it in items],
                        dtype=np.float64)

    def judge_table(self) -> list[dict]:
        """One plain dict per judge: ``judge, slope, intercept, rule, n_gold``."""
        return [{"judge": j, "slope": float(a), "intercept": float(b), "rule": r,
                 "n_gold": int(g)}
                for j, a, b, r, g in zip(self.judges, self.slope, self.intercept,
                                         self.rule, self.n_gold)]


def _ro(a, dtype=np.float64):
    a = np.array(a, dtype=dtype, copy=True)
    a.setflags(write=False)
    return a


def _read_rows(rows):
    judges, items, values = [], [], []
    for i, row in enumerate(rows):
        judge, item, value = row_triplet(row, i)
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"rows[{i}]: value must be a real number, got {value!r} "
                             "(leave \"can't judge\" records out)") from None
        if isinstance(value, bool) or not math.isfinite(v):
            raise ValueError(f"rows[{i}]: value must be a finite real number, got {value!r}")
        judges.append(judge)
        items.append(item)
        values.append(v)
    return judges, items, np.array(values, dtype=np.float64)


def calibrate(rows: Iterable, method: str = "raw", gold: Mapping | None = None) -> Calibration:
    """Calibrate judges' scores and average them into one score per trajectory.

    Parameters
    ----------
    rows : iterable of (judge, item, value) or mappings
        One row per score, as for :func:`dmirl.ratings.agreement.ratings_from_rows`
        (mapping rows have keys ``judge``, ``item`` or ``trajectory``,
        ``value``). A judge may score an item more than once; every row counts.
    method : {"raw", "zscore", "gold", "model"}
        See the module docstring.
    gold : mapping item -> reference score, optional
        Required for ``method="gold"``: the reference scores of the gold
        trajectories (for example their true discounted return when the study
        has a ground-truth reward).

    Returns
    -------
    Calibration
    """
    if method not in METHODS:
        raise ValueError(f"method: must be one of {METHODS}, got {method!r}")
    judges, items, v = _read_rows(rows)
    if v.size == 0:
        raise ValueError("rows: no scores to calibrate")
    J, I = sorted_labels(judges), sorted_labels(items)
    jpos = {j: n for n, j in enumerate(J)}
    ipos = {it: n for n, it in enumerate(I)}
    rj = np.array([jpos[j] for j in judges], dtype=np.int64)
    ri = np.array([ipos[it] for it in items], dtype=np.int64)
    nj = len(J)
    slope, intercept = np.ones(nj), np.zeros(nj)
    rule = ["identity"] * nj
    n_gold = np.zeros(nj, dtype=np.int64)
    cnt = np.bincount(rj, minlength=nj)

    if method == "zscore":
        m, s = float(v.mean()), float(v.std())
        mj = np.bincount(rj, weights=v, minlength=nj) / np.maximum(cnt, 1)
        sj = np.sqrt(np.bincount(rj, weights=(v - mj[rj]) ** 2, minlength=nj)
                     / np.maximum(cnt, 1))
        tiny = 1e-12 * max(1.0, float(np.abs(v).max()))
        for j in range(nj):
            if cnt[j] < 2:
                rule[j] = "identity: fewer than 2 scores"
            elif sj[j] <= tiny:
                slope[j], intercept[j] = 1.0, m - mj[j]
                rule[j] = "shift: all scores equal"
            else:
                slope[j], intercept[j] = s / sj[j], m - s * mj[j] / sj[j]
                rule[j] = "zscore"
    elif method == "gold":
        if gold is None or not isinstance(gold, Mapping) or not gold:
            raise ValueError("gold: method='gold' needs a non-empty mapping of gold "
                             "item -> reference score")
        ref = {}
        for it, r in gold.items():
            try:
                rv = float(r)
            except (TypeError, ValueError):
                raise ValueError(f"gold: reference score of {it!r} is not a number "
                                 f"({r!r})") from None
            if not math.isfinite(rv):
                raise ValueError(f"gold: reference score of {it!r} is not finite")
            ref[it] = rv
        is_gold = np.array([it in ref for it in items])
        refv = np.array([ref.get(it, np.nan) for it in items])
        for j in range(nj):
            sel = is_gold & (rj == j)
            x, y = v[sel], refv[sel]
            n_gold[j] = int(np.unique(ri[sel]).size)
            if x.size == 0:
                rule[j] = "identity: no gold items"
                continue
            xc = x - x.mean()
            sxx = float(xc @ xc)
            if n_gold[j] >= 2 and sxx > 1e-12 * max(1.0, float(x @ x)):
                a = float(xc @ (y - y.mean())) / sxx
                slope[j], intercept[j] = a, float(y.mean() - a * x.mean())
                rule[j] = "gold fit" if a > 0 else "gold fit (non-positive slope)"
            else:
                slope[j], intercept[j] = 1.0, float((y - x).mean())
                why = "fewer than 2 gold items" if n_gold[j] < 2 else \
                    "gold scores all equal"
                rule[j] = f"shift: {why}"

    elif method == "model":
        slope, intercept, rule = _rater_model(v, rj, ri, nj, len(I))

    cal = slope[rj] * v + intercept[rj]
    counts = np.bincount(ri, minlength=len(I))
    consensus = np.bincount(ri, weights=cal, minlength=len(I)) / counts
    return Calibration(method, I, _ro(consensus), _ro(counts, np.int64), J, _ro(slope),
                       _ro(intercept), tuple(rule), _ro(n_gold, np.int64), _ro(cal))


def _rater_model(v, rj, ri, n_judges, n_items):
    """Per-judge ``slope, intercept, rule`` of the ``"model"`` calibration."""
    import warnings

    from ..estimators.raters import (
        RaterConvergenceWarning,
        RaterDMIRL,
        UnderdeterminedJudgeWarning,
    )

    X = np.zeros((v.size, n_items))
    X[np.arange(v.size), ri] = 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnderdeterminedJudgeWarning)
        warnings.simplefilter("ignore", RaterConvergenceWarning)
        model = RaterDMIRL().fit(X, v, judges=rj)
    slope = 1.0 / model.scale_
    intercept = -model.offset_ / model.scale_
    # one map for everybody: back to the pooled mean and spread of the raw scores
    c = slope[rj] * v + intercept[rj]
    sd_c, sd_v = float(c.std()), float(v.std())
    g = sd_v / sd_c if sd_c > 0 and sd_v > 0 else 1.0
    intercept = g * intercept + float(v.mean()) - g * float(c.mean())
    slope = g * slope
    cnt = np.bincount(rj, minlength=n_judges)
    rule = ["rater model: fewer than 3 scores (the prior's map)" if n < 3 else "rater model"
            for n in cnt]
    if not model.converged_:
        rule = [r + " (not converged)" for r in rule]
    return slope, intercept, rule


def calibrate_scores(judges, values, method: str = "raw", gold_reference=None, scale=None,
                     items=None):
    """Per-score calibrated values from parallel arrays (no consensus step).

    For callers that keep one row per score (DM-IRL fitted on every score,
    repeated trajectories included, so that the bound report can estimate the
    judges' noise from repeats).

    Parameters
    ----------
    judges : (m,) array
        Judge label of each score.
    values : (m,) array
        The scores.
    method : {"raw", "zscore", "gold", "model"}
    gold_reference : (m,) array, optional
        The reference score of the scored item when it is a gold item, NaN
        otherwise (needed for ``"gold"``).
    items : (m,) array, optional
        The item (trajectory) of each score: needed for ``"model"``, which
        tells a judge's bias from the items' own scores.
    scale : (lo, hi), optional
        The study's scale; calibrated values are *not* clipped to it (clipping
        would bias the fit), the note says how many fall outside.

    Returns
    -------
    values : (m,) float64 ndarray
        Calibrated scores, in input order.
    note : str
        One line for the page: the method and which per-judge rules applied.
    """
    j = list(np.asarray(judges).tolist())
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 1 or len(j) != v.size:
        raise ValueError(f"values: expected one value per judge label, got {v.shape} values "
                         f"for {len(j)} labels")
    if v.size == 0:
        return v.copy(), f"{method}: no scores yet"
    gold = None
    if method == "gold":
        if gold_reference is None:
            raise ValueError("gold_reference: method='gold' needs the reference score of "
                             "each gold item (NaN for the others)")
        ref = np.asarray(gold_reference, dtype=np.float64)
        if ref.shape != v.shape:
            raise ValueError(f"gold_reference: expected shape {v.shape}, got {ref.shape}")
        gold = {i: float(r) for i, r in enumerate(ref) if np.isfinite(r)}
        if not gold:
            return v.copy(), "gold: no gold items scored yet, raw scores used"
    if method == "model":
        if items is None:
            raise ValueError("items: method='model' needs the item of each score")
        it = list(np.asarray(items).tolist())
        if len(it) != v.size:
            raise ValueError(f"items: expected {v.size} labels, got {len(it)}")
        cal = calibrate(zip(j, it, v), method=method)
    else:
        cal = calibrate(zip(j, range(v.size), v), method=method, gold=gold)
    counts: dict[str, int] = {}
    for r in cal.rule:
        counts[r] = counts.get(r, 0) + 1
    note = f"{method}: " + ", ".join(f"{n} judge{'s' if n != 1 else ''} {r}"
                                     for r, n in sorted(counts.items()))
    if scale is not None:
        lo, hi = (float(x) for x in scale)
        out = int(((cal.values < lo) | (cal.values > hi)).sum())
        if out:
            note += f"; {out} calibrated value{'s' if out != 1 else ''} outside [{lo:g}, {hi:g}]"
    return np.array(cal.values), note
