"""``dmirl compare``: a door onto dmirl.experiments.compare (stand-in terrain, quick runs)."""

import csv
import json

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
            self._small = rng.random((height * width, 5))
            self.cell_reward = self._small @ np.array([10, 1, 0, -5, -10.0])
        else:
            self._small, self.cell_reward = parent._small[idx], parent.cell_reward[idx]
        self.mdp = dmirl.grid_mdp(height, width, self._small, gamma)

    def features(self, pool):
        return self._small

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
        mdps = [dmirl.random_mdp(train.mdp.n_states, 4, 1, gamma, rng=i) for i in range(3)]
        return tuple(runner.Demonstrator(m, "random", f"d{i}") for i, m in enumerate(mdps))

    monkeypatch.setattr(runner, "load_terrain", load)
    monkeypatch.setattr(runner, "_transfer_demonstrators", demonstrators)
    return calls


def test_quick_compare_writes_table_plots_and_csv(stand_in, tmp_path, capsys):
    out = tmp_path / "cmp"
    code = main(["compare", "--quick", "--trials", "1", "--terrain", "yell-meadow",
                 "--out", str(out)])
    assert code == 0
    with open(out / "compare.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    methods = {r["method"] for r in rows}
    assert methods == {"DM-IRL l2", "DM-IRL lasso", "MaxEnt IRL", "MaxEnt top 25%",
                       "Bradley-Terry", "ordinal"}
    assert {r["protocol"] for r in rows} == {"noise", "bins", "transfer"}
    assert {r["trial"] for r in rows} == {"0"}
    for name in ("noise.png", "bins.png", "transfer.png", "compare.md"):
        assert (out / name).stat().st_size > 0
    meta = json.loads((out / "compare.json").read_text())
    assert set(meta["method_fits"]) == methods and meta["info"]["load_average_before"]
    text = capsys.readouterr().out
    assert "runs in" in text and "ms per fit" in text and "best:" in text
    assert set(stand_in) == {"yell-meadow"}
    # a second run replaces the previous compare output
    assert main(["compare", "--quick", "--trials", "1", "--protocol", "bins",
                 "--method", "Bradley-Terry", "--out", str(out)]) == 0
    with open(out / "compare.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {(r["protocol"], r["method"]) for r in rows} == {("bins", "Bradley-Terry")}
    assert not (out / "noise.png").exists()


def test_refuses_a_directory_that_is_not_a_compare_output(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["compare", "--quick", "--out", str(tmp_path)]) == 2
    assert "not empty" in capsys.readouterr().err
    assert (tmp_path / "notes.txt").read_text() == "mine"


@pytest.mark.parametrize("args,msg", [
    (["--trials", "0"], "--trials"),
    (["--protocol", "fig9"], "unknown"),
    (["--method", "SVM"], "unknown"),
    (["--config", "nope"], "unknown comparison"),
])
def test_bad_options_are_usage_errors(tmp_path, capsys, args, msg):
    assert main(["compare", *args, "--out", str(tmp_path / "o")]) == 2
    assert msg in capsys.readouterr().err
