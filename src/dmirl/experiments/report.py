"""Markdown reports of every protocol: headings, text and tables, written one way.

A protocol says *what* its report holds (which tables, which numbers) by
filling a :class:`Report`; the formatting of levels, means and tables lives
here, so every ``*.md`` of ``dmirl reproduce`` and ``dmirl compare`` looks alike.
"""

from __future__ import annotations

import importlib
import warnings

__all__ = ["Report", "level_label", "mean_se", "table"]


def level_label(condition: str, level, *, short: bool = False) -> str:
    """A judge level for people: ``"η = 0.5"`` / ``"5 bins"`` (``short``: ``"0.5"`` / ``"5"``)."""
    if condition == "bins":
        return f"{int(level)}" if short else f"{int(level)} bins"
    return f"{float(level):g}" if short else f"η = {float(level):g}"


def mean_se(mean: float, se: float) -> str:
    """``"0.812 ± 0.013"``: a mean and its standard error, three decimals."""
    return f"{mean:.3f} ± {se:.3f}"


def table(header, rows) -> list:
    """The lines of a Markdown table: ``header`` cells, a rule, one line per row."""
    lines = ["| " + " | ".join(header) + " |", "|---|" + "---|" * (len(header) - 1)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return lines


class Report:
    """A Markdown document built line by line; ``str(report)`` is its text."""

    def __init__(self, title: str | None = None):
        self.lines: list = []
        if title is not None:
            self.heading(title)

    def heading(self, text: str, level: int = 1) -> Report:
        """``# text`` (``level`` hashes) and a blank line."""
        self.lines += ["#" * level + " " + text, ""]
        return self

    def text(self, *lines: str) -> Report:
        """Lines of text as they are (no blank line added)."""
        self.lines += list(lines)
        return self

    def paragraph(self, *lines: str) -> Report:
        """Lines of text and a blank line."""
        self.lines += [*lines, ""]
        return self

    def table(self, header, rows, caption: str | None = None) -> Report:
        """An optional caption line, the table of :func:`table`, and a blank line."""
        if caption is not None:
            self.lines += [caption, ""]
        self.lines += [*table(header, rows), ""]
        return self

    def __str__(self) -> str:
        return "\n".join(self.lines)


# Names this module held before the protocols were split out: kept for one release.
_MOVED = ("load_result", "markdown_report", "read_csv", "target_rows", "write_outputs")


def __getattr__(name):
    if name in _MOVED:
        new = "dmirl.experiments.protocols.figures"
        warnings.warn(f"dmirl.experiments.report.{name} is deprecated; use {new}.{name}",
                      DeprecationWarning, stacklevel=2)
        return getattr(importlib.import_module(new), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
