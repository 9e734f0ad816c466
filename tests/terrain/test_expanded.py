"""The expanded pool: layout, values against direct computations, disk cache."""

import os
from pathlib import Path

import numpy as np
import pytest

import dmirl.terrain.expanded as expanded_module
from dmirl.terrain.expanded import (
    ExpandedParams,
    default_cache_dir,
    describe_feature,
    expanded_feature_layout,
    expanded_features,
)
from dmirl.terrain.gabor import gabor_bank, gabor_responses
from dmirl.terrain.gist import gist
from dmirl.terrain.histograms import pad_image, rgb_to_ycbcr

CELL, N_ROWS, N_COLS = 10, 3, 4


@pytest.fixture(scope="module")
def image():
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, size=(N_ROWS * CELL, N_COLS * CELL, 3), dtype=np.uint8)
    img[:, :CELL] = (60, 120, 40)  # a flat green column of cells
    return img


@pytest.fixture(scope="module")
def features(image):
    return expanded_features(image, CELL, cache_dir=False)


def test_default_layout_adds_up_to_63056_columns():
    layout = expanded_feature_layout(25)
    sizes = {name: block.size for name, block in layout.items()}
    assert sizes == {"gabor_mean": 40 * 281, "gabor_std": 40 * 281, "hist_joint": 31 * 512,
                     "hist_marginal": 252 * 96, "gist": 512}
    assert sum(sizes.values()) == 63056
    start = 0
    for block in layout.values():  # contiguous, in order
        assert block.columns.start == start
        assert np.prod(block.shape) == block.size and len(block.axes) == len(block.shape)
        start = block.columns.stop


def test_features_have_layout_shape_and_are_finite_non_negative(features):
    layout = expanded_feature_layout(CELL)
    assert features.shape == (N_ROWS * N_COLS, layout["gist"].columns.stop)
    assert features.dtype == np.float32
    assert np.all(np.isfinite(features)) and features.min() >= 0


def _direct_means(image, cell):
    """Cell means of skimage-equivalent Gabor magnitudes, cell by cell."""
    lum = rgb_to_ycbcr(image)[..., 0].astype(np.float64)
    mags = np.abs(gabor_responses(lum, gabor_bank(), dtype=np.float64))
    n_rows, n_cols = image.shape[0] // cell, image.shape[1] // cell
    out = np.empty((n_rows * n_cols, mags.shape[0]))
    for r in range(n_rows):
        for c in range(n_cols):
            out[r * n_cols + c] = mags[:, r * cell:(r + 1) * cell, c * cell:(c + 1) * cell].mean((1, 2))
    return out, mags


def test_gabor_cell_means_and_stds_equal_direct_pooling(image, features):
    layout = expanded_feature_layout(CELL)
    means = features[:, layout["gabor_mean"].columns].reshape(-1, 40, layout["gabor_mean"].shape[2])
    stds = features[:, layout["gabor_std"].columns].reshape(means.shape)
    assert layout["gabor_mean"].regions.labels[0] == (1, 1, 0, 0)  # region 0 is the cell
    want, mags = _direct_means(image, CELL)
    # skimage mirrors the image once; the pool mirrors it by 2 cells (20 px)
    # and then by the kernel radius, which differs only for kernels wider than
    # 20 px (the coarsest scale, 8 filters) on this tiny image
    fine = [k.shape[0] // 2 <= 2 * CELL for k in gabor_bank().kernels()]
    assert sum(fine) >= 32
    np.testing.assert_allclose(means[:, fine, 0], want[:, fine], rtol=2e-5)
    s = 1 * N_COLS + 2  # cell (1, 2)
    block = mags[fine, CELL:2 * CELL, 2 * CELL:3 * CELL]
    np.testing.assert_allclose(stds[s, fine, 0], block.std(axis=(1, 2)), rtol=1e-3)


def test_joint_histogram_of_the_cell_equals_histogramdd(image, features):
    layout = expanded_feature_layout(CELL)
    block = layout["hist_joint"]
    hist = features[:, block.columns].reshape((-1,) + block.shape)
    ycc = rgb_to_ycbcr(image).astype(np.float64)
    edges = [np.linspace(0, 256, 9), np.linspace(64, 192, 9), np.linspace(64, 192, 9)]
    for r in range(N_ROWS):
        for c in range(N_COLS):
            px = ycc[r * CELL:(r + 1) * CELL, c * CELL:(c + 1) * CELL].reshape(-1, 3)
            px = np.clip(px, [0, 64, 64], [255.999, 191.999, 191.999])
            want, _ = np.histogramdd(px, bins=edges)
            np.testing.assert_allclose(hist[r * N_COLS + c, 0], want / CELL ** 2, atol=1e-7)


def test_neighbourhood_histograms_see_mirrored_context(image, features):
    layout = expanded_feature_layout(CELL)
    block = layout["hist_marginal"]
    hist = features[:, block.columns].reshape((-1,) + block.shape)
    i = block.regions.labels.index((3, 1, 0, 0))  # the whole 3 x 3 window
    padded = rgb_to_ycbcr(pad_image(image, CELL))[..., 0]
    s = 0  # corner cell: its window is mirrored on two sides
    window = padded[0:3 * CELL, 0:3 * CELL]
    want = np.bincount(np.clip((window // 8).astype(int), 0, 31).ravel(), minlength=32)
    np.testing.assert_allclose(hist[s, i, 0], want / window.size, atol=1e-7)


def test_gist_block_is_gist_of_the_downsampled_neighbourhood(image, features):
    layout = expanded_feature_layout(CELL)
    lum = rgb_to_ycbcr(pad_image(image, 2 * CELL))[..., 0].astype(np.float64)
    r, c = 2, 1
    y, x = 2 * CELL + (r - 1) * CELL, 2 * CELL + (c - 1) * CELL
    patch = lum[y:y + 3 * CELL, x:x + 3 * CELL].reshape(CELL, 3, CELL, 3).mean(axis=(1, 3))
    got = features[r * N_COLS + c, layout["gist"].columns]
    np.testing.assert_allclose(got, gist(patch), rtol=1e-3, atol=1e-5)


def test_rows_follow_row_major_cell_order(image):
    flipped = np.ascontiguousarray(image[::-1])
    a = expanded_features(image, CELL, cache_dir=False)
    b = expanded_features(flipped, CELL, cache_dir=False)
    layout = expanded_feature_layout(CELL)
    cols = layout["hist_joint"].columns  # region 0 (the cell) is flip-invariant
    n0 = 512
    for r in range(N_ROWS):
        for c in range(N_COLS):
            np.testing.assert_allclose(a[r * N_COLS + c, cols][:n0],
                                       b[(N_ROWS - 1 - r) * N_COLS + c, cols][:n0])


def test_cache_round_trip_and_keys(image, tmp_path, monkeypatch):
    first = expanded_features(image, CELL, cache_dir=tmp_path)
    files = sorted(tmp_path.iterdir())
    assert len(files) == 1 and files[0].suffix == ".npy"
    assert np.load(files[0]).dtype == np.float32

    def fail(*args, **kwargs):
        raise AssertionError("recomputed despite a cache hit")

    monkeypatch.setattr(expanded_module, "_compute", fail)
    again = expanded_features(image, CELL, cache_dir=tmp_path)
    np.testing.assert_array_equal(first, again)
    monkeypatch.undo()

    other = ExpandedParams(marginal_bins=16)
    expanded_features(image, CELL, cache_dir=tmp_path, params=other)
    changed = image.copy()
    changed[0, 0, 0] ^= 1
    expanded_features(changed, CELL, cache_dir=tmp_path)
    names = {p.name for p in tmp_path.iterdir()}
    assert len(names) == 3 and not any(n.endswith(".tmp") for n in names)


def test_cache_key_changes_with_every_input_including_the_code(image, tmp_path, monkeypatch):
    from dmirl.terrain.expanded import _cache_key, _source_fingerprint
    p = ExpandedParams()
    f32 = np.dtype(np.float32)
    base = _cache_key(image, CELL, f32, p)
    changed = image.copy()
    changed[0, 0, 0] ^= 1
    others = {
        _cache_key(changed, CELL, f32, p),
        _cache_key(image, CELL // 2, f32, p),
        _cache_key(image, CELL, np.dtype(np.float64), p),
        _cache_key(image, CELL, f32, ExpandedParams(marginal_bins=16)),
        _cache_key(image, CELL, f32, p, code="some other code"),
    }
    assert base not in others and len(others) == 5
    # the code fingerprint reads the feature modules' source: one byte changes it
    src = tmp_path / "src"
    src.mkdir()
    here = Path(expanded_module.__file__).parent
    for name in ("expanded", "gabor", "gist", "histograms"):
        (src / f"{name}.py").write_bytes((here / f"{name}.py").read_bytes())
    paths = [src / f"{m}.py" for m in ("expanded", "gabor", "gist", "histograms")]
    before = _source_fingerprint(paths)
    assert before == _source_fingerprint(here / f"{m}.py"
                                         for m in ("expanded", "gabor", "gist", "histograms"))
    with open(src / "gist.py", "a", encoding="utf-8") as fh:
        fh.write("\n# an edit\n")
    assert _source_fingerprint(paths) != before
    # and a different fingerprint misses the cache on disk
    expanded_features(image, CELL, cache_dir=tmp_path / "c")
    monkeypatch.setattr(expanded_module, "feature_code_fingerprint", lambda: "edited code")
    calls = []
    real = expanded_module._compute
    monkeypatch.setattr(expanded_module, "_compute",
                        lambda *a, **k: calls.append(1) or real(*a, **k))
    expanded_features(image, CELL, cache_dir=tmp_path / "c")
    assert calls == [1] and len(list((tmp_path / "c").iterdir())) == 2


def test_corrupt_cache_file_is_recomputed(image, tmp_path, features):
    expanded_features(image, CELL, cache_dir=tmp_path)
    (path,) = tmp_path.iterdir()
    path.write_bytes(b"not an npy file")
    np.testing.assert_array_equal(expanded_features(image, CELL, cache_dir=tmp_path), features)


def test_cache_dir_from_environment(monkeypatch, tmp_path, image):
    monkeypatch.setenv("DMIRL_CACHE_DIR", str(tmp_path / "env"))
    assert default_cache_dir() == tmp_path / "env"
    expanded_features(image[:CELL, :CELL], CELL)
    assert len(os.listdir(tmp_path / "env")) == 1
    monkeypatch.delenv("DMIRL_CACHE_DIR")
    assert default_cache_dir() == default_cache_dir().home() / ".cache" / "dmirl"


def test_cache_disabled_writes_nothing(monkeypatch, tmp_path, image):
    monkeypatch.setenv("DMIRL_CACHE_DIR", str(tmp_path))
    expanded_features(image[:CELL, :CELL], CELL, cache_dir=False)
    assert list(tmp_path.iterdir()) == []


def test_float64_output(image, features):
    f64 = expanded_features(image, CELL, cache_dir=False, dtype=np.float64)
    assert f64.dtype == np.float64
    np.testing.assert_allclose(f64, features, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("bad, message", [
    (np.zeros((30, 35, 3), np.uint8), "multiples of cell"),
    (np.zeros((30, 40), np.uint8), r"\(H, W, 3\)"),
    (np.zeros((30, 40, 3), np.float64), "uint8"),
])
def test_bad_images_are_rejected_with_clear_messages(bad, message):
    with pytest.raises(ValueError, match=message):
        expanded_features(bad, CELL, cache_dir=False)


def test_bad_cell_and_dtype_are_rejected(image):
    with pytest.raises(ValueError, match="cell"):
        expanded_features(image, 0, cache_dir=False)
    with pytest.raises(ValueError, match="dtype"):
        expanded_features(image, CELL, cache_dir=False, dtype=np.int32)


def test_too_small_cell_names_the_parameter():
    with pytest.raises(ValueError, match="cell=4"):
        expanded_feature_layout(4)


def test_describe_feature_names_block_and_indices():
    layout = expanded_feature_layout(25)
    g = layout["gabor_std"]
    j = g.columns.start + np.ravel_multi_index((2, 4, 0), g.shape)
    assert describe_feature(j) == "gabor_std: scale 2 (8.0 px), orientation 4 (90 deg), cell"
    h = layout["hist_marginal"]
    r = h.regions.labels.index((3, 3, 0, 2))
    j = h.columns.start + np.ravel_multi_index((r, 1, 7), h.shape)
    assert describe_feature(j) == "hist_marginal: Cb bin 7, 3x3 window block (0, 2) of 3x3"
    assert describe_feature(layout["hist_joint"].columns.start + 9).startswith(
        "hist_joint: bin (Y 0, Cb 1, Cr 1), cell")
    with pytest.raises(ValueError, match="column"):
        describe_feature(63056)


@pytest.mark.parametrize("params, message", [
    (ExpandedParams(gist_window=2), "gist_window"),
    (ExpandedParams(joint_bins=0), "joint_bins"),
    (ExpandedParams(ycbcr_ranges=((0, 256), (64, 64), (64, 192))), "ycbcr_ranges"),
])
def test_bad_params_are_rejected(params, message):
    with pytest.raises(ValueError, match=message):
        expanded_feature_layout(25, params)
    with pytest.raises(TypeError, match="params"):
        expanded_feature_layout(25, {"joint_bins": 4})
