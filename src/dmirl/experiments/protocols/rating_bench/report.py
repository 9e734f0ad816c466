"""The benchmark's files: ``bench.csv``, ``bench_thresholds.csv``, ``bench_paired.csv``,
``bench.json``, ``bench.md`` and the figures (``bench_regret_<raters>.png``,
``bench_ranks.png``), all written by :func:`write_bench_outputs`.

The CSVs depend on the config and seed only (timings go to ``bench.json``).
"""

from __future__ import annotations

import csv
import json
import os

from .summary import (
    THRESHOLDS,
    paired_differences,
    summary_table,
    targets,
    threshold_rows,
    threshold_table,
)

__all__ = ["QUICK_SECONDS", "FULL_SECONDS", "read_bench_rows", "write_bench_outputs"]

#: The time targets: the quick run under 5 minutes, the full run under 60 (2 cores).
QUICK_SECONDS, FULL_SECONDS = 300.0, 3600.0


_INT = ("k", "budget", "seed", "n_scores", "warned")
_FLOAT = ("regret", "epic", "tau", "seconds")


def read_bench_rows(path):
    """The rows of a ``bench.csv`` (as :func:`run_bench` returns them; ``seconds`` = 0)."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    if not rows or not {"task", "raters", "budget", "method", "seed", "regret"} <= set(rows[0]):
        raise ValueError(f"{path}: not a bench.csv (no rows, or missing columns)")
    for r in rows:
        for k in _INT:
            r[k] = int(r[k])
        for k in _FLOAT:
            r[k] = float(r.get(k) or 0.0)
    return rows


def _write_csv(path, rows, drop=()):
    with open(path, "w", newline="", encoding="utf-8") as fh:
        fields = [k for k in rows[0] if k not in drop]
        writer = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
        writer.writeheader()
        # floats at full precision: a merge of chunks (read back) gives the same summaries
        writer.writerows(rows)


def _paired_table(paired, budget, metric="regret"):
    sel = [p for p in paired if p["budget"] == budget and p["metric"] == metric]
    methods = list(dict.fromkeys(p["method"] for p in sel))
    keys = list(dict.fromkeys((p["task"], p["raters"]) for p in sel))
    idx = {(p["task"], p["raters"], p["method"]): p for p in sel}
    lines = ["| task | raters | " + " | ".join(methods) + " |",
             "|" + " --- |" * (2 + len(methods))]
    for t, r in keys:
        cells = []
        for m in methods:
            p = idx.get((t, r, m))
            cells.append("" if p is None else
                         f"{p['median']:+.3f} [{p['lo']:+.3f}, {p['hi']:+.3f}]")
        lines.append(f"| {t} | {r} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _targets_md(tg, wall, quick):
    lines = ["## Targets", ""]
    for base, v in tg["ratio"].items():
        lines.append(f"* rater-aware / {base} mean regret at {tg['budget']} ratings on "
                     f"`{tg['raters']}` raters (pooled over tasks): {v['ratio']:.2f} "
                     f"[{v['lo']:.2f}, {v['hi']:.2f}] (target <= 0.7: "
                     f"{'met' if v['met'] else 'NOT met'})")
    for panel, v in tg["best"].items():
        lines.append(f"* `{panel}`: the best DM-IRL variant within the interval of the best "
                     f"method on {v['n_within']} of {v['n_tasks']} tasks (target >= 5: "
                     f"{'met' if v['met'] else 'NOT met'})")
    limit = QUICK_SECONDS if quick else FULL_SECONDS
    lines.append(f"* wall time {wall:.0f} s (target < {limit:.0f} s: "
                 f"{'met' if wall < limit else 'NOT met'})")
    b = tg["best"].get(tg["raters"])
    if b:
        lines += ["", f"Per task (`{tg['raters']}` raters, {tg['budget']} ratings, mean regret "
                  "[bootstrap 95% interval]):", "",
                  "| task | best method | its mean [interval] | best DM-IRL variant | its mean "
                  "| within |", "| --- | --- | --- | --- | --- | --- |"]
        for t, v in b["tasks"].items():
            lines.append(f"| {t} | {v['best']} | {v['best_mean']:.3f} [{v['best_lo']:.3f}, "
                         f"{v['best_hi']:.3f}] | {v['variant']} | {v['variant_mean']:.3f} | "
                         f"{'yes' if v['within'] else 'no'} |")
    return lines


def write_bench_outputs(rows, out, *, config, meta, quick=False, reference="dmirl",
                        figures=True) -> dict:
    """Write every file of a run into ``out`` (created); returns the targets."""
    os.makedirs(out, exist_ok=True)
    _write_csv(os.path.join(out, "bench.csv"), rows, drop=("seconds",))
    thr = threshold_rows(rows)
    _write_csv(os.path.join(out, "bench_thresholds.csv"), thr)
    paired = paired_differences(rows, reference=reference)
    _write_csv(os.path.join(out, "bench_paired.csv"), paired)
    budgets = sorted({r["budget"] for r in rows})
    focus = 30 if 30 in budgets else budgets[len(budgets) // 2]
    panels = list(dict.fromkeys(r["raters"] for r in rows))
    tg = targets(rows, budget=focus, raters="affine" if "affine" in panels else panels[0])
    seconds: dict[str, float] = {}
    for r in rows:
        seconds[r["method"]] = round(seconds.get(r["method"], 0.0) + r["seconds"], 3)
    meta = dict(meta, n_fits=len(rows), fit_seconds_by_method=seconds,
                rater_warnings=int(sum(r["warned"] for r in rows if r["method"] == "raters")),
                targets=tg,
                config={k: list(v) if isinstance(v, tuple) else v
                        for k, v in vars(config).items()})
    with open(os.path.join(out, "bench.json"), "w", encoding="utf-8") as fh:
        json.dump(meta, fh, indent=2, default=float)
    wall = meta["wall_seconds"]
    md = [f"# dmirl bench{' --quick' if quick else ''}", "",
          f"{len(rows)} fits in {wall:.1f} s. Median [bootstrap 95% interval] over "
          f"{config.seeds} seeds; every walk rated by k raters of a panel of "
          f"{config.panel_size}.", ""]
    md += _targets_md(tg, wall, quick) + [""]
    for metric, what in (("regret", "Regret 1 - f (lower is better)"),
                         ("epic", "EPIC distance to the true reward (lower is better)"),
                         ("tau", "Kendall's tau on held-out walks (higher is better)")):
        md += [f"## {what}, at {focus} rated walks", "", summary_table(rows, metric, focus), ""]
    for t in THRESHOLDS:
        md += [f"## Rated walks to reach regret {t:g}", "",
               "Median [bootstrap 95% interval] of the smallest budget reaching it; `inf`: "
               "not reached by the largest budget (reached / seeds).", "",
               threshold_table(rows, t), ""]
    md += [f"## Paired differences of regret against `{reference}`, at {focus} rated walks",
           "", "Median of (method - reference) on the same seeds [bootstrap 95% interval]; "
           "negative is better.", "", _paired_table(paired, focus), ""]
    md += ["## Regret at every budget", "", summary_table(rows, "regret"), ""]
    with open(os.path.join(out, "bench.md"), "w", encoding="utf-8") as fh:
        fh.write("\n".join(md))
    if figures:
        from .plots import plot_ranks, plot_regret_curves

        for panel in panels:
            plot_regret_curves(rows, os.path.join(out, f"bench_regret_{panel}.png"), panel)
        plot_ranks(rows, os.path.join(out, "bench_ranks.png"), budget=focus)
    return tg
