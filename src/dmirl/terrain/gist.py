"""GIST descriptor (Oliva and Torralba 2001), in numpy, batched over patches.

Part of the expanded feature pool (the paper: "512 GIST features"). The
descriptor of a grey-level patch follows the construction of Oliva and
Torralba's "spatial envelope" and of its widely used reference implementation:

1. **Prefilter** (whitening and local contrast normalisation): take
   ``log(1 + I)``, mirror-pad by ``w = 5`` px, subtract a Gaussian low-pass
   ``exp(-(fx^2 + fy^2) / s^2)`` with ``s = fc / sqrt(ln 2)``, ``fc = 4``
   cycles per (padded) patch, divide by ``0.2 +`` the square root of the
   low-passed squared result, and crop back. A constant patch becomes exactly
   zero.
2. **Filter** with ``4 scales x 8 orientations`` transfer functions defined in
   the frequency domain,
   ``G(f, t) = exp(-10 * 0.35 * (|f| / f_s - 1)^2 - 2 pi * (t - theta_o)^2)``,
   with centre frequencies ``f_s = 0.3 / 1.85^s`` cycles per pixel
   (``s = 0..3``), orientations ``theta_o = o pi / 8`` and ``t`` the angle of the
   frequency vector (wrapped to the nearest copy of ``theta_o``), after
   mirror-padding the patch by about 1/8 of its size against wrap-around.
3. **Pool** the magnitude of each filter's response over a ``4 x 4`` grid of
   blocks of the patch: ``32 x 16 = 512`` numbers.

Orientation ``o`` responds to image variation along the direction
``(cos theta_o, sin theta_o)`` with ``x`` the column and ``y`` the row (rows grow
downwards), the same convention as :mod:`dmirl.terrain.gabor`. Output order is
``(scale, orientation, block_row, block_col)``, row-major (the reference
MATLAB code orders the 16 blocks column-major).

:func:`gist_batch` computes the descriptors of a stack of equally sized
patches with one FFT over the stack per step; :func:`gist` is the single-patch
version (a batch of one).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.fft as sfft

__all__ = ["gist", "gist_batch", "gist_transfer_functions", "prefilter",
           "N_SCALES", "N_ORIENTATIONS", "N_BLOCKS", "GIST_DIM"]

N_SCALES = 4
N_ORIENTATIONS = 8
N_BLOCKS = 4
GIST_DIM = N_SCALES * N_ORIENTATIONS * N_BLOCKS * N_BLOCKS  # 512

_PREFILTER_PAD = 5
_PREFILTER_FC = 4.0
_CONTRAST_FLOOR = 0.2


def _even_fast_len(n: int) -> int:
    m = sfft.next_fast_len(int(n))
    while m % 2:
        m = sfft.next_fast_len(m + 1)
    return m


def _symmetric_pad_stack(stack: np.ndarray, before: int, after: int) -> np.ndarray:
    return np.pad(stack, [(0, 0), (before, after), (before, after)], mode="symmetric")


def _integer_frequencies(n: int) -> np.ndarray:
    """(n,) FFT frequency index in cycles per n samples, in FFT order."""
    return np.fft.fftfreq(n, d=1.0 / n)


def prefilter(patches: np.ndarray, *, dtype=np.float64,
              workers: int | None = None) -> np.ndarray:
    """Whitening and local contrast normalisation of a stack of patches (step 1).

    Parameters
    ----------
    patches : (N, P, P) or (P, P) array
        Grey levels, non-negative (the reference works on [0, 255]).
    dtype : float32 or float64
        Working precision.
    workers : int, optional
        Threads for ``scipy.fft``.

    Returns
    -------
    out : same shape, ``dtype`` ndarray
        Zero where the patch is locally constant.
    """
    x = np.asarray(patches, dtype=dtype)
    single = x.ndim == 2
    if single:
        x = x[None]
    if x.ndim != 3 or x.shape[1] != x.shape[2]:
        raise ValueError(f"patches: expected (N, P, P) square patches, got shape {np.shape(patches)}")
    if np.any(x < 0):
        raise ValueError("patches: grey levels must be non-negative (log(1 + I) is taken)")
    p = x.shape[1]
    w = _PREFILTER_PAD
    n = _even_fast_len(p + 2 * w)
    padded = _symmetric_pad_stack(np.log1p(x), w, n - p - w)
    f = _integer_frequencies(n)
    s1 = _PREFILTER_FC / math.sqrt(math.log(2.0))
    lowpass = np.exp(-(f[:, None] ** 2 + f[None, :] ** 2) / (s1 * s1)).astype(x.dtype)
    spectrum = sfft.fft2(padded, workers=workers)
    white = padded - sfft.ifft2(spectrum * lowpass, workers=workers).real
    energy = sfft.ifft2(sfft.fft2(white * white, workers=workers) * lowpass, workers=workers)
    out = white / (_CONTRAST_FLOOR + np.sqrt(np.abs(energy)))
    out = out[:, w:w + p, w:w + p]
    return out[0] if single else out


def gist_transfer_functions(n: int) -> np.ndarray:
    """The 32 frequency-domain filters of step 2 on an ``n x n`` FFT grid.

    Returns
    -------
    G : (32, n, n) float64 ndarray
        ``G[s * 8 + o]`` in FFT order (zero frequency at ``[0, 0]``); row index
        is the vertical frequency ``fy``, column the horizontal ``fx``.
    """
    f = _integer_frequencies(n) / n  # cycles per pixel
    fy, fx = np.meshgrid(f, f, indexing="ij")
    radius = np.hypot(fx, fy)
    angle = np.arctan2(fy, fx)
    out = np.empty((N_SCALES * N_ORIENTATIONS, n, n))
    for s in range(N_SCALES):
        f0 = 0.3 / 1.85 ** s
        radial = -10.0 * 0.35 * (radius / f0 - 1.0) ** 2
        for o in range(N_ORIENTATIONS):
            theta = o * math.pi / N_ORIENTATIONS
            d = np.mod(angle - theta + math.pi, 2.0 * math.pi) - math.pi
            out[s * N_ORIENTATIONS + o] = np.exp(radial - 2.0 * math.pi * d * d)
    return out


def _block_matrix(p: int, n_blocks: int) -> np.ndarray:
    """(n_blocks, p) averaging matrix: row b is the mean over block b."""
    edges = (np.arange(n_blocks + 1) * p) // n_blocks
    m = np.zeros((n_blocks, p))
    for b in range(n_blocks):
        m[b, edges[b]:edges[b + 1]] = 1.0 / (edges[b + 1] - edges[b])
    return m


def gist_batch(patches: np.ndarray, *, dtype=np.float32, chunk: int = 256,
               workers: int | None = None) -> np.ndarray:
    """GIST descriptors of a stack of square grey-level patches.

    Parameters
    ----------
    patches : (N, P, P) array
        Grey levels in [0, 255] (``P >= 8``).
    dtype : float32 or float64
        Precision of the filtering FFTs and of the result.
    chunk : int
        Patches per FFT batch (bounds the working memory to about
        ``chunk * 100 KB`` for ``P = 75``).
    workers : int, optional
        Threads for ``scipy.fft``.

    Returns
    -------
    descriptors : (N, 512) ndarray
        Non-negative; column ``((s * 8 + o) * 4 + i) * 4 + j`` is the mean
        response magnitude of scale ``s``, orientation ``o`` over block
        ``(i, j)`` of the patch (module docstring).
    """
    x = np.asarray(patches)
    if x.ndim != 3 or x.shape[1] != x.shape[2]:
        raise ValueError(f"patches: expected (N, P, P) square patches, got shape {x.shape}")
    p = x.shape[1]
    if p < 2 * N_BLOCKS:
        raise ValueError(f"patches: need at least {2 * N_BLOCKS} px per side, got {p}")
    rdtype = np.dtype(dtype)
    if rdtype not in (np.float32, np.float64):
        raise ValueError(f"dtype: must be float32 or float64, got {rdtype}")
    cdtype = np.complex64 if rdtype == np.float32 else np.complex128
    border = max(1, math.ceil(p / 8))
    n = _even_fast_len(p + 2 * border)
    transfer = gist_transfer_functions(n).astype(rdtype)
    blocks = _block_matrix(p, N_BLOCKS).astype(rdtype)
    out = np.empty((x.shape[0], N_SCALES * N_ORIENTATIONS, N_BLOCKS, N_BLOCKS), dtype=rdtype)
    for start in range(0, x.shape[0], max(1, int(chunk))):
        stop = min(start + max(1, int(chunk)), x.shape[0])
        white = prefilter(x[start:stop], dtype=rdtype, workers=workers)
        padded = _symmetric_pad_stack(white, border, n - p - border)
        spectrum = sfft.fft2(padded, workers=workers).astype(cdtype, copy=False)
        for k in range(transfer.shape[0]):
            response = sfft.ifft2(spectrum * transfer[k], workers=workers, overwrite_x=True)
            magnitude = np.abs(response[:, border:border + p, border:border + p])
            out[start:stop, k] = blocks @ magnitude @ blocks.T
    return out.reshape(x.shape[0], GIST_DIM)


def gist(patch: np.ndarray, *, dtype=np.float64) -> np.ndarray:
    """GIST descriptor of one square grey-level patch: ``(512,)`` ndarray.

    See :func:`gist_batch` for the layout.
    """
    patch = np.asarray(patch)
    if patch.ndim != 2:
        raise ValueError(f"patch: expected a 2-D grey-level patch, got shape {patch.shape}")
    return gist_batch(patch[None], dtype=dtype)[0]
