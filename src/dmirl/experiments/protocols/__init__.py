"""Protocols: what one trial does, and which tables, plots and files a run produces.

* :mod:`~dmirl.experiments.protocols.figures` -- the paper's figures and
  their companions (``dmirl reproduce FIGURE``);
* :mod:`~dmirl.experiments.protocols.method_comparison` -- DM-IRL against the
  baselines on the figures' trajectories and judges (``dmirl compare``);
* :mod:`~dmirl.experiments.protocols.active_selection` -- active choice of what
  to score against random choice (``dmirl reproduce active``).

A protocol module holds its config dataclass (read with
:func:`dmirl.experiments.config.read_toml`), a module-level trial function
``trial(inputs, trial) -> rows`` seeded by :mod:`dmirl.experiments.seeding`,
a ``run_*`` function that hands the trials to
:func:`dmirl.experiments.runner.run_trials`, a result class derived from
:class:`dmirl.experiments.result.Result`, and its report
(:class:`dmirl.experiments.report.Report`), plots
(:func:`dmirl.experiments.plotting.draw`) and files
(:func:`dmirl.experiments.output.write_files`). docs/experiments.md shows how
to add one.
"""
