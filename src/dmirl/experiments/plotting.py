"""Plots of every protocol: panels of curves of f, drawn the same way for all.

A protocol says *what* it plots as data -- a list of :class:`Panel`, each
with its :class:`Curve` objects (mean f and its error bars or band) and its
reference lines (floor and roof, docs/design.md, "The learning score") --
and :func:`draw` draws them with matplotlib on the non-interactive Agg
canvas (no display needed).
"""

from __future__ import annotations

import importlib
import warnings
from dataclasses import dataclass, field

import numpy as np

__all__ = ["BASELINE_STYLE", "Curve", "Panel", "Rule", "baseline_rules", "draw"]

#: How the figures draw their baselines (label, colour, line style).
BASELINE_STYLE = {
    "floor": dict(color="0.45", linestyle=":", label="floor: uniform-random policy"),
    "roof": dict(color="0.2", linestyle="--", label="roof: best linear reward"),
    "roof_transfer": dict(color="0.55", linestyle="-.",
                          label="roof: best linear reward fitted on the left half"),
}


@dataclass
class Curve:
    """One line of a panel: ``y`` against ``x`` with an error ``err``.

    ``kind = "bars"``: error bars (:meth:`matplotlib.axes.Axes.errorbar`
    with ``style``); ``"band"``: a line (``style``) and a shaded band
    ``y +- err`` in its colour (``band``: ``fill_between`` keywords; ``top``
    clips the band from above).
    """

    x: np.ndarray
    y: np.ndarray
    err: np.ndarray | float | None = None
    label: str | None = None
    kind: str = "bars"
    style: dict = field(default_factory=dict)
    band: dict = field(default_factory=dict)
    top: float | None = None


@dataclass
class Rule:
    """A horizontal (or, with ``vertical``, vertical) reference line at ``value``."""

    value: float
    style: dict = field(default_factory=dict)
    vertical: bool = False


@dataclass
class Panel:
    """One axes: curves, reference lines, an optional histogram, labels, limits."""

    curves: list = field(default_factory=list)
    rules: list = field(default_factory=list)
    title: str = ""
    title_size: float = 9
    xlabel: str = ""
    ylabel: str = ""
    xscale: str | None = None
    ylim: tuple | None = (0.0, 1.02)
    grid: bool = True
    legend: float | None = None  # font size of a legend in the lower right, or none
    histogram: tuple | None = None  # (values, bin edges)


def baseline_rules(baselines: dict, styles=None, *, width: float = 1.0,
                   labelled: bool = True) -> list:
    """:class:`Rule` lines for a run's baselines, labelled ``"name (0.73)"``.

    ``styles`` maps a baseline's name to its colour, line style and label
    (:data:`BASELINE_STYLE` by default; unknown names get a grey dotted line).
    """
    styles = BASELINE_STYLE if styles is None else styles
    rules = []
    for name, value in baselines.items():
        style = dict(styles.get(name, dict(color="0.6", linestyle=":", label=name)))
        label = style.pop("label", name)
        if labelled:
            style["label"] = f"{label} ({value:.2f})"
        rules.append(Rule(value, dict(linewidth=width, **style)))
    return rules


def _draw_panel(ax, panel: Panel) -> None:
    if panel.histogram is not None:
        values, bins = panel.histogram
        ax.hist(values, bins=bins, color="C0", edgecolor="white")
    for c in panel.curves:
        if c.kind == "bars":
            ax.errorbar(c.x, c.y, yerr=c.err, label=c.label, **c.style)
            continue
        (line,) = ax.plot(c.x, c.y, label=c.label, **c.style)
        if c.err is not None:
            hi = c.y + c.err if c.top is None else np.minimum(c.y + c.err, c.top)
            ax.fill_between(c.x, c.y - c.err, hi, **{"color": line.get_color(), **c.band})
    for r in panel.rules:
        (ax.axvline if r.vertical else ax.axhline)(r.value, **r.style)
    if panel.xscale:
        ax.set_xscale(panel.xscale)
    if panel.xlabel:
        ax.set_xlabel(panel.xlabel)
    if panel.ylabel:
        ax.set_ylabel(panel.ylabel)
    if panel.ylim is not None:
        ax.set_ylim(*panel.ylim)
    if panel.grid:
        ax.grid(True, alpha=0.3)
    if panel.title:
        ax.set_title(panel.title, fontsize=panel.title_size)
    if panel.legend is not None:
        ax.legend(fontsize=panel.legend, loc="lower right")


def draw(panels, path=None, *, ncols: int | None = None, figsize=(6.4, 4.4), dpi: int = 110,
         suptitle: str | None = None, sharex: bool = False):
    """Draw ``panels`` in a grid (``ncols`` per row, all in one row by default).

    Parameters
    ----------
    panels : sequence of Panel
    path : str or Path, optional
        Write a PNG there.
    ncols : int, optional
    figsize : (float, float)
    dpi : int
    suptitle : str, optional
        A title over all panels (font size 10).
    sharex : bool
        Share the x axis between panels.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    panels = list(panels)
    ncols = ncols or len(panels)
    nrows = -(-len(panels) // ncols)
    fig = Figure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=sharex).ravel()
    for ax, panel in zip(axes, panels):
        _draw_panel(ax, panel)
    for ax in axes[len(panels):]:
        ax.remove()
    if suptitle:
        fig.suptitle(suptitle, fontsize=10)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path)
    return fig


# Names this module held before the protocols were split out: kept for one release.
_MOVED = ("plot_comparison", "plot_f_histogram", "plot_result")


def __getattr__(name):
    if name in _MOVED:
        new = "dmirl.experiments.protocols.figures"
        warnings.warn(f"dmirl.experiments.plotting.{name} is deprecated; use {new}.{name}",
                      DeprecationWarning, stacklevel=2)
        return getattr(importlib.import_module(new), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
