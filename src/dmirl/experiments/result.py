"""The result of a protocol's run: one row per run, the baselines, timing, the CSV.

Every protocol's result is a :class:`Result`: its ``rows`` are tuples in the
order of its :attr:`~Result.columns`, and :meth:`Result.to_csv` writes them
the same way for all protocols (comma-separated, ``\\n`` line ends, floats as
``repr``, text quoted only where it holds a comma, a quote or a newline). A
protocol says how one row becomes CSV fields (:meth:`Result.csv_fields`).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

__all__ = ["Result", "cell_stats", "csv_field", "write_csv"]


def csv_field(value) -> str:
    """One CSV field: text quoted where needed, integers as such, floats by ``repr``."""
    if isinstance(value, str):
        if any(c in value for c in ',"\n'):
            return '"' + value.replace('"', '""') + '"'
        return value
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        return repr(float(value))
    return str(value)


def write_csv(path, columns, rows) -> None:
    """Write a header of ``columns`` and one line per row of already formatted fields."""
    lines = [",".join(columns)]
    lines += [",".join(fields) for fields in rows]
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write("\n".join(lines) + "\n")


def cell_stats(values) -> dict:
    """``dict(mean, sd, se, count)`` of the trials of one cell.

    The sample standard deviation (``ddof = 1``; 0 for one trial) and its
    standard error; NaN statistics for an empty cell.
    """
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return dict(mean=math.nan, sd=math.nan, se=math.nan, count=0)
    sd = float(x.std(ddof=1)) if x.size > 1 else 0.0
    return dict(mean=float(x.mean()), sd=sd, se=sd / math.sqrt(x.size), count=int(x.size))


@dataclass(frozen=True, eq=False)
class Result:
    """Rows of a protocol's run plus its baselines and timing.

    Attributes
    ----------
    config : object
        The frozen config that was run.
    rows : list of tuples
        One per run, in the order of :attr:`columns`.
    baselines : dict
        Floor and roof (docs/design.md, "The learning score") of the run.
    wall_time : float
        Seconds spent running (context building included).
    info : dict
        Jobs, backend, context description, counters.
    """

    config: object
    rows: list
    baselines: dict
    wall_time: float = 0.0
    info: dict = field(default_factory=dict)

    #: The CSV's header (a protocol's class attribute).
    columns: ClassVar[tuple] = ()

    def csv_columns(self) -> tuple:
        """The header of :meth:`to_csv` (:attr:`columns` unless a protocol adds some)."""
        return self.columns

    def csv_fields(self, row) -> list:
        """The CSV fields of one row (:func:`csv_field` of each value by default)."""
        return [csv_field(x) for x in row]

    def to_csv(self, path) -> None:
        """Write the rows under :meth:`csv_columns` (one line per row)."""
        write_csv(path, self.csv_columns(), (self.csv_fields(r) for r in self.rows))
