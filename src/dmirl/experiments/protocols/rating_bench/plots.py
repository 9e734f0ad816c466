"""The benchmark's figures, on matplotlib's Agg canvas (no display needed).

* :func:`plot_regret_curves`: median regret against the budget, one panel per
  task, one line per method (the band: the seeds' interquartile range);
* :func:`plot_ranks`: every method's rank by mean regret on every task at one
  budget (1 = best), methods ordered by their mean rank.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import rankdata

__all__ = ["plot_ranks", "plot_regret_curves"]


def _figure(figsize):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=110)
    FigureCanvasAgg(fig)
    return fig


def plot_regret_curves(rows, path, raters="affine"):
    """Median regret 1 - f against the budget per task (``raters`` panel); writes ``path``."""
    sel = [r for r in rows if r["raters"] == raters]
    if not sel:
        raise ValueError(f"raters: no rows of panel {raters!r}")
    tasks = list(dict.fromkeys(r["task"] for r in sel))
    methods = list(dict.fromkeys(r["method"] for r in sel))
    ncols = min(4, len(tasks))
    nrows = -(-len(tasks) // ncols)
    fig = _figure((3.2 * ncols, 2.6 * nrows + 0.6))
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for ax, task in zip(axes, tasks):
        for i, m in enumerate(methods):
            pts: dict[int, list[float]] = {}
            for r in sel:
                if r["task"] == task and r["method"] == m:
                    pts.setdefault(r["budget"], []).append(r["regret"])
            b = np.array(sorted(pts))
            q = np.array([np.quantile(pts[x], [0.25, 0.5, 0.75]) for x in b])
            line, = ax.plot(b, q[:, 1], marker="o", ms=3, label=m, color=f"C{i}")
            ax.fill_between(b, q[:, 0], q[:, 2], color=line.get_color(), alpha=0.12)
        ax.set_xscale("log")
        ax.set_xticks(b, [str(x) for x in b])
        ax.minorticks_off()
        ax.set_title(task, fontsize=9)
        ax.set_xlabel("rated walks", fontsize=8)
        ax.set_ylabel("regret 1 - f", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.axhline(0.1, color="0.6", lw=0.6, ls=":")
        ax.axhline(0.05, color="0.6", lw=0.6, ls="--")
    for ax in axes[len(tasks):]:
        ax.set_visible(False)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(methods), fontsize=8)
    fig.suptitle(f"Median regret against budget ({raters} raters; band: quartiles over seeds)",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0.06, 1, 0.97))
    fig.savefig(path)
    return path


def rank_matrix(rows, budget=30, raters=None):
    """``(tasks, methods, ranks (n_tasks, n_methods))``: ranks by mean regret, ties averaged."""
    sel = [r for r in rows if r["budget"] == budget and (raters is None or r["raters"] == raters)]
    tasks = list(dict.fromkeys(r["task"] for r in sel))
    methods = list(dict.fromkeys(r["method"] for r in sel))
    mean = np.full((len(tasks), len(methods)), np.nan)
    for i, t in enumerate(tasks):
        for j, m in enumerate(methods):
            x = [r["regret"] for r in sel if r["task"] == t and r["method"] == m]
            mean[i, j] = np.mean(x)
    # ranks of the means rounded to 1e-4: a tie within that is a tie
    ranks = np.vstack([rankdata(np.round(row, 4)) for row in mean])
    return tasks, methods, ranks


def plot_ranks(rows, path, budget=30, raters=None):
    """Rank of every method on every task at ``budget`` (all panels pooled by default)."""
    tasks, methods, ranks = rank_matrix(rows, budget, raters)
    order = np.argsort(ranks.mean(0), kind="stable")
    fig = _figure((1.0 + 0.9 * len(methods), 3.6))
    ax = fig.subplots()
    rng = np.random.default_rng(0)
    for i, t in enumerate(tasks):
        x = np.arange(len(methods)) + rng.uniform(-0.15, 0.15)
        ax.plot(x, ranks[i, order], "o", ms=5, label=t, color=f"C{i}", alpha=0.8)
    ax.plot(np.arange(len(methods)), ranks.mean(0)[order], "k_", ms=22, mew=2,
            label="mean rank")
    ax.set_xticks(np.arange(len(methods)), [methods[j] for j in order], rotation=30,
                  fontsize=8)
    ax.set_ylabel("rank by mean regret (1 = best)", fontsize=8)
    ax.invert_yaxis()
    ax.set_title(f"Ranks across tasks at {budget} rated walks"
                 f" ({raters or 'all'} raters)", fontsize=9)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5))
    fig.tight_layout()
    fig.savefig(path)
    return path
