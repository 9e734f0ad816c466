"""Region pooling and colour histograms against direct per-cell loops."""

import numpy as np
import pytest
from PIL import Image

from dmirl.terrain.histograms import (
    RegionPooler,
    joint_bins,
    pad_image,
    quantize,
    region_histograms,
    region_set,
    region_sums,
    rgb_to_ycbcr,
)

WINDOWS = ((1, (1, 2, 3)), (3, (1, 3)), (5, (1,)))


def _direct_counts(bins, n_bins, regions, n_rows, n_cols, pad):
    """Per-cell, per-region loop with np.bincount on the pixels themselves."""
    cell = regions.cell
    out = np.zeros((n_rows * n_cols, regions.n_regions, n_bins), dtype=np.int64)
    for r in range(n_rows):
        for c in range(n_cols):
            y, x = pad + r * cell, pad + c * cell
            for i, (y0, y1, x0, x1) in enumerate(regions.rects):
                pixels = bins[y + y0:y + y1, x + x0:x + x1].ravel()
                out[r * n_cols + c, i] = np.bincount(pixels, minlength=n_bins)
    return out


def test_region_set_counts_and_deduplication():
    regions = region_set(25, ((1, (1, 2, 3, 4, 5)), (3, (1, 3, 15)), (5, (1, 5))))
    # 55 in the cell; 3-window adds 1 + 8 + 200 (its centre cell and centre
    # 5 px blocks repeat the cell's); 5-window adds 1 + 16
    assert regions.n_regions == 55 + 209 + 17 == 281
    assert len(set(map(tuple, regions.rects.tolist()))) == regions.n_regions
    assert regions.margin == 50
    assert tuple(regions.rects[0]) == (0, 25, 0, 25)
    assert regions.labels[0] == (1, 1, 0, 0)


def test_region_set_split_edges_are_floors():
    regions = region_set(25, ((1, (2,)),))
    assert regions.rects.tolist() == [[0, 12, 0, 12], [0, 12, 12, 25],
                                      [12, 25, 0, 12], [12, 25, 12, 25]]
    np.testing.assert_array_equal(regions.areas, [144, 156, 156, 169])


@pytest.mark.parametrize("spec, message", [(((2, (1,)),), "odd"), (((1, (7,)),), "split"),
                                           (((1, (0,)),), "split")])
def test_region_set_rejects_bad_specs(spec, message):
    with pytest.raises(ValueError, match=message):
        region_set(6, spec)


def test_histograms_equal_direct_loop():
    rng = np.random.default_rng(1)
    cell, n_rows, n_cols, n_bins = 6, 3, 4, 7
    regions = region_set(cell, WINDOWS)
    pad = regions.margin
    bins = rng.integers(0, n_bins, size=(n_rows * cell + 2 * pad, n_cols * cell + 2 * pad))
    got = region_histograms(bins, n_bins, regions, n_rows, n_cols, pad)
    want = _direct_counts(bins, n_bins, regions, n_rows, n_cols, pad)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(got.sum(axis=2), np.broadcast_to(regions.areas, got.shape[:2]))


def test_multichannel_histograms_count_each_channel_once():
    rng = np.random.default_rng(2)
    cell, n_rows, n_cols = 5, 2, 3
    regions = region_set(cell, ((1, (1, 2)), (3, (1,))))
    pad = regions.margin
    shape = (n_rows * cell + 2 * pad, n_cols * cell + 2 * pad)
    a, b = rng.integers(0, 4, size=shape), rng.integers(0, 4, size=shape)
    both = np.stack([a, b + 4], axis=-1)
    got = RegionPooler(regions, n_rows, n_cols, pad).histograms(both, 8)
    want = np.concatenate([_direct_counts(a, 4, regions, n_rows, n_cols, pad),
                           _direct_counts(b, 4, regions, n_rows, n_cols, pad)], axis=2)
    np.testing.assert_array_equal(got, want)


def test_fractions_fill_a_strided_view_in_place():
    rng = np.random.default_rng(3)
    cell, n_rows, n_cols, n_bins = 4, 2, 2, 5
    regions = region_set(cell, WINDOWS)
    pad = regions.margin
    bins = rng.integers(0, n_bins, size=(n_rows * cell + 2 * pad, n_cols * cell + 2 * pad))
    big = np.full((n_rows * n_cols, 3 + regions.n_regions * n_bins + 2), -1.0, dtype=np.float32)
    view = big[:, 3:-2].reshape(n_rows * n_cols, regions.n_regions, n_bins)
    RegionPooler(regions, n_rows, n_cols, pad).histogram_fractions(bins, n_bins, out=view)
    want = _direct_counts(bins, n_bins, regions, n_rows, n_cols, pad) / regions.areas[:, None]
    np.testing.assert_allclose(big[:, 3:-2].reshape(want.shape), want, rtol=1e-6)
    assert np.all(big[:, :3] == -1) and np.all(big[:, -2:] == -1)


def test_region_sums_equal_direct_loop():
    rng = np.random.default_rng(4)
    cell, n_rows, n_cols = 6, 3, 2
    regions = region_set(cell, WINDOWS)
    pad = regions.margin + 2
    values = rng.random((n_rows * cell + 2 * pad, n_cols * cell + 2 * pad))
    got = region_sums(values, regions, n_rows, n_cols, pad)
    for r in range(n_rows):
        for c in range(n_cols):
            y, x = pad + r * cell, pad + c * cell
            for i, (y0, y1, x0, x1) in enumerate(regions.rects):
                want = values[y + y0:y + y1, x + x0:x + x1].sum()
                assert got[r * n_cols + c, i] == pytest.approx(want, rel=1e-12)


def test_pooling_rejects_wrong_shapes_and_short_padding():
    regions = region_set(5, WINDOWS)
    with pytest.raises(ValueError, match="pad"):
        RegionPooler(regions, 2, 2, regions.margin - 1)
    pooler = RegionPooler(regions, 2, 2, regions.margin)
    with pytest.raises(ValueError, match="values"):
        pooler.sums(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="bins"):
        pooler.histograms(np.full(pooler.shape, 9), 4)


def test_pad_image_mirrors_like_ndimage_reflect():
    img = np.arange(12).reshape(3, 4)
    padded = pad_image(img, 2)
    assert padded[0, 2] == img[1, 0] and padded[2, 0] == img[0, 1] and padded[2, 1] == img[0, 0]


def test_ycbcr_matches_pillow_jpeg_conversion():
    rgb = np.random.default_rng(5).integers(0, 256, size=(20, 30, 3), dtype=np.uint8)
    ours = rgb_to_ycbcr(rgb)
    pillow = np.asarray(Image.fromarray(rgb).convert("YCbCr"), dtype=np.float32)
    assert np.abs(ours - pillow).max() <= 1.0  # Pillow rounds to integers


def test_quantize_and_joint_bins():
    np.testing.assert_array_equal(quantize(np.array([-5.0, 0.0, 31.9, 32.0, 255.9, 300.0]),
                                           8, 0.0, 256.0), [0, 0, 0, 1, 7, 7])
    ycbcr = np.array([[[0.0, 64.0, 191.9], [255.0, 0.0, 128.0]]])
    np.testing.assert_array_equal(joint_bins(ycbcr, 8), [[0 * 64 + 0 * 8 + 7, 7 * 64 + 0 * 8 + 4]])
