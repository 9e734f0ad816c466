"""Outputs of a sweep: ``FIG.csv``, ``FIG.png``, ``FIG.md`` and ``FIG.json``.

``FIG.csv`` has exactly the columns
``figure,condition,level,n_trajectories,trial,seed,f`` (one row per run);
``FIG.md`` is the table of means and standard errors with the paper's stated
numbers beside ours and the floor and roof; ``FIG.json`` keeps what the CSV
schema has no room for (baselines, timing, the config's origin).
"""

from __future__ import annotations

import csv
import json
import math
import platform
from pathlib import Path

from .runner import COMPARISON_CSV_COLUMNS, CSV_COLUMNS, ExperimentResult

__all__ = ["load_result", "markdown_report", "read_csv", "target_rows", "write_outputs"]


def read_csv(path) -> list:
    """Rows of a ``FIG.csv`` as tuples in :data:`CSV_COLUMNS` order (typed).

    A comparison figure's CSV (:data:`COMPARISON_CSV_COLUMNS`) gives tuples
    with the estimator's label as an eighth field.
    """
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = tuple(next(reader))
        if header not in (CSV_COLUMNS, COMPARISON_CSV_COLUMNS):
            raise ValueError(f"{path}: expected columns {','.join(CSV_COLUMNS)} (and "
                             f"'estimator' for a comparison figure), got {','.join(header)}")
        rows = []
        for fig, cond, level, n, trial, seed, f, *label in reader:
            rows.append((fig, cond, int(level) if cond == "bins" else float(level), int(n),
                         int(trial), int(seed), float(f), *label))
    return rows


def _fmt_level(cond, level):
    return f"{int(level)}" if cond == "bins" else f"{float(level):g}"


def target_rows(result: ExperimentResult) -> list:
    """The paper's stated numbers beside ours: a list of dicts (one per target).

    Keys: ``statement``, ``relation``, ``paper``, ``level``, ``n``, ``mean``,
    ``se``, ``count``, ``met`` (None when the cell was not run), and
    ``estimator`` (the label; a comparison figure has one row per target and
    estimator).
    """
    out = []
    counts = result.config.trajectories.counts
    labels = [e.label for e in result.config.variants] or [None]
    for t, label in ((t, label) for t in result.config.paper for label in labels):
        n = t.n_trajectories if t.n_trajectories is not None else counts[-1]
        f = result.f_values(t.level, n, label)
        row = dict(statement=t.statement, relation=t.relation, paper=t.value,
                   level=t.level, n=n, mean=None, se=None, count=int(f.size), met=None,
                   estimator=label or result.config.estimator.label)
        if f.size:
            mean = float(f.mean())
            se = float(f.std(ddof=1) / math.sqrt(f.size)) if f.size > 1 else 0.0
            row.update(mean=mean, se=se, met=bool(t.met(mean)))
        out.append(row)
    return out


def markdown_report(result: ExperimentResult, command: str | None = None) -> str:
    """The ``FIG.md`` text: baselines, the paper's numbers beside ours, the full table."""
    cfg = result.config
    cond = cfg.judge.condition
    sym = "η" if cond == "eta" else "bins"
    lines = [f"# {cfg.figure}: {cfg.title}", ""]
    lines.append(f"- Terrain: {result.info.get('context', cfg.terrain.name)}; "
                 f"split: {cfg.terrain.split}; demonstrators: {cfg.trajectories.demonstrators}; "
                 f"trajectory length {cfg.trajectories.length}")
    if cfg.variants:
        lines.append(f"- Estimators (one line each, all fitted to the same trajectories and "
                     f"scores): {len(cfg.variants)}, listed below; penalised fits that "
                     f"stopped above their duality-gap tolerance: "
                     f"{result.info.get('fits_not_converged', 0)} of {len(result.rows)}")
    else:
        lines.append(f"- Estimator: DM-IRL `{cfg.estimator.label}`"
                     + (f", duality-gap tol {cfg.estimator.tol:g}, at most "
                        f"{cfg.estimator.max_iter} working-set iterations; fits that stopped "
                        f"above the tolerance: {result.info.get('fits_not_converged', 0)} of "
                        f"{len(result.rows)}" if cfg.estimator.method == "lasso" else ""))
    lines.append(f"- Trials: {cfg.trials.count} (base seed {cfg.trials.seed}); "
                 f"wall time {result.wall_time:.1f} s "
                 f"({result.info.get('backend', '?')}, jobs = {result.info.get('jobs', '?')})")
    if command:
        lines.append(f"- Command: `{command}`")
    lines.append("")
    lines.append("Floor and roof (SPEC §7):")
    lines.append("")
    names = {"floor": "floor: uniform-random policy",
             "roof": "roof: best linear-in-features reward (least squares on the "
                     "evaluation states)",
             "roof_transfer": "roof: best linear-in-features reward fitted on the "
                              "demonstration half, applied to the evaluation half"}
    lines += ["| baseline | f |", "|---|---|"]
    for k, v in result.baselines.items():
        lines.append(f"| {names.get(k, k)} | {v:.3f} |")
    lines.append("")
    if cfg.variants:
        lines += _comparison_tables(result)
        return "\n".join(lines)
    tr = target_rows(result)
    if tr:
        lines += ["The paper's numbers beside ours:", "",
                  f"| {sym} | n | paper | ours: mean f ± s.e. (trials) | met | paper's statement |",
                  "|---|---|---|---|---|---|"]
        for r in tr:
            ours = ("not run" if r["mean"] is None
                    else f"{r['mean']:.3f} ± {r['se']:.3f} ({r['count']})")
            met = "" if r["met"] is None else ("yes" if r["met"] else "**no**")
            lines.append(f"| {_fmt_level(cond, r['level'])} | {r['n']} | {r['relation']} "
                         f"{r['paper']:.2f} | {ours} | {met} | {r['statement']} |")
        lines.append("")
    summ = result.summary()
    if cfg.x == "level":
        lines += [f"Mean f against the number of bins ({cfg.trajectories.counts[0]} "
                  "trajectories):", "", "| bins | mean f | s.d. | s.e. | trials |",
                  "|---|---|---|---|---|"]
        for s in summ:
            lines.append(f"| {_fmt_level(cond, s['level'])} | {s['mean']:.3f} | "
                         f"{s['sd']:.3f} | {s['se']:.3f} | {s['count']} |")
    else:
        levels = cfg.judge.levels
        lines += ["Mean f ± standard error by number of trajectories (columns: "
                  f"{sym}):", "",
                  "| n | " + " | ".join(f"{sym} = {_fmt_level(cond, l)}" for l in levels) + " |",
                  "|---|" + "---|" * len(levels)]
        by = {(s["level"], s["n"]): s for s in summ}
        for n in cfg.trajectories.counts:
            cells = [f"{by[(l, n)]['mean']:.3f} ± {by[(l, n)]['se']:.3f}" for l in levels]
            lines.append(f"| {n} | " + " | ".join(cells) + " |")
    lines.append("")
    return "\n".join(lines)


def _comparison_tables(result: ExperimentResult) -> list:
    """Mean f ± s.e. per estimator (rows) and (level, n) cell (columns)."""
    cfg = result.config
    cond = cfg.judge.condition
    sym = "η" if cond == "eta" else "bins"
    cells = [(lv, n) for lv in cfg.judge.levels for n in cfg.trajectories.counts]
    by = {(s["estimator"], s["level"], s["n"]): s for s in result.summary_by_estimator()}
    lines = ["Mean f ± standard error (trials) by estimator, on the same trajectories and "
             "scores:", "",
             "| estimator | " + " | ".join(f"{sym} = {_fmt_level(cond, lv)}, n = {n}"
                                         for lv, n in cells) + " |",
             "|---|" + "---|" * len(cells)]
    for est in cfg.variants:
        row = [f"{by[(est.label, lv, n)]['mean']:.3f} ± {by[(est.label, lv, n)]['se']:.3f}"
               for lv, n in cells]
        lines.append(f"| {est.label} | " + " | ".join(row) + " |")
    lines.append("")
    return lines


def write_outputs(result: ExperimentResult, out_dir, command: str | None = None,
                  plot: bool = True) -> dict:
    """Write ``FIG.csv``, ``FIG.png``, ``FIG.md`` and ``FIG.json`` into ``out_dir``.

    Returns
    -------
    dict mapping "csv", "png", "md", "json" to the paths written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fig = result.config.figure
    paths = {"csv": out / f"{fig}.csv", "md": out / f"{fig}.md", "json": out / f"{fig}.json"}
    result.to_csv(paths["csv"])
    paths["md"].write_text(markdown_report(result, command), encoding="utf-8")
    meta = dict(figure=fig, title=result.config.title, baselines=result.baselines,
                wall_time_s=result.wall_time, info=result.info,
                trials=result.config.trials.count, seed=result.config.trials.seed,
                terrain=result.config.terrain.name, features=result.config.terrain.features,
                gamma=result.config.terrain.gamma, length=result.config.trajectories.length,
                targets=target_rows(result), machine=platform.platform(),
                python=platform.python_version())
    paths["json"].write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    if plot:
        from .plotting import plot_comparison, plot_result
        paths["png"] = out / f"{fig}.png"
        (plot_comparison if result.config.variants else plot_result)(result, paths["png"])
    return paths


def load_result(out_dir, figure: str, config=None) -> ExperimentResult:
    """An :class:`ExperimentResult` back from ``FIG.csv`` and ``FIG.json`` (re-plot, re-table).

    Parameters
    ----------
    out_dir : str or Path
        The ``--out`` directory of a run.
    figure : str
        Figure name (``"fig1c"``).
    config : ExperimentConfig, optional
        The config the run used; by default the shipped config of that name with
        the levels, counts, trials and terrain found in the files.
    """
    import dataclasses

    from .config import TrialConfig, load_config
    out = Path(out_dir)
    rows = read_csv(out / f"{figure}.csv")
    meta = json.loads((out / f"{figure}.json").read_text(encoding="utf-8"))
    if config is None:
        cfg = load_config(figure)
        levels = tuple(dict.fromkeys(r[2] for r in rows))
        counts = tuple(sorted({r[3] for r in rows}))
        cfg = cfg.replace(
            judge=dataclasses.replace(cfg.judge, levels=levels),
            trajectories=dataclasses.replace(cfg.trajectories, counts=counts),
            trials=TrialConfig(count=len({r[4] for r in rows}), seed=meta.get("seed", 0)),
            terrain=dataclasses.replace(cfg.terrain, name=meta.get("terrain", cfg.terrain.name)))
        config = cfg
    return ExperimentResult(config, rows, meta.get("baselines", {}), meta.get("wall_time_s", 0.0),
                            meta.get("info", {}))
