"""The benchmark's statistics: bootstrap intervals, paired differences, queries-to-threshold.

All take the rows of :func:`dmirl.experiments.protocols.rating_bench.run_bench`
(one dict per fit) and resample *seeds*: a seed is one draw of the task, the
walks and the raters, shared by every method and budget of it, so a
difference between two methods on the same seed is paired.

* :func:`queries_to_threshold`: from a budget curve, the smallest budget whose
  regret is at most the threshold (``inf`` when no budget reaches it). The
  curve is not made monotone: a budget that reaches the threshold counts even
  if a larger one falls back above it.
* Intervals are percentile bootstrap 95% intervals of the median (or mean)
  over seeds; for queries-to-threshold, which may be ``inf``, the median is
  the lower median and the quantiles are taken without interpolation
  (``method="inverted_cdf"``), so the median and both ends are budgets or
  ``inf``.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

__all__ = ["bootstrap_ci", "lower_median", "paired_differences", "queries_to_threshold", "summary_table",
           "targets", "threshold_rows", "threshold_table"]

THRESHOLDS = (0.1, 0.05)


def lower_median(x, axis=None):
    """The median without interpolation (the lower middle value): always one of the data."""
    return np.quantile(x, 0.5, axis=axis, method="inverted_cdf")


def bootstrap_ci(x, stat=np.median, n: int = 2000, rng=0, level: float = 0.95,
                 exact: bool = False):
    """``(lo, hi)``: percentile bootstrap interval of ``stat`` over the entries of ``x (n,)``.

    ``exact``: take the quantiles without interpolation (so with
    :func:`lower_median` the ends are values of ``x``, e.g. budgets); also used
    whenever a resample's statistic is not finite.
    """
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        raise ValueError("x: no values to bootstrap")
    rng = np.random.default_rng(rng)
    idx = rng.integers(0, x.size, size=(n, x.size))
    with np.errstate(invalid="ignore"):
        s = stat(x[idx], axis=1)
    q = [(1 - level) / 2, (1 + level) / 2]
    if exact or not np.all(np.isfinite(s)):
        return tuple(float(v) for v in np.quantile(s, q, method="inverted_cdf"))
    return tuple(float(v) for v in np.quantile(s, q))


def queries_to_threshold(budgets, regrets, threshold: float) -> float:
    """The smallest budget whose regret is ``<= threshold``; ``inf`` if none is.

    Parameters
    ----------
    budgets : (n,) array of the budgets of one curve (any order)
    regrets : (n,) array, the regret at each budget
    threshold : float
    """
    b = np.asarray(budgets, dtype=float)
    r = np.asarray(regrets, dtype=float)
    if b.shape != r.shape or b.ndim != 1:
        raise ValueError(f"budgets, regrets: need two 1-D arrays of one length, got "
                         f"{b.shape} and {r.shape}")
    hit = b[r <= threshold]
    return float(hit.min()) if hit.size else float("inf")


def _group(rows, keys):
    out = defaultdict(list)
    for r in rows:
        out[tuple(r[k] for k in keys)].append(r)
    return out


def threshold_rows(rows, thresholds=THRESHOLDS):
    """One row per (task, raters, method, seed): ``q<thr>`` = queries to reach regret ``thr``."""
    out = []
    for (task, raters, method, seed), grp in _group(
            rows, ("task", "raters", "method", "seed")).items():
        b = [g["budget"] for g in grp]
        r = [g["regret"] for g in grp]
        row = dict(task=task, raters=raters, method=method, seed=seed)
        for t in thresholds:
            row[f"q{t:g}"] = queries_to_threshold(b, r, t)
        out.append(row)
    return out


def _fmt(m, lo, hi, digits=3):
    def f(x):
        return "inf" if np.isinf(x) else (f"{x:.0f}" if digits == 0 else f"{x:.{digits}f}")
    return f"{f(m)} [{f(lo)}, {f(hi)}]"


def summary_table(rows, metric="regret", budget=None) -> str:
    """A Markdown table: median ``metric`` [bootstrap 95% interval] per cell and method.

    ``budget``: only that budget (all by default).
    """
    methods = list(dict.fromkeys(r["method"] for r in rows))
    sel = [r for r in rows if budget is None or r["budget"] == budget]
    cells = _group(sel, ("task", "raters", "budget", "method"))
    keys = list(dict.fromkeys((r["task"], r["raters"], r["budget"]) for r in sel))
    lines = ["| task | raters | budget | " + " | ".join(methods) + " |",
             "|" + " --- |" * (3 + len(methods))]
    for task, raters, b in keys:
        out = []
        for m in methods:
            x = np.array([g[metric] for g in cells.get((task, raters, b, m), [])])
            out.append(_fmt(np.median(x), *bootstrap_ci(x)) if x.size else "")
        lines.append(f"| {task} | {raters} | {b} | " + " | ".join(out) + " |")
    return "\n".join(lines)


def threshold_table(rows, threshold: float) -> str:
    """Markdown: median queries to reach regret ``threshold`` [interval] (reached / seeds)."""
    q = threshold_rows(rows, (threshold,))
    key = f"q{threshold:g}"
    methods = list(dict.fromkeys(r["method"] for r in rows))
    cells = _group(q, ("task", "raters", "method"))
    keys = list(dict.fromkeys((r["task"], r["raters"]) for r in q))
    lines = ["| task | raters | " + " | ".join(methods) + " |",
             "|" + " --- |" * (2 + len(methods))]
    for task, raters in keys:
        out = []
        for m in methods:
            x = np.array([g[key] for g in cells.get((task, raters, m), [])])
            lo, hi = bootstrap_ci(x, lower_median, exact=True)
            med = float(lower_median(x))
            out.append(f"{_fmt(med, lo, hi, 0)} ({int(np.isfinite(x).sum())}/{x.size})")
        lines.append(f"| {task} | {raters} | " + " | ".join(out) + " |")
    return "\n".join(lines)


def paired_differences(rows, reference="dmirl", metrics=("regret", "epic", "tau")):
    """Per (task, raters, budget, method): ``method - reference`` on the same seeds.

    Returns
    -------
    list of dict
        ``task, raters, budget, method, metric, median, lo, hi, better, n``:
        the median paired difference, its bootstrap 95% interval (seeds
        resampled) and the fraction of seeds on which the method beats the
        reference (lower regret and EPIC, higher tau).
    """
    out = []
    cells = _group(rows, ("task", "raters", "budget"))
    for (task, raters, budget), grp in cells.items():
        ref = {g["seed"]: g for g in grp if g["method"] == reference}
        if not ref:
            raise ValueError(f"reference: no rows of method {reference!r} in "
                             f"({task}, {raters}, {budget})")
        for method, mrows in _group(grp, ("method",)).items():
            if method[0] == reference:
                continue
            for metric in metrics:
                d = np.array([g[metric] - ref[g["seed"]][metric] for g in mrows
                              if g["seed"] in ref])
                lo, hi = bootstrap_ci(d)
                sign = 1.0 if metric == "tau" else -1.0
                out.append(dict(task=task, raters=raters, budget=budget, method=method[0],
                                metric=metric, median=float(np.median(d)), lo=lo, hi=hi,
                                better=float(np.mean(sign * d > 0)), n=int(d.size)))
    return out


def _strat_boot_ratio(num, den, n=2000, rng=0):
    """Ratio of means sum(num)/sum(den), seeds resampled within each task; (est, lo, hi)."""
    rng = np.random.default_rng(rng)
    est = sum(a.sum() for a in num) / max(sum(b.sum() for b in den), 1e-300)
    sims = np.zeros(n)
    tn = np.zeros(n)
    td = np.zeros(n)
    for a, b in zip(num, den):
        idx = rng.integers(0, a.size, size=(n, a.size))
        tn += a[idx].sum(1)
        td += b[idx].sum(1)
    sims = tn / np.maximum(td, 1e-300)
    lo, hi = np.quantile(sims, [0.025, 0.975])
    return float(est), float(lo), float(hi)


def targets(rows, budget=30, raters="affine", variants=("dmirl", "bayes", "raters")):
    """The two accuracy targets of docs/benchmark.md, with their intervals.

    * ``ratio``: mean regret of ``raters`` over mean regret of ``bayes`` (and of
      ``dmirl``) on the ``raters`` panel at ``budget``, pooled over tasks
      (seeds resampled within task); target ``<= 0.7``.
    * ``best``: per task, every method's mean regret with a bootstrap interval;
      the DM-IRL variant with the lowest mean "is within" when its mean is at
      most the upper end of the best method's interval; target ``>= 5`` tasks
      (of 7). Given for every panel; the headline is ``raters``.
    """
    sel = [r for r in rows if r["budget"] == budget]
    by = _group(sel, ("raters", "task", "method"))
    tasks = list(dict.fromkeys(r["task"] for r in sel))
    out = {"budget": budget, "raters": raters, "ratio": {}, "best": {}}
    for base in ("bayes", "dmirl"):
        num, den = [], []
        for t in tasks:
            a = {g["seed"]: g["regret"] for g in by.get((raters, t, "raters"), [])}
            b = {g["seed"]: g["regret"] for g in by.get((raters, t, base), [])}
            s = sorted(set(a) & set(b))
            if s:
                num.append(np.array([a[i] for i in s]))
                den.append(np.array([b[i] for i in s]))
        if num:
            est, lo, hi = _strat_boot_ratio(num, den)
            out["ratio"][base] = dict(ratio=est, lo=lo, hi=hi, met=bool(est <= 0.7))
    for panel in dict.fromkeys(r["raters"] for r in sel):
        per_task = {}
        for t in tasks:
            means = {}
            for (p, tt, m), grp in by.items():
                if p == panel and tt == t:
                    x = np.array([g["regret"] for g in grp])
                    means[m] = (float(x.mean()), *bootstrap_ci(x, np.mean))
            if not means:
                continue
            best = min(means, key=lambda m: means[m][0])
            vs = [m for m in variants if m in means]
            var = min(vs, key=lambda m: means[m][0]) if vs else None
            within = var is not None and means[var][0] <= means[best][2] + 1e-12
            per_task[t] = dict(best=best, best_mean=means[best][0], best_lo=means[best][1],
                               best_hi=means[best][2], variant=var,
                               variant_mean=means[var][0] if var else None, within=within)
        n_within = sum(v["within"] for v in per_task.values())
        out["best"][panel] = dict(tasks=per_task, n_within=n_within, n_tasks=len(per_task),
                                  met=bool(n_within >= 5))
    return out
