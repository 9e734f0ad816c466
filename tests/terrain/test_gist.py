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


def _gist_from_the_definition(patch):
    """The module docstring's three steps, written out for one 32 x 32 patch with
    numpy.fft and explicit loops (no code shared with dmirl.terrain.gist)."""
    P = 32
    # 1. prefilter: log, mirror-pad 5, Gaussian low-pass with fc = 4 cycles per patch
    n1 = P + 10  # 42 = 2 * 3 * 7 is already an even fast FFT length
    img = np.pad(np.log1p(patch), 5, mode="symmetric")
    f = np.fft.fftfreq(n1) * n1
    s1 = 4.0 / math.sqrt(math.log(2.0))
    low = np.exp(-(f[:, None] ** 2 + f[None, :] ** 2) / s1 ** 2)
    white = img - np.fft.ifft2(np.fft.fft2(img) * low).real
    local = np.sqrt(np.abs(np.fft.ifft2(np.fft.fft2(white ** 2) * low)))
    pre = (white / (0.2 + local))[5:5 + P, 5:5 + P]
    # 2. filter: 4 scales x 8 orientations after a mirror pad of P / 8 = 4 px
    n2 = P + 8  # 40, even and fast
    spec = np.fft.fft2(np.pad(pre, 4, mode="symmetric"))
    fr = np.fft.fftfreq(n2)
    out = []
    for s in range(4):
        for o in range(8):
            theta = o * math.pi / 8
            G = np.empty((n2, n2))
            for i in range(n2):
                for j in range(n2):
                    fy, fx = fr[i], fr[j]
                    d = math.atan2(fy, fx) - theta
                    d = (d + math.pi) % (2 * math.pi) - math.pi
                    G[i, j] = math.exp(-3.5 * (math.hypot(fx, fy) / (0.3 / 1.85 ** s) - 1) ** 2
                                       - 2 * math.pi * d * d)
            mag = np.abs(np.fft.ifft2(spec * G))[4:4 + P, 4:4 + P]
            # 3. pool over a 4 x 4 grid of 8 x 8 blocks, row-major
            out.extend(mag[8 * bi:8 * bi + 8, 8 * bj:8 * bj + 8].mean()
                       for bi in range(4) for bj in range(4))
    return np.array(out)


def test_gist_matches_its_definition_written_out():
    patches = np.random.default_rng(1).random((3, 32, 32)) * 255
    patches[2] = _stripes(32, 0.15, 0.7)
    want = np.stack([_gist_from_the_definition(p) for p in patches])
    np.testing.assert_allclose(gist(patches[0]), want[0], rtol=1e-9, atol=1e-12)
    batch = gist_batch(patches, dtype=np.float64, chunk=2)
    np.testing.assert_allclose(batch, want, rtol=1e-9, atol=1e-12)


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
