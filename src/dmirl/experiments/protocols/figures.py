"""The figures protocol: the paper's Figures 1b, 1c, 1d, 2c and their companions.

A figure is a config (:class:`~dmirl.experiments.config.ExperimentConfig`).
One trial (:func:`run_trial`) draws the trial's trajectories, scores them at
every level of the judge's corruption, fits one DM-IRL reward per (level,
trajectory count, estimator), solves the evaluation MDP for all of them in
one batched :func:`dmirl.solve` and returns one row per run.

Seeding (docs/design.md, "Experiments")
---------------------------------------
With ``trajectories.nested = true`` (the default, a learning curve) trial
``t`` has the seed :func:`~dmirl.experiments.seeding.trial_seed` of
``(trials.seed, figure, t)``. From it, the trial's trajectory stream draws
``max(counts)`` trajectories once; the run with ``n`` trajectories uses the
first ``n`` of them, at every level (common random numbers: the lines of a
figure differ by the judge's corruption only). The judge's noise at level
``l`` has its own stream, derived from ``(seed, condition, l)``, and is also
nested in ``n``. With ``nested = false`` every (condition, level, n, trial)
run gets its own seed and its own trajectories. Either way the CSV's
``seed`` column is the seed the row's randomness was derived from, and
:func:`run_trial` with that trial recomputes it.

Outputs: ``FIG.csv`` (exactly ``figure,condition,level,n_trajectories,trial,
seed,f``, plus ``estimator`` for a comparison figure), ``FIG.md`` (the paper's
numbers beside ours, the floor and roof, the table), ``FIG.png`` and
``FIG.json`` (what the CSV has no room for).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from ...estimators import DMIRL, DMIRLCV, RankDeficiencyWarning, ZeroWeightsWarning
from ...evaluation import learning_score
from ...trajectories import visitation_feature_sums
from ..config import ExperimentConfig, TrialConfig, load_config
from ..context import (
    ExperimentContext,
    build_context,
    context_feature_scale,
    judge_scores,
    judged_prefix,
    trial_visitation,
)
from ..output import environment, json_writer, text_writer, write_files
from ..plotting import Curve, Panel, Rule, baseline_rules, draw
from ..report import Report, level_label, mean_se
from ..result import Result, cell_stats, csv_field
from ..runner import check_backend, check_jobs, run_trials
from ..seeding import judge_noise_rng, trajectory_stream, trial_seed

__all__ = [
    "COMPARISON_CSV_COLUMNS",
    "CSV_COLUMNS",
    "ExperimentResult",
    "load_result",
    "markdown_report",
    "output_files",
    "plot_comparison",
    "plot_f_histogram",
    "plot_result",
    "read_csv",
    "run",
    "run_trial",
    "target_rows",
    "write_outputs",
]

CSV_COLUMNS = ("figure", "condition", "level", "n_trajectories", "trial", "seed", "f")
#: A comparison figure (``[[variants]]``) adds the estimator's label as a last column.
COMPARISON_CSV_COLUMNS = CSV_COLUMNS + ("estimator",)


# ---------------------------------------------------------------------------
# one trial


@dataclass(frozen=True, eq=False)
class _Inputs:
    """What every trial of a figure reads (shipped to the workers once)."""

    config: ExperimentConfig
    context: ExperimentContext


def _estimator(est, ctx: ExperimentContext):
    """A :class:`dmirl.DMIRL` (or :class:`dmirl.DMIRLCV`) for one estimator config.

    One estimator per (trial, level) sequence: with ``warm_start`` each lasso
    fit starts from the fit with fewer trajectories (the optimum is the same).
    """
    scale = None
    if est.feature_scale is not None:
        scale = context_feature_scale(ctx, est.feature_scale, est.scale_states)
    # a scaling over the states replaces the one over M's columns (the config's
    # column_scaling names the latter)
    scale = est.column_scaling if scale is None else scale
    if est.cv:
        return DMIRLCV(method=est.method, l1_ratio=est.l1_ratio, feature_scale=scale,
                       tol=est.tol, max_iter=est.max_iter)
    return DMIRL(method=est.method, alpha=est.alpha, feature_scale=scale,
                 tol=est.tol, max_iter=est.max_iter, warn_rank=False, warm_start=True,
                 l1_ratio=est.l1_ratio)


def _fit(model, M: np.ndarray, v: np.ndarray):
    """``(w_hat, converged)`` of ``model`` fitted to ``M (n, k)``, ``v (n,)``."""
    from ... import LassoConvergenceWarning

    with warnings.catch_warnings():
        # non-converged fits are counted and reported in FIG.md instead
        warnings.simplefilter("ignore", LassoConvergenceWarning)
        warnings.simplefilter("ignore", RankDeficiencyWarning)
        warnings.simplefilter("ignore", ZeroWeightsWarning)
        model.fit(M, v)
    return model.coef_.copy(), bool(model.converged_)


def _learned_rewards(Phi, W: np.ndarray) -> np.ndarray:
    """``Phi @ W`` (S, m) touching only the features some column of ``W`` uses."""
    used = np.flatnonzero(np.any(W != 0, axis=1))
    if used.size == 0:
        return np.zeros((Phi.shape[0], W.shape[1]))
    sub = Phi[:, used]
    sub = sub.toarray() if sp.issparse(sub) else np.asarray(sub, dtype=np.float64)
    return sub @ W[used]


def _trial_task(inputs: _Inputs, trial: int):
    """``(rows, n_not_converged)`` of one trial: :func:`run_trial` plus a count
    of the LASSO fits that stopped before their duality-gap tolerance."""
    cfg, ctx = inputs.config, inputs.context
    gamma = cfg.terrain.gamma
    length = cfg.trajectories.length
    counts = cfg.trajectories.counts
    levels = cfg.judge.levels
    cond = cfg.judge.condition
    keys, seeds, W = [], [], []
    failed = 0
    if cfg.trajectories.nested:
        seed = trial_seed(cfg, trial)
        Z = trial_visitation(ctx, counts[-1], length, gamma, trajectory_stream(seed))
        M = visitation_feature_sums(Z, ctx.train_features)
        v_true = Z @ ctx.train_reward
        for level in levels:
            v = judge_scores(cfg, v_true, level, judge_noise_rng(seed, cond, level))
            for est in cfg.estimators:
                model = _estimator(est, ctx)
                for n in counts:
                    w, ok = _fit(model, M[:n], judged_prefix(cfg, ctx, v, level, n))
                    W.append(w)
                    failed += not ok
                    keys.append((level, n, est.label))
                    seeds.append(seed)
    else:
        for level in levels:
            for n in counts:
                seed = trial_seed(cfg, trial, level, n)
                Z = trial_visitation(ctx, n, length, gamma, trajectory_stream(seed))
                M = visitation_feature_sums(Z, ctx.train_features)
                v_true = Z @ ctx.train_reward
                # one run, one draw: the noise stream needs no level in its words
                rng = np.random.default_rng(np.random.SeedSequence([seed, 1]))
                v = judged_prefix(cfg, ctx, judge_scores(cfg, v_true, level, rng), level, n)
                for est in cfg.estimators:
                    w, ok = _fit(_estimator(est, ctx), M, v)
                    W.append(w)
                    failed += not ok
                    keys.append((level, n, est.label))
                    seeds.append(seed)
    R_hat = _learned_rewards(ctx.eval_features, np.column_stack(W))
    f = np.atleast_1d(learning_score(ctx.eval_mdp, ctx.eval_reward, R_hat))
    rows: list[tuple]
    if cfg.variants:
        rows = [(cfg.figure, cond, level, n, int(trial), int(s), float(fi), label)
                for (level, n, label), s, fi in zip(keys, seeds, f)]
    else:
        rows = [(cfg.figure, cond, level, n, int(trial), int(s), float(fi))
                for (level, n, _), s, fi in zip(keys, seeds, f)]
    return rows, failed


def run_trial(config: ExperimentConfig, context: ExperimentContext, trial: int) -> list:
    """All runs of one trial: one row per (level, n_trajectories).

    Parameters
    ----------
    config : ExperimentConfig
    context : ExperimentContext
    trial : int

    Returns
    -------
    list of tuples ``(figure, condition, level, n_trajectories, trial, seed, f)``
        In config order: levels outer, counts inner. A comparison figure
        (``config.variants``) adds the estimator's label as an eighth field
        (levels outer, then estimators, then counts).
    """
    return _trial_task(_Inputs(config, context), trial)[0]


# ---------------------------------------------------------------------------
# the result


@dataclass(frozen=True, eq=False)
class ExperimentResult(Result):
    """Rows of a figure's sweep plus its baselines and timing.

    Attributes
    ----------
    config : ExperimentConfig
    rows : list of tuples
        One per run, in the order of :data:`CSV_COLUMNS`, sorted by
        (level, n_trajectories, trial) in config order.
    baselines : dict
        ``floor``, ``roof`` (and ``roof_transfer``), see
        :class:`~dmirl.experiments.context.ExperimentContext`.
    wall_time : float
        Seconds spent in :func:`run` (context building included).
    info : dict
        Backend, jobs, terrain description, ``fits_not_converged``.
    """

    config: ExperimentConfig
    columns = CSV_COLUMNS

    def csv_columns(self) -> tuple:
        return COMPARISON_CSV_COLUMNS if self.config.variants else CSV_COLUMNS

    def csv_fields(self, row) -> list:
        fig, cond, level, n, trial, seed, f, *label = row
        lv = str(int(level)) if cond == "bins" else repr(float(level))
        return [fig, cond, lv, str(n), str(trial), str(seed), repr(f),
                *(csv_field(x) for x in label)]

    def f_values(self, level, n, estimator=None) -> np.ndarray:
        """(trials,) f of every trial at one (level, n_trajectories).

        ``estimator``: the label of one line of a comparison figure (default:
        its first variant).
        """
        lv = float(level)
        if self.config.variants:
            label = self.config.variants[0].label if estimator is None else estimator
            return np.array([r[6] for r in self.rows
                             if float(r[2]) == lv and r[3] == n and r[7] == label])
        return np.array([r[6] for r in self.rows if float(r[2]) == lv and r[3] == n])

    def summary_by_estimator(self) -> list:
        """Per (estimator, level, n): ``dict(estimator, level, n, mean, sd, se, count)``.

        For a comparison figure, in config order; for an ordinary figure the
        one estimator's label and :meth:`summary`'s numbers.
        """
        cfg = self.config
        return [dict(estimator=est.label, level=level, n=n,
                     **cell_stats(self.f_values(level, n,
                                                est.label if cfg.variants else None)))
                for est in cfg.estimators for level in cfg.judge.levels
                for n in cfg.trajectories.counts]

    def summary(self) -> list:
        """Per (level, n): ``dict(level, n, mean, sd, se, count)`` in config order.

        A cell without runs has ``count = 0`` and NaN statistics.
        """
        return [dict(level=level, n=n, **cell_stats(self.f_values(level, n)))
                for level in self.config.judge.levels for n in self.config.trajectories.counts]


def _sort_rows(config, rows):
    lv = {float(l): i for i, l in enumerate(config.judge.levels)}
    nn = {n: i for i, n in enumerate(config.trajectories.counts)}
    ee = {e.label: i for i, e in enumerate(config.variants)}
    if config.variants:
        return sorted(rows, key=lambda r: (ee[r[7]], lv[float(r[2])], nn[r[3]], r[4]))
    return sorted(rows, key=lambda r: (lv[float(r[2])], nn[r[3]], r[4]))


def run(config: ExperimentConfig, context: ExperimentContext | None = None, *,
        jobs: int = 1, backend: str = "loky", scheduler=None, progress=None,
        terrain=None) -> ExperimentResult:
    """Run every trial of a figure config and collect its rows.

    Parameters
    ----------
    config : ExperimentConfig
    context : ExperimentContext, optional
        Prebuilt context (e.g. your own MDP); built from the config's terrain
        (:func:`~dmirl.experiments.context.build_context`) when omitted.
    jobs : int
        Worker processes for ``backend="loky"`` (1 = in this process, -1 =
        all cores), or local workers when ``backend="dask"`` and no
        ``scheduler`` is given.
    backend : {"loky", "dask"}
        ``"dask"`` runs the trials on a dask.distributed cluster (the
        optional ``dask`` extra).
    scheduler : str or distributed.Client, optional
        Address of an existing Dask scheduler (or a connected client).
    progress : bool or None
        Show a progress bar over runs; None = only when stderr is a terminal.
    terrain : object, optional
        A loaded terrain to build the context from.

    Returns
    -------
    ExperimentResult
        Its rows do not depend on ``jobs`` or ``backend``.
    """
    check_backend(backend)
    check_jobs(jobs)
    t0 = time.perf_counter()
    ctx = build_context(config, terrain) if context is None else context
    for est in config.estimators:  # once here, not in every worker
        if est.feature_scale is not None:
            context_feature_scale(ctx, est.feature_scale, est.scale_states)
    inputs = _Inputs(config, ctx)
    results = run_trials(_trial_task, [(inputs, t) for t in range(config.trials.count)],
                         jobs=jobs, backend=backend, scheduler=scheduler, progress=progress,
                         desc=config.figure, units=config.n_runs // config.trials.count)
    rows, failed = [], 0
    for res, n_failed in results:
        rows.extend(res)
        failed += n_failed
    info = dict(backend=backend, jobs=jobs, context=ctx.description,
                fits_not_converged=failed)
    return ExperimentResult(config, _sort_rows(config, rows), dict(ctx.baselines),
                            time.perf_counter() - t0, info)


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


# ---------------------------------------------------------------------------
# tables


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
            s = cell_stats(f)
            row.update(mean=s["mean"], se=s["se"], met=bool(t.met(s["mean"])))
        out.append(row)
    return out


_BASELINE_NAMES = {
    "floor": "floor: uniform-random policy",
    "roof": "roof: best linear-in-features reward (least squares on the evaluation states)",
    "roof_transfer": "roof: best linear-in-features reward fitted on the demonstration "
                     "half, applied to the evaluation half",
}


def markdown_report(result: ExperimentResult, command: str | None = None) -> str:
    """The ``FIG.md`` text: baselines, the paper's numbers beside ours, the full table."""
    cfg = result.config
    cond = cfg.judge.condition
    sym = "η" if cond == "eta" else "bins"
    doc = Report(f"{cfg.figure}: {cfg.title}")
    doc.text(f"- Terrain: {result.info.get('context', cfg.terrain.name)}; "
             f"split: {cfg.terrain.split}; demonstrators: {cfg.trajectories.demonstrators}; "
             f"trajectory length {cfg.trajectories.length}")
    not_converged = result.info.get("fits_not_converged", 0)
    if cfg.variants:
        doc.text(f"- Estimators (one line each, all fitted to the same trajectories and "
                 f"scores): {len(cfg.variants)}, listed below; penalised fits that "
                 f"stopped above their duality-gap tolerance: {not_converged} of "
                 f"{len(result.rows)}")
    else:
        lasso = (f", duality-gap tol {cfg.estimator.tol:g}, at most "
                 f"{cfg.estimator.max_iter} working-set iterations; fits that stopped "
                 f"above the tolerance: {not_converged} of {len(result.rows)}"
                 if cfg.estimator.method == "lasso" else "")
        doc.text(f"- Estimator: DM-IRL `{cfg.estimator.label}`{lasso}")
    doc.text(f"- Trials: {cfg.trials.count} (base seed {cfg.trials.seed}); "
             f"wall time {result.wall_time:.1f} s "
             f"({result.info.get('backend', '?')}, jobs = {result.info.get('jobs', '?')})")
    if command:
        doc.text(f"- Command: `{command}`")
    doc.text("")
    doc.table(["baseline", "f"], [[_BASELINE_NAMES.get(k, k), f"{v:.3f}"]
                                  for k, v in result.baselines.items()],
              caption='Floor and roof (docs/design.md, "The learning score"):')
    if cfg.variants:
        cells = [(lv, n) for lv in cfg.judge.levels for n in cfg.trajectories.counts]
        by: dict[tuple, dict] = {(s["estimator"], s["level"], s["n"]): s
                                 for s in result.summary_by_estimator()}
        doc.table(["estimator"] + [f"{sym} = {level_label(cond, lv, short=True)}, n = {n}"
                                   for lv, n in cells],
                  [[est.label] + [mean_se(by[(est.label, lv, n)]["mean"],
                                          by[(est.label, lv, n)]["se"]) for lv, n in cells]
                   for est in cfg.variants],
                  caption="Mean f ± standard error (trials) by estimator, on the same "
                          "trajectories and scores:")
        return str(doc)
    targets = target_rows(result)
    if targets:
        doc.table([sym, "n", "paper", "ours: mean f ± s.e. (trials)", "met",
                   "paper's statement"],
                  [[level_label(cond, r["level"], short=True), r["n"],
                    f"{r['relation']} {r['paper']:.2f}",
                    "not run" if r["mean"] is None
                    else f"{mean_se(r['mean'], r['se'])} ({r['count']})",
                    "" if r["met"] is None else ("yes" if r["met"] else "**no**"),
                    r["statement"]] for r in targets],
                  caption="The paper's numbers beside ours:")
    summ = result.summary()
    if cfg.x == "level":
        doc.table(["bins", "mean f", "s.d.", "s.e.", "trials"],
                  [[level_label(cond, s["level"], short=True), f"{s['mean']:.3f}",
                    f"{s['sd']:.3f}", f"{s['se']:.3f}", s["count"]] for s in summ],
                  caption=f"Mean f against the number of bins "
                          f"({cfg.trajectories.counts[0]} trajectories):")
    else:
        levels = cfg.judge.levels
        by = {(s["level"], s["n"]): s for s in summ}
        doc.table(["n"] + [f"{sym} = {level_label(cond, l, short=True)}" for l in levels],
                  [[n] + [mean_se(by[(l, n)]["mean"], by[(l, n)]["se"]) for l in levels]
                   for n in cfg.trajectories.counts],
                  caption=f"Mean f ± standard error by number of trajectories "
                          f"(columns: {sym}):")
    return str(doc)


# ---------------------------------------------------------------------------
# plots

_BARS = dict(marker="o", markersize=3, capsize=2, linewidth=1.2)


def plot_result(result, path=None):
    """Draw a figure's mean f against trajectories (or against bins for Fig. 1b).

    Parameters
    ----------
    result : ExperimentResult
    path : str or Path, optional
        Write a PNG there.

    Returns
    -------
    matplotlib.figure.Figure
        ``x = "n_trajectories"``: one line per level, standard-error bars.
        ``x = "level"``: mean f against the number of bins with a shaded
        1-s.d. band (``band = "sd"``) or s.e. bars.
    """
    cfg = result.config
    summ = result.summary()
    err = "se" if cfg.band == "se" else "sd"
    if cfg.x == "n_trajectories":
        curves = []
        for level in cfg.judge.levels:
            pts = [s for s in summ if s["level"] == level]
            curves.append(Curve(np.array([s["n"] for s in pts]),
                                np.array([s["mean"] for s in pts]),
                                np.array([s[err] for s in pts]),
                                level_label(cfg.judge.condition, level), style=_BARS))
        xlabel = "number of trajectories scored"
    else:
        err = "sd" if cfg.band == "sd" else "se"
        curves = [Curve(np.array([float(s["level"]) for s in summ]),
                        np.array([s["mean"] for s in summ]),
                        np.array([s[err] for s in summ]), "mean f", kind="band",
                        style=dict(color="C3", marker="o", markersize=3),
                        band=dict(alpha=0.25, label="±1 s.d." if cfg.band == "sd"
                                  else "±1 s.e."), top=1.0)]
        xlabel = "number of bins" if cfg.judge.condition == "bins" else "η"
    panel = Panel(curves, baseline_rules(result.baselines),
                  title=f"{cfg.title or cfg.figure} ({cfg.trials.count} trials)",
                  title_size=10, xlabel=xlabel, ylabel="learning score f(ŵ)", legend=7)
    return draw([panel], path)


def plot_comparison(result, path=None):
    """A comparison figure: mean f against trajectories, one line per estimator.

    One panel per judge level; every estimator was fitted to the same
    trajectories and scores (``config.variants``).

    Parameters
    ----------
    result : ExperimentResult
        Of a config with ``[[variants]]``.
    path : str or Path, optional
        Write a PNG there.

    Returns
    -------
    matplotlib.figure.Figure
    """
    cfg = result.config
    levels = cfg.judge.levels
    summ = result.summary_by_estimator()
    err = "se" if cfg.band == "se" else "sd"
    styles = ["-", "--", "-.", ":"]
    panels = []
    for i, level in enumerate(levels):
        curves = []
        for j, est in enumerate(cfg.variants):
            pts = [s for s in summ if s["estimator"] == est.label and s["level"] == level]
            n = np.array([s["n"] for s in pts])
            curves.append(Curve(n + 0.15 * (j - len(cfg.variants) / 2),
                                np.array([s["mean"] for s in pts]),
                                np.array([s[err] for s in pts]), est.label,
                                style=dict(_BARS, linestyle=styles[(j // 10) % len(styles)],
                                           color=f"C{j % 10}")))
        panels.append(Panel(curves, baseline_rules(result.baselines),
                            title=f"{cfg.title or cfg.figure}: "
                                  f"{level_label(cfg.judge.condition, level)}"
                                  f" ({cfg.trials.count} trials)",
                            xlabel="number of trajectories scored",
                            ylabel="learning score f(ŵ)", legend=6 if i == 0 else None))
    return draw(panels, path, figsize=(5.2 * len(levels), 5.2))


def plot_f_histogram(result, cells, path=None, bins=20):
    """Histograms of f over trials at chosen (level, n) cells (bimodality).

    Parameters
    ----------
    result : ExperimentResult
    cells : sequence of (level, n_trajectories)
    path : str or Path, optional
    bins : int
    """
    cfg = result.config
    panels = []
    for i, (level, n) in enumerate(cells):
        f = result.f_values(level, n)
        rules = [Rule(value, dict(color="0.3", linestyle=":" if name == "floor" else "--",
                                  linewidth=1), vertical=True)
                 for name, value in result.baselines.items()]
        panels.append(Panel([], rules, histogram=(f, np.linspace(0, 1, bins + 1)),
                            title=f"{cfg.figure}: {level_label(cfg.judge.condition, level)}, "
                                  f"n = {n} ({f.size} trials)",
                            title_size=8, xlabel="f(ŵ)", ylabel="trials" if i == 0 else "",
                            ylim=None, grid=False))
    return draw(panels, path, figsize=(3.2 * len(cells), 3.0))


# ---------------------------------------------------------------------------
# outputs


def output_files(result: ExperimentResult, command: str | None = None,
                 plot: bool = True) -> dict:
    """The files of a figure: ``{key: (name, write)}`` for ``csv``, ``md``, ``json``, ``png``."""
    cfg = result.config
    fig = cfg.figure
    meta = dict(figure=fig, title=cfg.title, baselines=result.baselines,
                wall_time_s=result.wall_time, info=result.info,
                trials=cfg.trials.count, seed=cfg.trials.seed,
                terrain=cfg.terrain.name, features=cfg.terrain.features,
                gamma=cfg.terrain.gamma, length=cfg.trajectories.length,
                targets=target_rows(result), **environment())
    files = {"csv": (f"{fig}.csv", result.to_csv),
             "md": (f"{fig}.md", text_writer(markdown_report(result, command))),
             "json": (f"{fig}.json", json_writer(meta))}
    if plot:
        draw_png = plot_comparison if cfg.variants else plot_result
        files["png"] = (f"{fig}.png", lambda path: draw_png(result, path))
    return files


def write_outputs(result: ExperimentResult, out_dir, command: str | None = None,
                  plot: bool = True) -> dict:
    """Write ``FIG.csv``, ``FIG.png``, ``FIG.md`` and ``FIG.json`` into ``out_dir``.

    Returns
    -------
    dict mapping "csv", "md", "json" (and "png") to the paths written.
    """
    return write_files(out_dir, output_files(result, command, plot))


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
    out = Path(out_dir)
    rows = read_csv(out / f"{figure}.csv")
    meta = json.loads((out / f"{figure}.json").read_text(encoding="utf-8"))
    if config is None:
        cfg = load_config(figure)
        levels = tuple(dict.fromkeys(r[2] for r in rows))
        counts = tuple(sorted({r[3] for r in rows}))
        config = cfg.replace(
            judge=dataclasses.replace(cfg.judge, levels=levels),
            trajectories=dataclasses.replace(cfg.trajectories, counts=counts),
            trials=TrialConfig(count=len({r[4] for r in rows}), seed=meta.get("seed", 0)),
            terrain=dataclasses.replace(cfg.terrain, name=meta.get("terrain", cfg.terrain.name)))
    return ExperimentResult(config, rows, meta.get("baselines", {}), meta.get("wall_time_s", 0.0),
                            meta.get("info", {}))
