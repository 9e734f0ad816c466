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


# ------------------------------------------------------------------------ image modes


def test_16_bit_greyscale_png_is_scaled_not_clipped(tmp_path):
    from dmirl.terrain import read_image

    rng = np.random.default_rng(0)
    a = rng.integers(0, 65536, size=(40, 60), dtype=np.uint16)
    Image.fromarray(a).save(tmp_path / "g16.png")
    assert Image.open(tmp_path / "g16.png").mode in ("I;16", "I")
    img = read_image(tmp_path / "g16.png")
    expected = np.round(a.astype(float) * 255 / 65535).astype(np.uint8)
    assert img.shape == (40, 60, 3) and img.dtype == np.uint8
    for c in range(3):
        np.testing.assert_array_equal(img[:, :, c], expected)
    # the symptom to avoid: Pillow's convert("RGB") clips at 255, almost all white
    assert (np.asarray(Image.open(tmp_path / "g16.png").convert("RGB")) == 255).mean() > 0.99
    assert (img == 255).mean() < 0.01


def test_palette_png_with_and_without_transparency_reads_its_colours(tmp_path):
    from dmirl.terrain import read_image

    rng = np.random.default_rng(1)
    idx = rng.integers(0, 7, size=(20, 30)).astype(np.uint8)
    table = rng.integers(0, 256, size=(256, 3)).astype(np.uint8)
    im = Image.fromarray(idx, mode="P")
    im.putpalette(table.ravel().tolist())
    im.save(tmp_path / "p.png")
    im.save(tmp_path / "pt.png", transparency=3)
    for name in ("p.png", "pt.png"):
        np.testing.assert_array_equal(read_image(tmp_path / name), table[idx])


def test_rgba_and_grey_alpha_drop_the_alpha(tmp_path):
    from dmirl.terrain import read_image

    rng = np.random.default_rng(2)
    rgba = rng.integers(0, 256, size=(10, 12, 4)).astype(np.uint8)
    Image.fromarray(rgba, mode="RGBA").save(tmp_path / "a.png")
    np.testing.assert_array_equal(read_image(tmp_path / "a.png"), rgba[:, :, :3])
    la = rgba[:, :, :2].copy()
    Image.fromarray(la, mode="LA").save(tmp_path / "la.png")
    np.testing.assert_array_equal(read_image(tmp_path / "la.png"),
                                  np.repeat(la[:, :, :1], 3, axis=2))


def test_float_and_32_bit_images_are_refused_with_the_reason(tmp_path, capsys, files):
    d, _, _ = files
    Image.fromarray(np.ones((40, 60), np.float32)).save(tmp_path / "f.tif")
    assert main(["terrain", "build", str(tmp_path / "f.tif"), "--labels", str(d / "lab.png"),
                 "--cell", "10", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "f.tif: a float image (Pillow mode F) has no defined colour scale" in err
    assert len(err.strip().splitlines()) == 1


def test_16_bit_image_builds_a_terrain_through_the_cli(tmp_path, files):
    d, _, lab = files
    a = np.random.default_rng(3).integers(0, 65536, size=lab.shape, dtype=np.uint16)
    Image.fromarray(a).save(tmp_path / "g16.png")
    assert main(["terrain", "build", str(tmp_path / "g16.png"), "--labels", str(d / "lab.png"),
                 "--cell", "10", "--out", str(tmp_path / "o")]) == 0
    phi = read_features(tmp_path / "o" / "features_small.npy")
    assert phi.shape == (24, 5) and np.isfinite(phi).all()


def test_16_bit_label_map_is_refused(tmp_path, capsys, files):
    d, _, lab = files
    Image.fromarray(lab.astype(np.uint16)).save(tmp_path / "l16.png")
    assert main(["terrain", "build", str(d / "img.png"), "--labels", str(tmp_path / "l16.png"),
                 "--cell", "10", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "l16.png" in err and "cannot be a label map" in err and "8-bit palette" in err
