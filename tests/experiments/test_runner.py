"""The runner core: any protocol's trials, in order, whatever the jobs; names kept for a release."""

import warnings

import pytest

from dmirl.experiments import runner


@pytest.mark.parametrize("jobs", [1, 2])
def test_results_come_back_in_the_order_of_the_work(jobs):
    # pow(inputs, trial) stands in for a protocol's trial: a picklable module-level function
    work = [(3, t) for t in (4, 0, 2, 1, 3)] + [(2, 10)]
    assert runner.run_trials(pow, work, jobs=jobs) == [81, 1, 9, 3, 27, 1024]


@pytest.mark.parametrize("jobs, backend, message", [
    (0, "loky", "jobs"), (-2, "loky", "jobs"), (True, "loky", "jobs"), (2.0, "loky", "jobs"),
    (1, "spark", "backend"),
])
def test_bad_jobs_or_backend_are_refused(jobs, backend, message):
    with pytest.raises(ValueError, match=message):
        runner.run_trials(pow, [(2, 1)], jobs=jobs, backend=backend)


def test_moved_names_warn_and_are_the_new_objects():
    from dmirl.experiments import context, plotting, report, seeding
    from dmirl.experiments.protocols import active_selection, figures, method_comparison

    old = [(runner, "run", figures.run), (runner, "trial_seed", seeding.trial_seed),
           (runner, "load_terrain", context.load_terrain),
           (report, "target_rows", figures.target_rows),
           (plotting, "plot_result", figures.plot_result)]
    for module, name, new in old:
        with pytest.warns(DeprecationWarning, match=name):
            assert getattr(module, name) is new
    import dmirl.experiments as E
    for name, new in (("compare", method_comparison), ("active", active_selection)):
        with pytest.warns(DeprecationWarning, match="protocols"):
            assert getattr(E, name) is new
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(AttributeError):
            runner.no_such_name  # noqa: B018
