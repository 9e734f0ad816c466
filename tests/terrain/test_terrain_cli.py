"""``dmirl terrain build`` and ``dmirl terrain show`` (dmirl.cli.terrain)."""

import json

import numpy as np
import pytest
from PIL import Image

from dmirl.cli import main
from dmirl.io import read_features
from dmirl.terrain import labels as L
from dmirl.terrain import procedural as P


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("byo")
    img, lab = P.generate(4, 6, 10, rng=0)
    Image.fromarray(img).save(d / "img.png")
    L.write_label_png(d / "lab.png", lab)
    return d, img, lab


def test_build_with_labels_writes_rewards_features_and_metadata(files, tmp_path, capsys):
    d, img, lab = files
    assert main(["terrain", "build", str(d / "img.png"), "--labels", str(d / "lab.png"),
                 "--cell", "10", "--out", str(tmp_path / "out")]) == 0
    out = tmp_path / "out"
    meta = json.loads((out / "terrain.json").read_text())
    assert (meta["height"], meta["width"], meta["grid"], meta["n_states"]) == (4, 6, "4x6", 24)
    rows = np.genfromtxt(out / "cell_reward.csv", delimiter=",", names=True)
    np.testing.assert_allclose(rows["reward"], L.cell_rewards(lab, 10))
    np.testing.assert_array_equal(rows["row"] * 6 + rows["col"], rows["state"])
    assert read_features(out / "features_small.npy").shape == (24, 5)
    np.testing.assert_array_equal(L.read_label_png(out / "labels.png"), lab)
    assert "S = 24" in capsys.readouterr().out


def test_build_with_cell_reward_grid_csv(files, tmp_path):
    d, _, _ = files
    grid = np.arange(24.0).reshape(4, 6)
    np.savetxt(tmp_path / "r.csv", grid, delimiter=",")
    assert main(["terrain", "build", str(d / "img.png"), "--cell-reward", str(tmp_path / "r.csv"),
                 "--cell", "10", "--out", str(tmp_path / "o")]) == 0
    rows = np.genfromtxt(tmp_path / "o" / "cell_reward.csv", delimiter=",", names=True)
    np.testing.assert_array_equal(rows["reward"], grid.ravel())


def test_build_reports_a_cell_that_does_not_divide_the_image(files, tmp_path, capsys):
    d, _, _ = files
    assert main(["terrain", "build", str(d / "img.png"), "--labels", str(d / "lab.png"),
                 "--cell", "7", "--out", str(tmp_path / "x")]) == 2
    assert "not a multiple of cell=7" in capsys.readouterr().err


def test_build_reports_unknown_label_colours(files, tmp_path, capsys):
    d, img, _ = files
    Image.fromarray(np.full(img.shape, 7, np.uint8)).save(tmp_path / "bad.png")
    assert main(["terrain", "build", str(d / "img.png"), "--labels", str(tmp_path / "bad.png"),
                 "--cell", "10", "--out", str(tmp_path / "x")]) == 2
    assert "not in the palette" in capsys.readouterr().err


def test_show_writes_a_png_panel(files, tmp_path):
    d, _, _ = files
    assert main(["terrain", "show", str(d / "img.png"), "--labels", str(d / "lab.png"), "--cell", "10",
                 "--no-expanded", "--out", str(tmp_path / "p.png")]) == 0
    assert Image.open(tmp_path / "p.png").size[0] > 500


def test_show_unknown_name_is_an_error(tmp_path, capsys):
    assert main(["terrain", "show", "nowhere", "--out", str(tmp_path / "p.png")]) == 2
    assert "neither a shipped terrain" in capsys.readouterr().err
