"""Threads of the compiled solver: how many, and how a batch of rewards is spread over them.

The columns of a batch are independent (each reward has its own policy) and
the compiled kernels release the GIL, so a batch runs in threads. The answer
is bit-identical whatever the number of threads. ``DMIRL_SOLVER_THREADS``
sets the number; worker processes of a pool take their share of the cores
(:func:`worker_solver_threads`, :func:`call_with_solver_threads`).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

_T = TypeVar("_T")

__all__ = ["THREAD_MIN_WORK", "call_with_solver_threads", "over_columns", "solver_threads",
           "worker_solver_threads"]

#: Below this many states times rewards a batch runs in the calling thread.
THREAD_MIN_WORK = 50_000


def solver_threads() -> int:
    """Threads for a batch of rewards.

    ``DMIRL_SOLVER_THREADS`` if set; otherwise the usable cores, capped by
    ``OMP_NUM_THREADS`` when that is set (the usual knob for a process's
    thread budget on shared machines). The experiment runners give each of
    their ``--jobs`` worker processes its share of the cores
    (:func:`call_with_solver_threads`), so 2 jobs on 2 cores run 2 threads, not 4.
    """
    env = os.environ.get("DMIRL_SOLVER_THREADS", "").strip()
    if env:
        try:
            value = int(env)
        except ValueError:
            raise ValueError(f"DMIRL_SOLVER_THREADS: expected a positive integer, "
                             f"got {env!r}") from None
        if value < 1:
            raise ValueError(f"DMIRL_SOLVER_THREADS: expected a positive integer, "
                             f"got {env!r}")
        return value
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    omp = os.environ.get("OMP_NUM_THREADS", "").strip()
    if omp.isdigit() and int(omp) >= 1:
        cores = min(cores, int(omp))
    return cores


def worker_solver_threads(jobs: int) -> int:
    """A worker's share of the solver threads when ``jobs`` processes share the cores.

    ``jobs`` as joblib counts it: ``-1`` is one process per core, ``-2`` all but one.
    """
    total = solver_threads()
    jobs = int(jobs)
    if jobs < 0:
        jobs = max(1, total + 1 + jobs)
    return max(1, total // max(1, jobs))


def call_with_solver_threads(threads: int, fn: Callable[..., _T], *args: Any,
                             **kwargs: Any) -> _T:
    """Call ``fn(*args, **kwargs)`` with ``DMIRL_SOLVER_THREADS=threads`` (for workers).

    Meant for a worker process of a pool (joblib's loky workers run one task at
    a time and are dmirl's own), so the setting is left in place for the
    worker's next task.
    """
    os.environ["DMIRL_SOLVER_THREADS"] = str(int(threads))
    return fn(*args, **kwargs)


def over_columns(run: Callable[[int, int], object], n: int, S: int) -> None:
    """``run(lo, hi)`` on contiguous column ranges of a batch of n columns, in threads when it pays.

    Up to :func:`solver_threads` threads, none below :data:`THREAD_MIN_WORK`
    states times columns; on c cores a batch of n rewards then takes about
    ceil(n / c) single solves. A fresh pool per call: no threads outlive it
    (safe across fork), and its start is noise at the sizes where it is used.
    """
    workers = min(n, solver_threads())
    if workers <= 1 or n * S < THREAD_MIN_WORK:
        run(0, n)
        return
    from concurrent.futures import ThreadPoolExecutor

    bounds = np.linspace(0, n, workers + 1).round().astype(int)
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(run, int(lo), int(hi))
                   for lo, hi in zip(bounds[:-1], bounds[1:]) if hi > lo]
        for f in futures:
            f.result()
