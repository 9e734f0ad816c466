"""Gabor filter bank applied by FFT convolution.

Part of the expanded feature pool (docs/design.md, "Terrain"; the paper's "Gabor filter outputs
(8 orientations and 5 scales)", after Fogel and Sagi 1989). The kernels are
the complex Gabor kernels of ``skimage.filters.gabor_kernel`` (same
parametrisation: frequency in cycles per pixel, orientation ``theta``,
octave bandwidth, support of ``n_stds`` standard deviations), and
:func:`gabor_responses` returns exactly what ``skimage.filters.gabor`` returns
(real and imaginary parts with ``mode='reflect'``), but computed with one FFT of
the image and one inverse FFT per kernel instead of a spatial convolution per
part, which is far faster for the bank's larger kernels (see ``benchmarks/``).
The kernels have rank one (:func:`gabor_factors`), so their spectra cost two
1-D FFTs each.

Orientation convention: with ``x`` the column and ``y`` the row coordinate
(rows grow downwards), the kernel of orientation ``theta`` oscillates along
the direction ``(cos theta, sin theta)``; it responds most to stripes whose
intensity varies along that direction (a wave vector at angle ``theta``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.fft as sfft

__all__ = [
    "GaborBank",
    "gabor_bank",
    "gabor_kernel",
    "gabor_factors",
    "gabor_responses",
    "gabor_magnitudes",
    "DEFAULT_FREQUENCIES",
]

#: Five scales, half an octave apart: wavelengths 4, 5.7, 8, 11.3 and 16 px
#: (0.4 m to 1.6 m at NEON's 10 cm pixels), so the coarsest still fits
#: comfortably in a 25 px cell.
DEFAULT_FREQUENCIES = tuple(0.25 / math.sqrt(2.0) ** k for k in range(5))


def _sigma_for_bandwidth(frequency: float, bandwidth: float) -> float:
    """Gaussian width of a Gabor kernel with the given octave bandwidth.

    The half-amplitude points of the frequency response lie ``bandwidth``
    octaves apart, which gives
    ``sigma = sqrt(ln 2 / 2) / pi * (2^b + 1) / (2^b - 1) / frequency``.
    """
    b = float(bandwidth)
    return math.sqrt(math.log(2.0) / 2.0) / math.pi * (2.0 ** b + 1) / (2.0 ** b - 1) / frequency


def gabor_factors(frequency: float, theta: float = 0.0, bandwidth: float = 1.0,
                  n_stds: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
    """The kernel of :func:`gabor_kernel` as an outer product ``ky[:, None] * kx``.

    An isotropic Gaussian envelope and a plane-wave carrier both factor into a
    function of ``y`` times a function of ``x``, and the support is square, so
    the truncated kernel has rank one. Its 2-D DFT is then the outer product of
    two 1-D DFTs, which is how :func:`gabor_responses` builds the kernel
    spectra.

    Returns
    -------
    ky, kx : (2 r + 1,) complex128 ndarrays
        ``ky[y + r] = exp(-y^2 / (2 sigma^2)) exp(2 pi i f y sin theta)`` and
        ``kx[x + r] = exp(-x^2 / (2 sigma^2)) exp(2 pi i f x cos theta) / (2 pi sigma^2)``.
    """
    if not 0.0 < frequency <= 0.5:
        raise ValueError(f"frequency: must lie in (0, 0.5] cycles per pixel, got {frequency}")
    sigma = _sigma_for_bandwidth(frequency, bandwidth)
    c, s = math.cos(theta), math.sin(theta)
    r = math.ceil(max(abs(n_stds * sigma * c), abs(n_stds * sigma * s), 1.0))
    t = np.arange(-r, r + 1, dtype=np.float64)
    envelope = np.exp(-t * t / (2.0 * sigma * sigma))
    ky = envelope * np.exp(2j * math.pi * frequency * s * t)
    kx = envelope * np.exp(2j * math.pi * frequency * c * t) / (2.0 * math.pi * sigma * sigma)
    return ky, kx


def gabor_kernel(frequency: float, theta: float = 0.0, bandwidth: float = 1.0,
                 n_stds: float = 3.0) -> np.ndarray:
    """Complex Gabor kernel (isotropic Gaussian envelope).

    ``g(x, y) = exp(-(x^2 + y^2) / (2 sigma^2)) / (2 pi sigma^2)
    * exp(2 pi i f (x cos theta + y sin theta))`` on the integer grid
    ``|x| <= r = ceil(max(n_stds sigma |cos theta|, n_stds sigma |sin theta|, 1))``
    (same for ``y``), the support ``skimage.filters.gabor_kernel`` uses when
    ``sigma_x == sigma_y``.

    Parameters
    ----------
    frequency : float
        Cycles per pixel, in (0, 0.5].
    theta : float
        Orientation in radians (module docstring).
    bandwidth : float
        Octave bandwidth; sets ``sigma`` (:func:`_sigma_for_bandwidth`).
    n_stds : float
        Half-size of the support in standard deviations.

    Returns
    -------
    kernel : (2 r + 1, 2 r + 1) complex128 ndarray
        Rows are ``y``, columns ``x``, centre at ``[r, r]``.
    """
    if not 0.0 < frequency <= 0.5:
        raise ValueError(f"frequency: must lie in (0, 0.5] cycles per pixel, got {frequency}")
    sigma = _sigma_for_bandwidth(frequency, bandwidth)
    c, s = math.cos(theta), math.sin(theta)
    r = math.ceil(max(abs(n_stds * sigma * c), abs(n_stds * sigma * s), 1.0))
    y, x = np.mgrid[-r:r + 1, -r:r + 1].astype(np.float64)
    along = x * c + y * s
    envelope = np.exp(-(x * x + y * y) / (2.0 * sigma * sigma)) / (2.0 * math.pi * sigma * sigma)
    return envelope * np.exp(2j * math.pi * frequency * along)


@dataclass(frozen=True)
class GaborBank:
    """A bank of Gabor kernels, scale-major.

    Attributes
    ----------
    frequencies : tuple of float
        One per scale, cycles per pixel.
    thetas : tuple of float
        One per orientation, radians.
    bandwidth, n_stds : float
        Kernel parameters (see :func:`gabor_kernel`).
    """

    frequencies: tuple
    thetas: tuple
    bandwidth: float = 1.0
    n_stds: float = 3.0

    @property
    def n_filters(self) -> int:
        return len(self.frequencies) * len(self.thetas)

    def kernels(self) -> list[np.ndarray]:
        """Kernels in order ``scale * n_orientations + orientation``."""
        return [gabor_kernel(f, t, self.bandwidth, self.n_stds)
                for f in self.frequencies for t in self.thetas]

    def factors(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Separable factors ``(ky, kx)`` of the kernels (:func:`gabor_factors`)."""
        return [gabor_factors(f, t, self.bandwidth, self.n_stds)
                for f in self.frequencies for t in self.thetas]


def gabor_bank(n_orientations: int = 8, frequencies=DEFAULT_FREQUENCIES,
               bandwidth: float = 1.0, n_stds: float = 3.0) -> GaborBank:
    """The expanded pool's bank: ``len(frequencies)`` scales x ``n_orientations``.

    Orientations are ``k pi / n_orientations``, ``k = 0 .. n - 1`` (a Gabor
    kernel's magnitude response is the same for ``theta`` and ``theta + pi``).
    """
    n = int(n_orientations)
    if n < 1:
        raise ValueError(f"n_orientations: must be positive, got {n_orientations}")
    freqs = tuple(float(f) for f in frequencies)
    if not freqs:
        raise ValueError("frequencies: need at least one scale")
    return GaborBank(freqs, tuple(k * math.pi / n for k in range(n)), float(bandwidth),
                     float(n_stds))


def _factor_spectrum(factor: np.ndarray, n: int) -> np.ndarray:
    """Length-``n`` DFT of a centred 1-D factor (centre moved to index 0)."""
    r = factor.shape[0] // 2
    embedded = np.zeros(n, dtype=np.complex128)
    embedded[np.arange(-r, r + 1) % n] = factor
    return sfft.fft(embedded)


def _iter_responses(gray, bank, dtype, workers):
    gray = np.asarray(gray)
    if gray.ndim != 2:
        raise ValueError(f"gray: expected a 2-D image, got shape {gray.shape}")
    rdtype = np.dtype(dtype)
    if rdtype not in (np.float32, np.float64):
        raise ValueError(f"dtype: must be float32 or float64, got {rdtype}")
    cdtype = np.complex64 if rdtype == np.float32 else np.complex128
    factors = bank.factors()
    radius = max(ky.shape[0] // 2 for ky, _ in factors)
    h, w = gray.shape
    fft_shape = tuple(sfft.next_fast_len(n + 2 * radius) for n in (h, w))
    padded = np.zeros(fft_shape, dtype=rdtype)
    padded[:h + 2 * radius, :w + 2 * radius] = np.pad(gray.astype(rdtype), radius,
                                                      mode="symmetric")
    spectrum = sfft.fft2(padded, workers=workers).astype(cdtype, copy=False)
    for ky, kx in factors:
        # rank-one kernel: its 2-D spectrum is an outer product of 1-D spectra
        col = _factor_spectrum(ky, fft_shape[0]).astype(cdtype)
        row = _factor_spectrum(kx, fft_shape[1]).astype(cdtype)
        product = spectrum * col[:, None]
        product *= row[None, :]
        full = sfft.ifft2(product, workers=workers, overwrite_x=True)
        yield full[radius:radius + h, radius:radius + w]


def gabor_responses(gray: np.ndarray, bank: GaborBank, *, dtype=np.float64,
                    workers: int | None = None) -> np.ndarray:
    """Complex responses of every filter of the bank, by FFT convolution.

    Equal (to rounding) to ``skimage.filters.gabor(gray, frequency, theta,
    bandwidth, n_stds=n_stds, mode='reflect')`` for each filter: the real part
    is the response to the kernel's real part, the imaginary part to its
    imaginary part. Boundary: the image is mirrored (``np.pad`` symmetric, the
    rule of ``ndimage``'s ``reflect``) by the largest kernel radius, and the FFT
    is large enough that no circular wrap-around reaches the output.

    Parameters
    ----------
    gray : (H, W) array
        Grey-level image.
    bank : GaborBank
    dtype : float32 or float64
        Precision of the FFTs (float32 is about twice as fast).
    workers : int, optional
        Threads for ``scipy.fft``.

    Returns
    -------
    responses : (F, H, W) complex ndarray
        ``F = bank.n_filters``, scale-major.
    """
    return np.stack(list(_iter_responses(gray, bank, dtype, workers)))


def gabor_magnitudes(gray: np.ndarray, bank: GaborBank, *, dtype=np.float32,
                     workers: int | None = None):
    """Yield ``|response|`` of each filter in turn, as ``(H, W)`` arrays.

    A generator, so that a caller pooling the maps never holds all ``F`` of
    them at once. Same computation as :func:`gabor_responses`.
    """
    for response in _iter_responses(gray, bank, dtype, workers):
        yield np.abs(response)
