"""GIST descriptor: invariances, orientation and scale selectivity, batching."""

import math

import numpy as np
import pytest

from dmirl.terrain.gist import GIST_DIM, gist, gist_batch, gist_transfer_functions, prefilter


def _stripes(size, frequency, theta):
    y, x = np.mgrid[:size, :size].astype(float)
    return 128 + 100 * np.cos(2 * math.pi * frequency * (x * math.cos(theta) + y * math.sin(theta)))


def test_descriptor_has_512_non_negative_values():
    d = gist(np.random.default_rng(0).random((32, 32)) * 255)
    assert d.shape == (GIST_DIM,) == (512,)
    assert np.all(np.isfinite(d)) and np.all(d >= 0) and d.max() > 0


def test_constant_patch_has_zero_energy_after_prefiltering():
    flat = np.full((40, 40), 117.0)
    assert np.abs(prefilter(flat)).max() < 1e-12
    assert np.abs(gist(flat)).max() < 1e-12


@pytest.mark.parametrize("k", range(8))
def test_stripes_put_their_energy_in_the_matching_orientation(k):
    d = gist(_stripes(48, 0.2, k * math.pi / 8)).reshape(4, 8, 16)
    per_orientation = d.sum(axis=(0, 2))
    assert int(np.argmax(per_orientation)) == k
    assert per_orientation[k] > 2 * np.delete(per_orientation, k).max()


def test_stripe_frequency_selects_the_scale():
    # centre frequencies 0.3 / 1.85 ** s cycles per pixel
    for s in range(4):
        d = gist(_stripes(64, 0.3 / 1.85 ** s, 0.0)).reshape(4, 8, 16)
        assert int(np.argmax(d.sum(axis=(1, 2)))) == s


def test_transfer_functions_peak_at_their_centre_frequency_and_angle():
    n = 64
    g = gist_transfer_functions(n)
    assert g.shape == (32, n, n) and g.max() <= 1.0
    f = np.fft.fftfreq(n)
    for s, o in [(0, 0), (1, 2), (3, 5)]:
        iy, ix = np.unravel_index(np.argmax(g[s * 8 + o]), (n, n))
        radius = math.hypot(f[ix], f[iy])
        assert radius == pytest.approx(0.3 / 1.85 ** s, abs=1.0 / n)
        angle = math.atan2(f[iy], f[ix]) % (2 * math.pi)
        assert min(abs(angle - o * math.pi / 8), 2 * math.pi - abs(angle - o * math.pi / 8)) < 0.2


def test_batch_equals_one_patch_at_a_time():
    patches = np.random.default_rng(1).random((7, 30, 30)) * 255
    batch = gist_batch(patches, dtype=np.float64, chunk=3)
    single = np.stack([gist(p) for p in patches])
    np.testing.assert_allclose(batch, single, rtol=1e-10, atol=1e-14)


def test_float32_batch_agrees_with_float64():
    patches = np.random.default_rng(2).random((5, 25, 25)) * 255
    d64 = gist_batch(patches, dtype=np.float64)
    d32 = gist_batch(patches, dtype=np.float32)
    assert d32.dtype == np.float32
    assert np.abs(d32 - d64).max() <= 1e-4 * d64.max()


def test_blocks_localise_the_texture():
    patch = np.full((32, 32), 100.0)
    patch[:, 16:] = _stripes(32, 0.2, 0.0)[:, 16:]
    d = gist(patch).reshape(4, 8, 4, 4).sum(axis=(0, 1))
    assert d[:, 2:].min() > 3 * d[:, :1].max()


def test_errors_name_the_argument():
    with pytest.raises(ValueError, match="patches"):
        gist_batch(np.zeros((3, 10, 12)))
    with pytest.raises(ValueError, match="patches"):
        gist_batch(np.zeros((3, 4, 4)))
    with pytest.raises(ValueError, match="patch"):
        gist(np.zeros((3, 10, 10)))
    with pytest.raises(ValueError, match="non-negative"):
        prefilter(-np.ones((10, 10)))
