"""The benchmark of learning from ratings (``dmirl bench``; docs/benchmark.md).

:mod:`.tasks` builds the seven tasks, :mod:`.core` runs the fits,
:mod:`.summary` turns the rows into intervals, paired differences,
queries-to-threshold and the item targets, :mod:`.plots` draws the figures.
"""

from .core import DMIRL_VARIANTS, METHODS, PANELS, RATERS, BenchConfig, run_bench, run_trial
from .summary import (
    bootstrap_ci,
    paired_differences,
    queries_to_threshold,
    summary_table,
    targets,
    threshold_rows,
)
from .tasks import TASKS, BenchTask, make_task, span_basis

__all__ = ["BenchConfig", "BenchTask", "DMIRL_VARIANTS", "METHODS", "PANELS", "RATERS", "TASKS",
           "bootstrap_ci", "make_task", "paired_differences", "queries_to_threshold",
           "run_bench", "run_trial", "span_basis", "summary_table", "targets",
           "threshold_rows"]
