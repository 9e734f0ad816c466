import os

from hypothesis import HealthCheck, settings

settings.register_profile(
    "default", max_examples=60, deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
# CI (CI=true) draws the same examples on every run, so a failure replays as it is
# (print_blob also prints the @reproduce_failure line for any failing example).
settings.register_profile(
    "ci", parent=settings.get_profile("default"), derandomize=True, print_blob=True,
)
_default = "ci" if os.environ.get("CI", "").lower() == "true" else "default"
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", _default))

# The core subset (`pytest -m core`): what CI runs again on the pure-numpy solver and
# from the built wheel. Marked by path so the test files need no edit.
_CORE = ("tests/test_evaluation.py", "tests/test_bounds.py", "tests/test_mdp.py",
         "tests/test_trajectories.py", "tests/test_judges.py", "tests/test_estimators.py",
         "tests/test_linalg.py", "tests/experiments/test_runner.py",
         "tests/cli/")


def pytest_collection_modifyitems(config, items):
    import pytest

    root = str(config.rootpath).replace(os.sep, "/") + "/"
    for item in items:
        path = str(item.path).replace(os.sep, "/")
        rel = path[len(root):] if path.startswith(root) else path
        if rel.startswith(_CORE):
            item.add_marker(pytest.mark.core)
