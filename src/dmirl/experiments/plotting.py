"""Figures of a sweep: the paper's plots re-drawn from an :class:`ExperimentResult`.

Matplotlib with the non-interactive Agg canvas (no display needed). Every
figure shows the floor (uniform-random policy) and the roof (best
linear-in-features reward) as horizontal lines (SPEC §7).
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_comparison", "plot_f_histogram", "plot_result"]


def _figure(figsize=(6.4, 4.4)):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=figsize, dpi=110)
    FigureCanvasAgg(fig)
    return fig


_BASELINE_STYLE = {
    "floor": dict(color="0.45", linestyle=":", label="floor: uniform-random policy"),
    "roof": dict(color="0.2", linestyle="--", label="roof: best linear reward"),
    "roof_transfer": dict(color="0.55", linestyle="-.",
                          label="roof: best linear reward fitted on the left half"),
}


def _level_label(condition, level):
    return f"η = {float(level):g}" if condition == "eta" else f"{int(level)} bins"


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
    fig = _figure()
    ax = fig.add_subplot(1, 1, 1)
    if cfg.x == "n_trajectories":
        for level in cfg.judge.levels:
            pts = [s for s in summ if s["level"] == level]
            n = np.array([s["n"] for s in pts])
            mean = np.array([s["mean"] for s in pts])
            err = np.array([s["se" if cfg.band == "se" else "sd"] for s in pts])
            ax.errorbar(n, mean, yerr=err, marker="o", markersize=3, capsize=2,
                        linewidth=1.2, label=_level_label(cfg.judge.condition, level))
        ax.set_xlabel("number of trajectories scored")
    else:
        x = np.array([float(s["level"]) for s in summ])
        mean = np.array([s["mean"] for s in summ])
        err = np.array([s["sd" if cfg.band == "sd" else "se"] for s in summ])
        ax.plot(x, mean, color="C3", marker="o", markersize=3, label="mean f")
        ax.fill_between(x, mean - err, np.minimum(mean + err, 1.0), color="C3", alpha=0.25,
                        label="±1 s.d." if cfg.band == "sd" else "±1 s.e.")
        ax.set_xlabel("number of bins" if cfg.judge.condition == "bins" else "η")
    for name, value in result.baselines.items():
        style = _BASELINE_STYLE.get(name, dict(color="0.6", linestyle=":", label=name))
        ax.axhline(value, linewidth=1.0, **{k: v for k, v in style.items() if k != "label"},
                   label=f"{style['label']} ({value:.2f})")
    ax.set_ylabel("learning score f(ŵ)")
    ax.set_ylim(0.0, 1.02)
    ax.grid(True, alpha=0.3)
    trials = cfg.trials.count
    ax.set_title(f"{cfg.title or cfg.figure} ({trials} trials)", fontsize=10)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path)
    return fig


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
    fig = _figure(figsize=(5.2 * len(levels), 5.2))
    styles = ["-", "--", "-.", ":"]
    for i, level in enumerate(levels):
        ax = fig.add_subplot(1, len(levels), i + 1)
        for j, est in enumerate(cfg.variants):
            pts = [s for s in summ if s["estimator"] == est.label and s["level"] == level]
            n = np.array([s["n"] for s in pts])
            mean = np.array([s["mean"] for s in pts])
            err = np.array([s["se" if cfg.band == "se" else "sd"] for s in pts])
            ax.errorbar(n + 0.15 * (j - len(cfg.variants) / 2), mean, yerr=err, marker="o",
                        markersize=3, capsize=2, linewidth=1.2,
                        linestyle=styles[(j // 10) % len(styles)], color=f"C{j % 10}",
                        label=est.label)
        for name, value in result.baselines.items():
            style = _BASELINE_STYLE.get(name, dict(color="0.6", linestyle=":", label=name))
            ax.axhline(value, linewidth=1.0,
                       **{k: v for k, v in style.items() if k != "label"},
                       label=f"{style['label']} ({value:.2f})")
        ax.set_xlabel("number of trajectories scored")
        ax.set_ylabel("learning score f(ŵ)")
        ax.set_ylim(0.0, 1.02)
        ax.grid(True, alpha=0.3)
        ax.set_title(f"{cfg.title or cfg.figure}: {_level_label(cfg.judge.condition, level)}"
                     f" ({cfg.trials.count} trials)", fontsize=9)
        if i == 0:
            ax.legend(fontsize=6, loc="lower right")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path)
    return fig


def plot_f_histogram(result, cells, path=None, bins=20):
    """Histograms of f over trials at chosen (level, n) cells (bimodality, SPEC §7).

    Parameters
    ----------
    result : ExperimentResult
    cells : sequence of (level, n_trajectories)
    path : str or Path, optional
    bins : int
    """
    cfg = result.config
    fig = _figure(figsize=(3.2 * len(cells), 3.0))
    for i, (level, n) in enumerate(cells):
        ax = fig.add_subplot(1, len(cells), i + 1)
        f = result.f_values(level, n)
        ax.hist(f, bins=np.linspace(0, 1, bins + 1), color="C0", edgecolor="white")
        for name, value in result.baselines.items():
            ax.axvline(value, color="0.3", linestyle=":" if name == "floor" else "--",
                       linewidth=1)
        ax.set_title(f"{cfg.figure}: {_level_label(cfg.judge.condition, level)}, "
                     f"n = {n} ({f.size} trials)", fontsize=8)
        ax.set_xlabel("f(ŵ)")
        if i == 0:
            ax.set_ylabel("trials")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path)
    return fig
