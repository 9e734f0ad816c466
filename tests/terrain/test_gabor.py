"""Gabor bank by FFT against direct spatial convolution."""

import math

import numpy as np
import pytest
import scipy.ndimage as ndi
import skimage.filters as skf

from dmirl.terrain.gabor import (
    DEFAULT_FREQUENCIES,
    gabor_bank,
    gabor_kernel,
    gabor_magnitudes,
    gabor_responses,
)


@pytest.fixture(scope="module")
def noise():
    return np.random.default_rng(0).random((30, 38)) * 255.0


def _pairs(bank):
    return [(f, t) for f in bank.frequencies for t in bank.thetas]


def test_default_bank_has_8_orientations_by_5_scales():
    bank = gabor_bank()
    assert bank.n_filters == 40
    assert len(bank.thetas) == 8 and len(bank.frequencies) == 5
    assert bank.frequencies == DEFAULT_FREQUENCIES
    np.testing.assert_allclose(1.0 / np.array(bank.frequencies), 4.0 * np.sqrt(2.0) ** np.arange(5))


def test_kernels_match_skimage_gabor_kernel():
    bank = gabor_bank()
    for (f, t), k in zip(_pairs(bank), bank.kernels()):
        ref = skf.gabor_kernel(f, theta=t, bandwidth=1.0, n_stds=3)
        assert k.shape == ref.shape
        np.testing.assert_allclose(k, ref, rtol=0, atol=1e-12 * np.abs(ref).max())


def test_fft_responses_match_skimage_spatial_gabor(noise):
    bank = gabor_bank()
    responses = gabor_responses(noise, bank, dtype=np.float64)
    assert responses.shape == (40,) + noise.shape
    for (f, t), got in zip(_pairs(bank), responses):
        real, imag = skf.gabor(noise, f, theta=t, bandwidth=1.0, n_stds=3, mode="reflect")
        ref = real + 1j * imag
        assert np.abs(got - ref).max() <= 1e-6 * np.abs(ref).max()


def test_fft_response_matches_ndimage_convolve_of_the_kernel(noise):
    bank = gabor_bank(frequencies=(0.1,), n_orientations=3)
    got = gabor_responses(noise, bank)
    for kernel, g in zip(bank.kernels(), got):
        ref = (ndi.convolve(noise, kernel.real, mode="reflect")
               + 1j * ndi.convolve(noise, kernel.imag, mode="reflect"))
        np.testing.assert_allclose(g, ref, rtol=0, atol=1e-9 * np.abs(ref).max())


def test_float32_magnitudes_agree_with_float64(noise):
    bank = gabor_bank()
    ref = np.abs(gabor_responses(noise, bank, dtype=np.float64))
    got = np.stack(list(gabor_magnitudes(noise, bank, dtype=np.float32)))
    assert got.dtype == np.float32
    assert np.abs(got - ref).max() <= 1e-5 * ref.max()


@pytest.mark.parametrize("k", range(8))
def test_stripes_excite_the_matching_orientation(k):
    theta = k * math.pi / 8
    y, x = np.mgrid[:96, :96].astype(float)
    stripes = 128 + 100 * np.cos(2 * math.pi * 0.125 * (x * math.cos(theta) + y * math.sin(theta)))
    bank = gabor_bank(frequencies=(0.125,))
    energy = [m[30:66, 30:66].mean() for m in gabor_magnitudes(stripes, bank, dtype=np.float64)]
    assert int(np.argmax(energy)) == k


def test_errors_name_the_argument():
    with pytest.raises(ValueError, match="gray"):
        gabor_responses(np.zeros((4, 4, 3)), gabor_bank())
    with pytest.raises(ValueError, match="frequency"):
        gabor_kernel(0.7)
    with pytest.raises(ValueError, match="n_orientations"):
        gabor_bank(0)
    with pytest.raises(ValueError, match="dtype"):
        gabor_responses(np.zeros((8, 8)), gabor_bank(), dtype=np.int32)


def test_kernels_are_outer_products_of_their_factors():
    bank = gabor_bank()
    for kernel, (ky, kx) in zip(bank.kernels(), bank.factors()):
        np.testing.assert_allclose(np.outer(ky, kx), kernel, rtol=0,
                                   atol=1e-14 * np.abs(kernel).max())
