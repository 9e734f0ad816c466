"""``dmirl reproduce``: a door onto dmirl.experiments (stand-in terrain, quick runs)."""

import csv

import numpy as np
import pytest

import dmirl
from dmirl.cli import main
from dmirl.experiments import runner


class _Terrain:
    def __init__(self, height=4, width=6, gamma=0.95, idx=None, parent=None):
        rng = np.random.default_rng(0)
        self.height, self.width = height, width
        if parent is None:
            S = height * width
            self._small = rng.random((S, 5))
            self._big = np.concatenate([self._small, rng.random((S, 40))], 1).astype(np.float32)
            self.cell_reward = self._small @ np.array([10, 1, 0, -5, -10.0])
        else:
            self._small, self._big = parent._small[idx], parent._big[idx]
            self.cell_reward = parent.cell_reward[idx]
        self.mdp = dmirl.grid_mdp(height, width, self._small, gamma)

    def features(self, pool):
        return self._small if pool == "small" else self._big

    def split_halves(self):
        grid = np.arange(self.height * self.width).reshape(self.height, self.width)
        h = self.width // 2
        return tuple(_Terrain(self.height, g.shape[1], self.mdp.gamma, g.ravel(), self)
                     for g in (grid[:, :h], grid[:, h:]))


@pytest.fixture
def stand_in(monkeypatch):
    calls = []

    def load(name, gamma):
        calls.append(name)
        return _Terrain(gamma=gamma)

    def demonstrators(train, gamma):
        rng = np.random.default_rng(1)
        return tuple(runner.Demonstrator(dmirl.random_mdp(train.mdp.n_states, 4, 1, gamma,
                                                          rng=rng), "random", f"d{i}")
                     for i in range(3))

    monkeypatch.setattr(runner, "load_terrain", load)
    monkeypatch.setattr(runner, "_transfer_demonstrators", demonstrators)
    return calls


def test_quick_fig1c_writes_csv_png_md(stand_in, tmp_path, capsys):
    code = main(["reproduce", "fig1c", "--quick", "--out", str(tmp_path), "--no-progress"])
    assert code == 0
    with open(tmp_path / "fig1c.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["figure", "condition", "level", "n_trajectories", "trial", "seed", "f"]
    assert len(rows) - 1 == 2 * 3 * 2  # quick: levels x counts x trials
    assert (tmp_path / "fig1c.png").exists() and (tmp_path / "fig1c.md").exists()
    out = capsys.readouterr().out
    assert "fig1c: 12 runs" in out and "floor" in out and "paper" in out
    assert stand_in == ["yell-road"]


def test_all_runs_every_figure_with_overrides(stand_in, tmp_path):
    code = main(["reproduce", "all", "--quick", "--trials", "1", "--seed", "4",
                 "--terrain", "yell-meadow", "--out", str(tmp_path), "--no-progress"])
    assert code == 0
    for fig in ("fig1b", "fig1c", "fig1d", "fig2c"):
        with open(tmp_path / f"{fig}.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        assert rows and {r["trial"] for r in rows} == {"0"}
        assert {r["figure"] for r in rows} == {fig}
    assert set(stand_in) == {"yell-meadow"}
    assert "bins" in (tmp_path / "fig1b.csv").read_text()


def test_jobs_do_not_change_the_csv(stand_in, tmp_path):
    for jobs in ("1", "2"):
        assert main(["reproduce", "fig1b", "--quick", "--jobs", jobs,
                     "--out", str(tmp_path / jobs), "--no-progress"]) == 0
    assert (tmp_path / "1" / "fig1b.csv").read_bytes() == \
        (tmp_path / "2" / "fig1b.csv").read_bytes()


def test_unknown_figure_is_a_usage_error(tmp_path, capsys):
    assert main(["reproduce", "fig7", "--out", str(tmp_path)]) == 2
    assert "unknown figure" in capsys.readouterr().err


def test_scheduler_without_dask_backend_is_a_usage_error(tmp_path, capsys):
    assert main(["reproduce", "fig1c", "--scheduler", "tcp://x:1", "--out",
                 str(tmp_path)]) == 2
    assert "--backend dask" in capsys.readouterr().err


def test_bad_backend_is_rejected_by_the_parser(tmp_path):
    with pytest.raises(SystemExit):
        main(["reproduce", "fig1c", "--backend", "spark"])
