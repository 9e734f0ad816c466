"""Reproduce the paper's experiments: configs (data), protocols and one runner.

The framework, one module per concept:

* :mod:`~dmirl.experiments.config` -- TOML read into frozen dataclasses
  (:func:`load_config`, :func:`available_figures`, and the loader every
  protocol's config goes through);
* :mod:`~dmirl.experiments.seeding` -- the seeds of every trial, from the
  config alone;
* :mod:`~dmirl.experiments.context` -- what trials run on (MDPs, rewards,
  features, demonstrators) and the trajectories and judge's scores they share;
* :mod:`~dmirl.experiments.runner` -- the trial loop (this process, joblib/loky
  workers, or a Dask cluster);
* :mod:`~dmirl.experiments.result`, :mod:`~dmirl.experiments.report`,
  :mod:`~dmirl.experiments.plotting`, :mod:`~dmirl.experiments.output` -- the
  rows and their CSV, the Markdown tables, the plots, the files.

The protocols (:mod:`dmirl.experiments.protocols`) say what a trial does and
which tables and plots it produces: ``figures`` (the paper's figures,
``dmirl reproduce``), ``method_comparison`` (``dmirl compare``) and
``active_selection`` (``dmirl reproduce active``).

Example
-------
>>> from dmirl.experiments import load_config, run, write_outputs
>>> cfg = load_config("fig1c").quick_version()          # doctest: +SKIP
>>> result = run(cfg, jobs=2)                            # doctest: +SKIP
>>> write_outputs(result, "out/")                        # doctest: +SKIP
"""

import importlib as _importlib
import warnings as _warnings

from .config import (
    ConfigError,
    EstimatorConfig,
    ExperimentConfig,
    JudgeConfig,
    PaperTarget,
    TerrainConfig,
    TrajectoryConfig,
    TrialConfig,
    available_figures,
    load_config,
    parse_config,
)
from .context import (
    Demonstrator,
    ExperimentContext,
    build_context,
    compute_baselines,
    load_terrain,
)
from .protocols.figures import (
    COMPARISON_CSV_COLUMNS,
    CSV_COLUMNS,
    ExperimentResult,
    load_result,
    read_csv,
    run,
    run_trial,
    write_outputs,
)
from .seeding import trial_seed

__all__ = [
    "COMPARISON_CSV_COLUMNS",
    "CSV_COLUMNS",
    "ConfigError",
    "Demonstrator",
    "EstimatorConfig",
    "ExperimentConfig",
    "ExperimentContext",
    "ExperimentResult",
    "JudgeConfig",
    "PaperTarget",
    "TerrainConfig",
    "TrajectoryConfig",
    "TrialConfig",
    "available_figures",
    "build_context",
    "compute_baselines",
    "load_config",
    "load_result",
    "load_terrain",
    "parse_config",
    "read_csv",
    "run",
    "run_trial",
    "trial_seed",
    "write_outputs",
]

# Protocol modules under their names before they moved: kept for one release.
_MOVED_MODULES = {
    "compare": "dmirl.experiments.protocols.method_comparison",
    "active": "dmirl.experiments.protocols.active_selection",
}


def __getattr__(name):
    if name in _MOVED_MODULES:
        _warnings.warn(f"dmirl.experiments.{name} is deprecated; use {_MOVED_MODULES[name]}",
                       DeprecationWarning, stacklevel=2)
        return _importlib.import_module(_MOVED_MODULES[name])
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
