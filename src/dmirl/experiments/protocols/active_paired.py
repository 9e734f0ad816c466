"""Paired comparisons of the active-selection protocol: each rule against random.

Every rule of ``dmirl reproduce active`` sees, in one trial, the same pool of
candidates, the same initial picks and the same judge's scores as random
selection (common random numbers, :mod:`.active_selection`), so the honest
comparison is *paired by trial*: per trial the difference ``rule - random``,
then its mean over trials with a percentile bootstrap interval that resamples
whole trials (both arms of a trial together). Three comparisons per cell
(pool x eta x rule):

* **queries to threshold**: per trial the fewest scored trajectories from
  which on f stays >= x (:meth:`ActiveResult.needed`), and the queries saved,
  ``n_random - n_rule``. A trial that never gets there within ``max_scored``
  counts as ``max_scored + 1``, the least it could take, so such a trial of
  random understates the saving and such a trial of the rule understates the
  loss; the tables give how many trials of each arm never got there;
* **f, rule at 15 against random at max_scored** (the "15 active reach
  random's 30" goal);
* **f at equal n**, rule minus random at every count of the schedule.

A cell "helps" when the whole 95 % interval is above 0, "hurts" when below,
and shows "no clear difference" otherwise. The bootstrap draws one set of
resampled trial indices per run (seeded from the config's seed), shared by
all cells, so the tables are reproducible and do not depend on their order.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..output import text_writer, write_files
from ..report import Report
from ..seeding import word
from .active_selection import format_needed, rule_label

__all__ = ["PAIRED_COLUMNS", "bootstrap_indices", "paired_difference", "paired_files",
           "paired_markdown", "paired_rows", "write_paired_outputs"]

PAIRED_COLUMNS = ("pool", "level", "strategy", "comparison", "n", "target", "mean", "low",
                  "high", "random_never", "rule_never", "trials")

#: Bootstrap resamples (the intervals' Monte-Carlo error is below 0.001 of their width).
N_BOOT = 10_000


def bootstrap_indices(n_trials: int, n_boot: int = N_BOOT, rng=None) -> np.ndarray:
    """``(n_boot, n_trials)`` trial indices drawn with replacement (the resamples).

    Parameters
    ----------
    n_trials : int >= 1
    n_boot : int >= 1
    rng : Generator, int or None
    """
    if n_trials < 1 or n_boot < 1:
        raise ValueError(f"bootstrap_indices: need n_trials, n_boot >= 1, got {n_trials}, "
                         f"{n_boot}")
    return np.random.default_rng(rng).integers(0, n_trials, size=(n_boot, n_trials))


def paired_difference(a, b, index=None, level: float = 0.95) -> tuple:
    """Mean of the per-trial differences ``a - b`` and its percentile bootstrap interval.

    Parameters
    ----------
    a, b : (T,) arrays
        One value per trial of the two arms; entry ``t`` of both comes from the
        same trial (same candidates, same scores), which is what makes the
        comparison paired.
    index : (B, T) int array, optional
        Resampled trial indices (:func:`bootstrap_indices`); default: 10,000
        resamples from seed 0.
    level : float in (0, 1)
        Coverage of the interval.

    Returns
    -------
    (mean, low, high) : floats
        ``mean(a - b)`` and the ``(1 - level) / 2`` and ``(1 + level) / 2``
        quantiles of the mean over resampled trials.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.shape != b.shape or a.ndim != 1 or a.size == 0:
        raise ValueError(f"paired_difference: a and b must be (T,) arrays of one shape, "
                         f"got {a.shape} and {b.shape}")
    if not (0 < level < 1):
        raise ValueError(f"level: must lie in (0, 1), got {level!r}")
    d = a - b
    if not np.all(np.isfinite(d)):
        raise ValueError("paired_difference: the differences must be finite")
    idx = bootstrap_indices(d.size, rng=0) if index is None else np.asarray(index)
    if idx.ndim != 2 or idx.shape[1] != d.size:
        raise ValueError(f"index: expected shape (B, {d.size}), got {idx.shape}")
    boot = d[idx].mean(axis=1)
    lo, hi = np.quantile(boot, [(1 - level) / 2, (1 + level) / 2])
    return float(d.mean()), float(lo), float(hi)


def _verdict(lo: float, hi: float) -> str:
    return "helps" if lo > 0 else "hurts" if hi < 0 else "no clear difference"


def paired_rows(res, n_boot: int = N_BOOT) -> list:
    """Every paired comparison of a run: one dict per (pool, eta, rule, comparison, n).

    Parameters
    ----------
    res : ActiveResult
        A run of the protocol (or one loaded back with ``load_active_result``).
    n_boot : int
        Bootstrap resamples.

    Returns
    -------
    list of dict
        Keys :data:`PAIRED_COLUMNS`. ``comparison`` is ``"queries saved"``
        (``n`` empty, ``target`` the f threshold; random's count minus the
        rule's), ``"f: rule at 15 - random at MAX"`` (``n`` 15) or ``"f at
        equal n"`` (``n`` the count).
    """
    cfg = res.config
    sched = list(cfg.schedule)
    T = res.f(cfg.pools[0], cfg.levels[0], "random").shape[0]
    idx = bootstrap_indices(T, n_boot, np.random.SeedSequence([cfg.seed,
                                                               word("active-paired")]))
    cap = cfg.max_scored + 1
    out = []
    for p in cfg.pools:
        for lv in cfg.levels:
            fr = res.f(p, lv, "random")
            for s in cfg.strategies:
                if s == "random":
                    continue
                fs = res.f(p, lv, s)
                base = dict(pool=p, level=float(lv), strategy=s, trials=T)
                for t in cfg.targets:
                    nr = res.needed(p, lv, "random", t)
                    ns = res.needed(p, lv, s, t)
                    m, lo, hi = paired_difference(np.minimum(nr, cap), np.minimum(ns, cap), idx)
                    out.append(dict(base, comparison="queries saved", n=None, target=t,
                                    mean=m, low=lo, high=hi,
                                    random_never=int(np.sum(~np.isfinite(nr))),
                                    rule_never=int(np.sum(~np.isfinite(ns)))))
                if 15 in sched:
                    m, lo, hi = paired_difference(fs[:, sched.index(15)], fr[:, -1], idx)
                    out.append(dict(base, comparison=f"f: rule at 15 - random at "
                                    f"{sched[-1]}", n=15, target=None, mean=m, low=lo,
                                    high=hi, random_never=None, rule_never=None))
                for j, n in enumerate(sched):
                    m, lo, hi = paired_difference(fs[:, j], fr[:, j], idx)
                    out.append(dict(base, comparison="f at equal n", n=n, target=None,
                                    mean=m, low=lo, high=hi, random_never=None,
                                    rule_never=None))
    return out


def _csv(rows) -> Callable[..., None]:
    def fmt(v):
        if v is None:
            return ""
        if isinstance(v, float):
            return repr(v)
        return str(v)

    def write(path):
        lines = [",".join(PAIRED_COLUMNS)]
        lines += [",".join(fmt(r[c]) for c in PAIRED_COLUMNS) for r in rows]
        Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")
    return write


def _interval(r, digits: int) -> str:
    return f"{r['mean']:+.{digits}f} [{r['low']:+.{digits}f}, {r['high']:+.{digits}f}]"


def paired_markdown(res, rows=None, command=None) -> str:
    """``active_paired.md``: queries to threshold first, then f at 15 vs 30, then equal n.

    Parameters
    ----------
    res : ActiveResult
    rows : list of dict, optional
        :func:`paired_rows` of ``res`` (computed when omitted).
    command : str, optional
        The command that wrote the file, shown at the top.
    """
    cfg = res.config
    rows = paired_rows(res) if rows is None else rows
    label = rule_label
    sched = list(cfg.schedule)
    T = rows[0]["trials"] if rows else 0
    doc = Report("Active selection against random, paired by trial")
    if command:
        doc.paragraph("```bash", command, "```")
    doc.paragraph(
        f"{cfg.terrain}, {T} trials (seed {cfg.seed}); every rule and random selection "
        "see the same candidates, initial picks and scores in a trial, so each "
        "comparison is the mean over trials of the per-trial difference, with a 95 % "
        f"percentile bootstrap interval over trials ({N_BOOT:,} resamples of whole "
        "trials). 'helps': the interval lies above 0; 'hurts': below; otherwise no clear "
        "difference.")
    key = {}
    for r in rows:
        key[(r["pool"], r["level"], r["strategy"], r["comparison"], r["n"], r["target"])] = r
    goal = f"f: rule at 15 - random at {sched[-1]}"

    doc.heading("Queries to threshold", 2)
    doc.paragraph(
        "n to f >= x: per trial the fewest scored trajectories from which on f stays >= x; "
        "median [quartiles] per arm, and the queries saved (random's n minus the rule's, "
        f"paired by trial; a trial that never got there within {cfg.max_scored} counts as "
        f"{cfg.max_scored + 1}, the least it could take, and the never column says how "
        "often that happened: random's understate the saving, the rule's understate the "
        "loss).")
    for t in cfg.targets:
        tab = []
        for p in cfg.pools:
            for lv in cfg.levels:
                nr = res.needed(p, lv, "random", t)
                for s in cfg.strategies:
                    if s == "random":
                        continue
                    r = key[(p, float(lv), s, "queries saved", None, t)]
                    tab.append([p, f"{lv:g}", label(s),
                                format_needed(nr, cfg.max_scored),
                                format_needed(res.needed(p, lv, s, t), cfg.max_scored),
                                _interval(r, 1), f"{r['random_never']} / {r['rule_never']}",
                                _verdict(r["low"], r["high"])])
        doc.table(["pool", "eta", "rule", "random: n", "rule: n", "queries saved [95 %]",
                   "never (random / rule)", "verdict"], tab,
                  caption=f"**f >= {t:g}**")

    if 15 in sched:
        doc.heading(f"f: rule at 15 against random at {sched[-1]}", 2)
        tab = []
        for p in cfg.pools:
            for lv in cfg.levels:
                for s in cfg.strategies:
                    if s == "random":
                        continue
                    r = key[(p, float(lv), s, goal, 15, None)]
                    tab.append([p, f"{lv:g}", label(s), _interval(r, 4),
                                _verdict(r["low"], r["high"])])
        doc.table(["pool", "eta", "rule", f"f(rule, 15) - f(random, {sched[-1]}) [95 %]",
                   "verdict"], tab)

    show = [n for n in (5, 10, 15, 20, 30) if n in sched]
    doc.heading("f at equal n: rule minus random", 2)
    tab = []
    for p in cfg.pools:
        for lv in cfg.levels:
            for s in cfg.strategies:
                if s == "random":
                    continue
                tab.append([p, f"{lv:g}", label(s)]
                           + [_interval(key[(p, float(lv), s, "f at equal n", n, None)], 3)
                              for n in show])
    doc.table(["pool", "eta", "rule"] + [f"n = {n}" for n in show], tab)

    doc.heading("Where active selection helps, and where it does not", 2)
    doc.table(["pool", "eta", *[f"fewer queries to f >= {t:g}" for t in cfg.targets],
               f"at 15 above random's {sched[-1]}", f"at 15 below random's {sched[-1]}"],
              _summary_rows(res, key, goal),
              caption="Rules whose 95 % interval excludes 0, per cell ('none': no rule "
                      "does); a cell where no rule has fewer queries and none is above at "
                      "15 is where active selection does not help.")
    return str(doc)


def _summary_rows(res, key, goal) -> list:
    """Per (pool, eta): the rules that clearly help on each comparison, and those that hurt."""
    cfg = res.config
    rules = [s for s in cfg.strategies if s != "random"]
    name = lambda ss: ", ".join(map(rule_label, ss)) or "none"  # noqa: E731
    out = []
    for p in cfg.pools:
        for lv in cfg.levels:
            cells = []
            for t in cfg.targets:
                q = [key[(p, float(lv), s, "queries saved", None, t)] for s in rules]
                cells.append(name([s for s, r in zip(rules, q) if r["low"] > 0]))
            g = {s: key.get((p, float(lv), s, goal, 15, None)) for s in rules}
            cells.append(name([s for s, r in g.items() if r is not None and r["low"] > 0]))
            cells.append(name([s for s, r in g.items() if r is not None and r["high"] < 0]))
            out.append([p, f"{lv:g}", *cells])
    return out


def paired_files(res, command=None, name: str | None = None) -> dict:
    """``{key: (file name, write)}`` of ``NAME_paired.csv`` and ``NAME_paired.md``."""
    rows = paired_rows(res)
    name = name or res.config.name
    return {"paired_csv": (f"{name}_paired.csv", _csv(rows)),
            "paired_md": (f"{name}_paired.md",
                          text_writer(paired_markdown(res, rows, command)))}


def write_paired_outputs(res, out_dir, command=None) -> dict:
    """Write ``active_paired.csv`` and ``active_paired.md`` into ``out_dir``."""
    return write_files(out_dir, paired_files(res, command))

