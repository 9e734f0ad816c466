"""The runner core: every protocol's trials, here, on loky workers or on a Dask cluster.

A protocol (:mod:`dmirl.experiments.protocols`) says what one trial does, as a
function ``task(inputs, trial)`` of an immutable ``inputs`` object (its config
and context) and a trial number; :func:`run_trials` runs a list of such
``(inputs, trial)`` pairs and returns the tasks' results in list order.
Trials are seeded from the config alone (:mod:`dmirl.experiments.seeding`),
so the results do not depend on ``jobs`` or the backend: a trial is computed
the same way wherever it runs.

* ``jobs = 1``: in this process, one after another;
* ``backend = "loky"``: ``jobs`` joblib worker processes (``-1``: all cores),
  each running its solvers with :func:`dmirl.mdp.worker_solver_threads`
  threads so that the workers do not oversubscribe the cores; joblib
  memory-maps the large feature arrays to the workers;
* ``backend = "dask"``: a dask.distributed cluster (the optional ``dask``
  extra); every distinct ``inputs`` is scattered to all workers once.

``blas_threads`` caps the BLAS threads of every trial, wherever it runs: a
protocol of many small dense solves gains nothing from BLAS threads, which
only contend with the other workers.
"""

from __future__ import annotations

import importlib
import warnings
from collections.abc import Callable, Sequence

__all__ = ["BACKENDS", "check_backend", "check_jobs", "run_trials"]

#: The backends :func:`run_trials` knows.
BACKENDS = ("loky", "dask")


def check_jobs(jobs) -> int:
    """``jobs`` if it is a positive integer or -1 (all cores), else a ValueError."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs == 0 or jobs < -1:
        raise ValueError(f"jobs: must be a positive integer or -1, got {jobs!r}")
    return jobs


def check_backend(backend) -> str:
    """``backend`` if it is one of :data:`BACKENDS`, else a ValueError."""
    if backend not in BACKENDS:
        raise ValueError(f"backend: must be 'loky' or 'dask', got {backend!r}")
    return backend


def _progress(total: int, desc: str, enabled):
    from tqdm.auto import tqdm
    # disable=None: tqdm shows the bar only when stderr is a terminal.
    return tqdm(total=total, desc=desc, unit="run",
                disable=None if enabled is None else not enabled, leave=False)


def _call(task, inputs, trial, blas_threads):
    if blas_threads is None:
        return task(inputs, trial)
    from threadpoolctl import threadpool_limits

    with threadpool_limits(blas_threads):
        return task(inputs, trial)


def run_trials(task: Callable, work: Sequence, *, jobs: int = 1, backend: str = "loky",
               scheduler=None, progress=False, desc: str = "", units: int = 1,
               blas_threads: int | None = None) -> list:
    """Run ``task(inputs, trial)`` for every ``(inputs, trial)`` of ``work``.

    Parameters
    ----------
    task : callable
        A module-level function (the workers import it by name).
    work : sequence of (inputs, int)
        ``inputs`` holds what the trial needs (picklable; large arrays are
        memory-mapped or scattered once).
    jobs : int
        Worker processes for ``backend="loky"`` (1 = in this process, -1 =
        all cores), or local workers when ``backend="dask"`` and no
        ``scheduler`` is given.
    backend : {"loky", "dask"}
    scheduler : str or distributed.Client, optional
        Address of an existing Dask scheduler (or a connected client).
    progress : bool or None
        Show a progress bar; None = only when stderr is a terminal.
    desc : str
        The bar's label.
    units : int
        Units (runs) the bar advances per task.
    blas_threads : int, optional
        Run every task under ``threadpoolctl.threadpool_limits(blas_threads)``.

    Returns
    -------
    list
        ``task``'s results, in the order of ``work``.
    """
    check_backend(backend)
    check_jobs(jobs)
    work = list(work)
    bar = _progress(len(work) * units, desc, progress)
    try:
        if backend == "dask":
            return _run_dask(task, work, jobs, scheduler, blas_threads,
                             lambda: bar.update(units))
        if jobs == 1:
            results = []
            for inputs, trial in work:
                results.append(_call(task, inputs, trial, blas_threads))
                bar.update(units)
            return results
        from joblib import Parallel, delayed

        from ..mdp import call_with_solver_threads, worker_solver_threads
        threads = worker_solver_threads(jobs)
        par = Parallel(n_jobs=jobs, backend="loky", return_as="generator")
        results = []
        for res in par(delayed(call_with_solver_threads)(threads, _call, task, inputs, trial,
                                                         blas_threads)
                       for inputs, trial in work):
            results.append(res)
            bar.update(units)
        return results
    finally:
        bar.close()


def _run_dask(task, work, jobs, scheduler, blas_threads, tick: Callable) -> list:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ModuleNotFoundError as exc:  # pragma: no cover - optional extra
        raise ModuleNotFoundError("backend 'dask' needs the optional extra: "
                                  "pip install 'dmirl[dask]'") from exc
    own_cluster = None
    if scheduler is None:
        own_cluster = LocalCluster(n_workers=max(jobs, 1), threads_per_worker=1,
                                   processes=True, dashboard_address=None)
        client = Client(own_cluster)
    elif isinstance(scheduler, str):
        client = Client(scheduler)
    else:
        client = scheduler
    try:
        scattered = {}
        for inputs, _ in work:
            if id(inputs) not in scattered:
                scattered[id(inputs)] = client.scatter(inputs, broadcast=True)
        futures = client.map(_call, [task] * len(work),
                             [scattered[id(inputs)] for inputs, _ in work],
                             [trial for _, trial in work], [blas_threads] * len(work),
                             pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        results = [None] * len(work)
        for fut in as_completed(futures):
            results[index[fut.key]] = fut.result()
            tick()
        return results
    finally:
        if client is not scheduler:
            client.close()
        if own_cluster is not None:
            own_cluster.close()


# Names this module held before the protocols were split out: kept for one release.
_MOVED = {
    "CSV_COLUMNS": "dmirl.experiments.protocols.figures",
    "COMPARISON_CSV_COLUMNS": "dmirl.experiments.protocols.figures",
    "ExperimentResult": "dmirl.experiments.protocols.figures",
    "run": "dmirl.experiments.protocols.figures",
    "run_trial": "dmirl.experiments.protocols.figures",
    "trial_seed": "dmirl.experiments.seeding",
    "Demonstrator": "dmirl.experiments.context",
    "ExperimentContext": "dmirl.experiments.context",
    "build_context": "dmirl.experiments.context",
    "compute_baselines": "dmirl.experiments.context",
    "context_feature_scale": "dmirl.experiments.context",
    "load_terrain": "dmirl.experiments.context",
}


def __getattr__(name):
    if name in _MOVED:
        warnings.warn(f"dmirl.experiments.runner.{name} is deprecated; use "
                      f"{_MOVED[name]}.{name}",
                      DeprecationWarning, stacklevel=2)
        return getattr(importlib.import_module(_MOVED[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
