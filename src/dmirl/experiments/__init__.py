"""Reproduce the paper's experiments: figure configs (data) and one runner.

* :mod:`~dmirl.experiments.config` — :class:`ExperimentConfig` frozen
  dataclasses read from TOML (:func:`load_config`, :func:`available_figures`);
* :mod:`~dmirl.experiments.runner` — :func:`run` executes any config
  (trials in parallel with joblib/loky or on a Dask cluster), seeded from the
  config alone;
* :mod:`~dmirl.experiments.plotting` and :mod:`~dmirl.experiments.report` —
  ``FIG.png`` and ``FIG.md`` (our numbers beside the paper's).

Example
-------
>>> from dmirl.experiments import load_config, run, write_outputs
>>> cfg = load_config("fig1c").quick_version()          # doctest: +SKIP
>>> result = run(cfg, jobs=2)                            # doctest: +SKIP
>>> write_outputs(result, "out/")                        # doctest: +SKIP
"""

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
from .report import load_result, read_csv, write_outputs
from .runner import (
    COMPARISON_CSV_COLUMNS,
    CSV_COLUMNS,
    Demonstrator,
    ExperimentContext,
    ExperimentResult,
    build_context,
    compute_baselines,
    run,
    run_trial,
    trial_seed,
)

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
    "parse_config",
    "read_csv",
    "run",
    "run_trial",
    "trial_seed",
    "write_outputs",
]
