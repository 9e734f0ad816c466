import os

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

import dmirl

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
_CORE = ("tests/test_evaluation.py", "tests/test_bounds.py", "tests/mdp/",
         "tests/test_trajectories.py", "tests/ratings/", "tests/estimators/test_dmirl.py",
         "tests/test_linalg.py", "tests/experiments/test_runner.py",
         "tests/experiments/protocols/test_figures.py",
         "tests/cli/")


def pytest_collection_modifyitems(config, items):
    import pytest

    root = str(config.rootpath).replace(os.sep, "/") + "/"
    for item in items:
        path = str(item.path).replace(os.sep, "/")
        rel = path[len(root):] if path.startswith(root) else path
        if rel.startswith(_CORE):
            item.add_marker(pytest.mark.core)


def pytest_ignore_collect(collection_path, config):
    """With ``-m core`` only the core files are imported, so the subset runs where the
    other tests' optional dependencies (scikit-image, the judge stack) are absent."""
    if config.getoption("markexpr", "") != "core" or collection_path.is_dir():
        return None
    root = str(config.rootpath).replace(os.sep, "/") + "/"
    path = str(collection_path).replace(os.sep, "/")
    rel = path[len(root):] if path.startswith(root) else path
    if rel.endswith(".py") and rel.startswith("tests/") and not rel.startswith(_CORE):
        return True
    return None


class StandInTerrain:
    """A small stand-in for a terrain (4 x 6 cells, 5 colour features) with halves.

    What the experiment runners read of a terrain: ``mdp``, ``cell_reward``,
    ``features(pool)`` and ``split_halves()``. With ``big`` the expanded pool
    is the 5 features plus 40 random ones (float32, as the real pool);
    otherwise every pool is the 5 features.
    """

    def __init__(self, height=4, width=6, gamma=0.95, big=False, idx=None, parent=None):
        rng = np.random.default_rng(0)
        self.height, self.width, self.big = height, width, big
        if parent is None:
            S = height * width
            self._small = rng.random((S, 5))
            if big:
                self._big = np.concatenate([self._small, rng.random((S, 40))],
                                           1).astype(np.float32)
            self.cell_reward = self._small @ np.array([10, 1, 0, -5, -10.0])
        else:
            self._small = parent._small[idx]
            if big:
                self._big = parent._big[idx]
            self.cell_reward = parent.cell_reward[idx]
        self.mdp = dmirl.grid_mdp(height, width, self._small, gamma)

    def features(self, pool):
        return self._big if self.big and pool != "small" else self._small

    def split_halves(self):
        grid = np.arange(self.height * self.width).reshape(self.height, self.width)
        h = self.width // 2
        return tuple(StandInTerrain(self.height, g.shape[1], self.mdp.gamma, self.big,
                                    g.ravel(), self)
                     for g in (grid[:, :h], grid[:, h:]))


@pytest.fixture
def install_stand_in(monkeypatch):
    """``install(big=False, shared_rng=False)``: runs on :class:`StandInTerrain`.

    Patches the experiments' terrain loader (the names asked for are recorded
    in the returned list) and their transfer demonstrators (three random MDPs,
    seeded 0, 1, 2, or drawn from one generator seeded 1 with ``shared_rng``).
    """
    from dmirl.experiments import context

    def install(big=False, shared_rng=False):
        calls = []

        def load(name, gamma):
            calls.append(name)
            return StandInTerrain(gamma=gamma, big=big)

        def demonstrators(train, gamma):
            rng = np.random.default_rng(1) if shared_rng else None
            return tuple(context.Demonstrator(
                dmirl.random_mdp(train.mdp.n_states, 4, 1, gamma,
                                 rng=rng if shared_rng else i), "random", f"d{i}")
                for i in range(3))

        monkeypatch.setattr(context, "load_terrain", load)
        monkeypatch.setattr(context, "transfer_demonstrators", demonstrators)
        return calls

    return install
