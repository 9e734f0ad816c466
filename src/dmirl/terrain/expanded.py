"""The expanded feature pool (about 63,000 features per cell).

The paper's "Expanded Feature Pool" (docs/design.md, "Terrain"): Gabor filter outputs (8
orientations x 5 scales), colour histograms at several spatial granularities
and 512 GIST features, for LASSO DM-IRL when features vastly outnumber scored
trajectories. With the default parameters and 25 px cells the pool has
**63,056** columns, in five named blocks (:func:`expanded_feature_layout`):

==============  ======================================  ==================
block           what                                    columns
==============  ======================================  ==================
gabor_mean      40 filters x 281 regions, mean |g * Y|  40 x 281 = 11,240
gabor_std       40 filters x 281 regions, std |g * Y|   40 x 281 = 11,240
hist_joint      31 regions x (8 x 8 x 8) YCbCr bins     31 x 512 = 15,872
hist_marginal   252 regions x 3 channels x 32 bins      252 x 96 = 24,192
gist            4 scales x 8 orientations x 4 x 4       512
==============  ======================================  ==================

Regions (:func:`dmirl.terrain.histograms.region_set`) are windows of
``w x w`` cells centred on the cell, each cut into ``n x n`` sub-blocks, with
repeats removed: Gabor regions are the cell at ``n = 1..5`` (55), the 3 x 3
window at ``n = 1, 3, 15`` (209 new: 5 px blocks over the neighbourhood) and
the 5 x 5 window at ``n = 1, 5`` (17 new); marginal histograms the same
without the cell's uneven splits ``n = 2, 3, 4`` (26 + 209 + 17 = 252: every
edge on a 5 px grid, which keeps their counting table small); joint
histograms the cell at ``n = 1, 2`` (5), the 3 x 3 window at ``n = 1, 3``
(9 new) and the 5 x 5 window at ``n = 1, 5`` (17 new). Border
cells see a mirrored neighbourhood. GIST is computed on each cell's 3 x 3-cell
neighbourhood, block-averaged down to ``cell x cell`` pixels.

Every feature is finite and non-negative (means and standard deviations of
magnitudes, pixel fractions, GIST energies). Some histogram bins can be zero
for every cell of a given image (colours that do not occur): divide by column
maxima only where the maximum is positive.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import os
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .gabor import DEFAULT_FREQUENCIES, gabor_bank, gabor_magnitudes
from .gist import N_BLOCKS, N_ORIENTATIONS, N_SCALES, gist_batch
from .histograms import (
    DEFAULT_RANGES,
    RegionPooler,
    RegionSet,
    joint_bins,
    pad_image,
    quantize,
    region_set,
    rgb_to_ycbcr,
)

__all__ = [
    "ExpandedParams",
    "FeatureBlock",
    "expanded_features",
    "expanded_feature_layout",
    "describe_feature",
    "default_cache_dir",
    "feature_code_fingerprint",
    "FEATURE_VERSION",
]

#: Name of the cache-file format. Not the guard against stale files: the cache key
#: also hashes the source of every module that computes the features
#: (:func:`feature_code_fingerprint`), so any change to that code misses the cache.
FEATURE_VERSION = "expanded-1"

#: Modules whose code computes the pool (this one included); their source keys the cache.
_FEATURE_MODULES = ("expanded", "gabor", "gist", "histograms")


def _source_fingerprint(paths) -> str:
    """sha256 over the bytes of the given files (and their names), in the given order."""
    h = hashlib.sha256()
    for path in paths:
        path = Path(path)
        h.update(path.name.encode() + b"\0")
        h.update(path.read_bytes())
    return h.hexdigest()


@functools.lru_cache(maxsize=1)
def feature_code_fingerprint() -> str:
    """Hash of the code that computes the expanded pool: the source of its modules
    (:mod:`dmirl.terrain.expanded`, ``gabor``, ``gist``, ``histograms``) and the
    numpy and scipy versions whose FFTs and reductions it calls."""
    import scipy

    here = Path(__file__).resolve().parent
    h = hashlib.sha256(_source_fingerprint(here / f"{m}.py" for m in _FEATURE_MODULES).encode())
    h.update(f"numpy {np.__version__} scipy {scipy.__version__}".encode())
    return h.hexdigest()


@dataclass(frozen=True)
class ExpandedParams:
    """Every parameter of the expanded pool (all of them key the disk cache).

    Attributes
    ----------
    gabor_frequencies : tuple of float
        Cycles per pixel, one per scale (default: wavelengths 4 to 16 px).
    gabor_orientations : int
        Orientations ``k pi / n``.
    gabor_bandwidth, gabor_n_stds : float
        Kernel octave bandwidth and support (see :mod:`dmirl.terrain.gabor`).
    gabor_regions : tuple of (window, splits)
        Regions over which mean and std of each Gabor magnitude are taken.
    joint_bins : int
        Bins per channel of the joint YCbCr histogram (``joint_bins ** 3``).
    joint_regions : tuple of (window, splits)
    marginal_bins : int
        Bins of each per-channel (Y, Cb, Cr) histogram.
    marginal_regions : tuple of (window, splits)
    ycbcr_ranges : three (lo, hi) pairs
        Binning range of Y, Cb, Cr (out-of-range values go to the end bins).
    gist_window : int
        Odd number of cells: GIST is taken on the ``gist_window x gist_window``
        cell neighbourhood, block-averaged by ``gist_window`` to ``cell`` px.
    """

    gabor_frequencies: tuple = DEFAULT_FREQUENCIES
    gabor_orientations: int = 8
    gabor_bandwidth: float = 1.0
    gabor_n_stds: float = 3.0
    gabor_regions: tuple = ((1, (1, 2, 3, 4, 5)), (3, (1, 3, 15)), (5, (1, 5)))
    joint_bins: int = 8
    joint_regions: tuple = ((1, (1, 2)), (3, (1, 3)), (5, (1, 5)))
    marginal_bins: int = 32
    marginal_regions: tuple = ((1, (1, 5)), (3, (1, 3, 15)), (5, (1, 5)))
    ycbcr_ranges: tuple = DEFAULT_RANGES
    gist_window: int = 3

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), sort_keys=True)


@dataclass(frozen=True)
class FeatureBlock:
    """A named group of columns of the expanded pool.

    Attributes
    ----------
    name : str
    columns : slice
        Columns of the ``(S, D)`` feature matrix.
    shape : tuple of int
        ``features[:, columns].reshape(S, *shape)`` indexes the block by
        ``axes``.
    axes : tuple of str
    regions : RegionSet or None
        The regions of the ``"region"`` axis, if any.
    description : str
    """

    name: str
    columns: slice
    shape: tuple
    axes: tuple
    regions: RegionSet | None = field(default=None, repr=False)
    description: str = ""

    @property
    def size(self) -> int:
        return self.columns.stop - self.columns.start


def _check_cell(cell) -> int:
    if isinstance(cell, bool) or not isinstance(cell, (int, np.integer)) or cell < 1:
        raise ValueError(f"cell: must be a positive integer number of pixels, got {cell!r}")
    return int(cell)


def _check_params(p) -> None:
    if not isinstance(p, ExpandedParams):
        raise TypeError(f"params: expected ExpandedParams, got {type(p).__name__}")
    for name, low, high in (("joint_bins", 1, 64), ("marginal_bins", 1, 4096),
                            ("gist_window", 1, 99), ("gabor_orientations", 1, 360)):
        value = getattr(p, name)
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
                or not low <= value <= high:
            raise ValueError(f"params.{name}: must be an integer in {low}..{high}, got {value!r}")
    if p.gist_window % 2 == 0:
        raise ValueError(f"params.gist_window: must be odd, got {p.gist_window}")
    if len(p.ycbcr_ranges) != 3 or any(not lo < hi for lo, hi in p.ycbcr_ranges):
        raise ValueError(f"params.ycbcr_ranges: expected three (lo, hi) pairs with lo < hi, "
                         f"got {p.ycbcr_ranges!r}")
    if len(p.gabor_frequencies) < 1:
        raise ValueError("params.gabor_frequencies: need at least one scale")


def expanded_feature_layout(cell: int = 25, params: ExpandedParams | None = None
                            ) -> dict[str, FeatureBlock]:
    """Named column blocks of :func:`expanded_features`, in column order.

    Parameters
    ----------
    cell : int
        Cell size in pixels.
    params : ExpandedParams, optional
        Defaults to ``ExpandedParams()``.

    Returns
    -------
    layout : dict of str to FeatureBlock
        ``"gabor_mean"``, ``"gabor_std"``, ``"hist_joint"``,
        ``"hist_marginal"``, ``"gist"``; the slices tile ``0 .. D``.

    Examples
    --------
    >>> layout = expanded_feature_layout(25)
    >>> sum(b.size for b in layout.values())
    63056
    >>> layout["gist"].columns
    slice(62544, 63056, None)
    """
    cell = _check_cell(cell)
    p = params or ExpandedParams()
    _check_params(p)
    regions = {}
    for name in ("gabor_regions", "joint_regions", "marginal_regions"):
        try:
            regions[name] = region_set(cell, getattr(p, name))
        except ValueError as exc:
            raise ValueError(f"params.{name} with cell={cell}: {exc}; the default regions "
                             "need cells of at least 5 px") from None
    g_regions, j_regions = regions["gabor_regions"], regions["joint_regions"]
    m_regions = regions["marginal_regions"]
    n_scales, n_orient = len(p.gabor_frequencies), int(p.gabor_orientations)
    specs = [
        ("gabor_mean", (n_scales, n_orient, g_regions.n_regions),
         ("scale", "orientation", "region"), g_regions,
         "mean Gabor magnitude of the luminance over each region"),
        ("gabor_std", (n_scales, n_orient, g_regions.n_regions),
         ("scale", "orientation", "region"), g_regions,
         "standard deviation of the Gabor magnitude over each region"),
        ("hist_joint", (j_regions.n_regions, p.joint_bins, p.joint_bins, p.joint_bins),
         ("region", "Y", "Cb", "Cr"), j_regions,
         "fraction of the region's pixels in each joint YCbCr bin"),
        ("hist_marginal", (m_regions.n_regions, 3, p.marginal_bins),
         ("region", "channel", "bin"), m_regions,
         "fraction of the region's pixels in each Y, Cb, Cr bin"),
        ("gist", (N_SCALES, N_ORIENTATIONS, N_BLOCKS, N_BLOCKS),
         ("scale", "orientation", "block_row", "block_col"), None,
         f"GIST of the {p.gist_window} x {p.gist_window}-cell neighbourhood"),
    ]
    layout: dict[str, FeatureBlock] = {}
    start = 0
    for name, shape, axes, pooled_over, text in specs:
        size = math.prod(shape)
        layout[name] = FeatureBlock(name, slice(start, start + size), tuple(int(v) for v in shape),
                                    axes, pooled_over, text)
        start += size
    return layout


def _region_text(regions: RegionSet | None, i: int) -> str:
    assert regions is not None, "every block but gist is pooled over regions"
    window, split, a, b = regions.labels[i]
    where = "cell" if window == 1 else f"{window}x{window} window"
    return where if split == 1 else f"{where} block ({a}, {b}) of {split}x{split}"


def describe_feature(column: int, cell: int = 25, params: ExpandedParams | None = None) -> str:
    """Human-readable meaning of one column of :func:`expanded_features`.

    Useful for reading which features a sparse (LASSO) fit selected.

    Examples
    --------
    >>> describe_feature(0)
    'gabor_mean: scale 0 (4.0 px), orientation 0 (0 deg), cell'
    >>> describe_feature(63055)
    'gist: scale 3, orientation 7 (158 deg), block (3, 3)'
    """
    p = params or ExpandedParams()
    layout = expanded_feature_layout(cell, p)
    total = layout["gist"].columns.stop
    if isinstance(column, bool) or not isinstance(column, (int, np.integer)) \
            or not 0 <= column < total:
        raise ValueError(f"column: must be an integer in 0..{total - 1}, got {column!r}")
    for block in layout.values():
        if block.columns.start <= column < block.columns.stop:
            break
    idx = np.unravel_index(int(column) - block.columns.start, block.shape)
    idx = tuple(int(v) for v in idx)
    n_orient = block.shape[1] if block.name in ("gabor_mean", "gabor_std", "gist") else None
    if block.name in ("gabor_mean", "gabor_std"):
        s, o, r = idx
        wavelength = 1.0 / p.gabor_frequencies[s]
        return (f"{block.name}: scale {s} ({wavelength:.1f} px), orientation {o} "
                f"({round(180 * o / n_orient)} deg), {_region_text(block.regions, r)}")
    if block.name == "hist_joint":
        r, y, cb, cr = idx
        return f"hist_joint: bin (Y {y}, Cb {cb}, Cr {cr}), {_region_text(block.regions, r)}"
    if block.name == "hist_marginal":
        r, ch, b = idx
        return (f"hist_marginal: {('Y', 'Cb', 'Cr')[ch]} bin {b}, "
                f"{_region_text(block.regions, r)}")
    s, o, a, b = idx
    return f"gist: scale {s}, orientation {o} ({round(180 * o / n_orient)} deg), block ({a}, {b})"


def default_cache_dir() -> Path:
    """``$DMIRL_CACHE_DIR`` if set, else ``~/.cache/dmirl``."""
    env = os.environ.get("DMIRL_CACHE_DIR")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "dmirl"


def _cache_key(image: np.ndarray, cell: int, dtype: np.dtype, params: ExpandedParams,
               code: str | None = None) -> str:
    """Key of a cache entry: the code that computes it, its parameters and the image."""
    h = hashlib.sha256()
    h.update(FEATURE_VERSION.encode())
    h.update((feature_code_fingerprint() if code is None else code).encode())
    h.update(json.dumps({"shape": image.shape, "cell": cell, "dtype": dtype.str}).encode())
    h.update(params.to_json().encode())
    h.update(np.ascontiguousarray(image).tobytes())
    return h.hexdigest()[:40]


def _load_cached(path: Path, shape, dtype):
    try:
        arr = np.load(path, allow_pickle=False)
    except (OSError, ValueError):
        return None
    if arr.shape != shape or arr.dtype != dtype:
        return None
    return arr


def _save_atomic(path: Path, arr: np.ndarray) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.stem, suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as fh:
                np.save(fh, arr, allow_pickle=False)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
    except OSError as exc:  # a read-only or full disk must not stop the computation
        warnings.warn(f"cache_dir: could not write {path} ({exc}); features not cached",
                      RuntimeWarning, stacklevel=3)


def _check_image(image, cell: int) -> np.ndarray:
    arr = np.asarray(image)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise ValueError(f"image: expected an (H, W, 3) RGB array, got shape {arr.shape}")
    if arr.dtype != np.uint8:
        raise ValueError(f"image: expected dtype uint8 (RGB in 0..255), got {arr.dtype}; "
                         "convert with np.clip(x, 0, 255).astype(np.uint8)")
    h, w = arr.shape[:2]
    if h % cell or w % cell or h == 0 or w == 0:
        raise ValueError(f"image: height and width must be positive multiples of cell={cell}, "
                         f"got {h} x {w}")
    return arr


def _gist_patches(luminance: np.ndarray, cell: int, n_rows: int, n_cols: int, pad: int,
                  window: int) -> np.ndarray:
    """(S, cell, cell): each cell's window x window neighbourhood, block-averaged."""
    side = window * cell
    first = pad - (window // 2) * cell
    views = np.lib.stride_tricks.sliding_window_view(luminance, (side, side))
    views = views[first:first + n_rows * cell:cell, first:first + n_cols * cell:cell]
    patches = views.reshape(n_rows * n_cols, cell, window, cell, window)
    return patches.mean(axis=(2, 4), dtype=np.float32)


def expanded_features(image, cell: int = 25, *, cache_dir=None, dtype=np.float32,
                      params: ExpandedParams | None = None, workers: int | None = None
                      ) -> np.ndarray:
    """The expanded feature pool of every cell of an RGB image.

    Parameters
    ----------
    image : (H, W, 3) uint8 array
        RGB image; ``H`` and ``W`` multiples of ``cell``.
    cell : int
        Cell (state) size in pixels; the grid has ``H // cell`` rows and
        ``W // cell`` columns.
    cache_dir : str, Path, None or False
        Directory of the disk cache; ``None`` uses :func:`default_cache_dir`,
        ``False`` disables caching. Entries are ``.npy`` files keyed by a hash
        of the image bytes, ``cell``, ``dtype``, every field of ``params`` and
        the source of the code that computes them
        (:func:`feature_code_fingerprint`), so an edit of that code can never
        be hidden by a stale entry; they are written atomically (temporary
        file, then rename).
    dtype : float32 or float64
        Dtype of the result (float32 halves the memory: 341 MB for the
        default terrain). The FFTs run in float32 either way; region sums
        and histograms are accumulated in float64 or exactly.
    params : ExpandedParams, optional
        Pool parameters; defaults to ``ExpandedParams()``.
    workers : int, optional
        Threads for ``scipy.fft``.

    Returns
    -------
    features : (S, D) ndarray
        ``S = (H // cell) * (W // cell)``, row ``s = row * (W // cell) + col``
        (the state order of ``dmirl.mdp.grid_mdp``); ``D`` and the column
        blocks as in :func:`expanded_feature_layout` (63,056 by default).
        Finite and non-negative.
    """
    cell = _check_cell(cell)
    arr = _check_image(image, cell)
    dtype = np.dtype(dtype)
    if dtype not in (np.float32, np.float64):
        raise ValueError(f"dtype: must be float32 or float64, got {dtype}")
    p = params or ExpandedParams()
    layout = expanded_feature_layout(cell, p)
    n_rows, n_cols = arr.shape[0] // cell, arr.shape[1] // cell
    n_states = n_rows * n_cols
    n_features = layout["gist"].columns.stop

    path = None
    if cache_dir is not False:
        root = default_cache_dir() if cache_dir is None else Path(cache_dir).expanduser()
        path = root / f"expanded-{_cache_key(arr, cell, dtype, p)}.npy"
        cached = _load_cached(path, (n_states, n_features), dtype) if path.exists() else None
        if cached is not None:
            return cached

    out = _compute(arr, cell, n_rows, n_cols, layout, p, dtype, workers)
    if path is not None:
        _save_atomic(path, out)
    return out


def _block_view(out: np.ndarray, block: FeatureBlock, shape: tuple) -> np.ndarray:
    """A writable (S, *shape) view of a column block of ``out`` (never a copy)."""
    view = out[:, block.columns].reshape((out.shape[0],) + tuple(shape))
    if not np.shares_memory(view, out):  # reshape of a column slice stays a view
        raise RuntimeError(f"internal: block {block.name} view is a copy")
    return view


def _compute(arr, cell, n_rows, n_cols, layout, p, dtype, workers) -> np.ndarray:
    n_states = n_rows * n_cols
    gist_window = int(p.gist_window)
    blocks = layout.values()
    pad = max([b.regions.margin for b in blocks if b.regions is not None]
              + [(gist_window // 2) * cell])
    out = np.empty((n_states, layout["gist"].columns.stop), dtype=dtype)
    ycbcr = rgb_to_ycbcr(pad_image(arr, pad))  # (H + 2 pad, W + 2 pad, 3) float32
    luminance = np.ascontiguousarray(ycbcr[..., 0])

    # Gabor magnitudes: mean and std over every region, one filter at a time
    mean_block, std_block = layout["gabor_mean"], layout["gabor_std"]
    regions = mean_block.regions
    pooler = RegionPooler(regions, n_rows, n_cols, pad)
    areas = regions.areas.astype(np.float64)
    n_regions = regions.n_regions
    bank = gabor_bank(p.gabor_orientations, p.gabor_frequencies, p.gabor_bandwidth,
                      p.gabor_n_stds)
    for f, magnitude in enumerate(gabor_magnitudes(luminance, bank, dtype=np.float32,
                                                   workers=workers)):
        mean = pooler.sums(magnitude) / areas
        square = pooler.sums(np.square(magnitude)) / areas
        cols = slice(f * n_regions, (f + 1) * n_regions)
        out[:, mean_block.columns][:, cols] = mean
        out[:, std_block.columns][:, cols] = np.sqrt(np.maximum(square - mean * mean, 0.0))

    # joint YCbCr histogram: columns (region, Y, Cb, Cr)
    block = layout["hist_joint"]
    n_joint = p.joint_bins ** 3
    pooler = RegionPooler(block.regions, n_rows, n_cols, pad)
    pooler.histogram_fractions(joint_bins(ycbcr, p.joint_bins, p.ycbcr_ranges), n_joint,
                               out=_block_view(out, block, (block.regions.n_regions, n_joint)))

    # marginal Y, Cb, Cr histograms: columns (region, channel, bin); one
    # bincount with the channels' bins offset by channel * marginal_bins
    block = layout["hist_marginal"]
    nb = int(p.marginal_bins)
    pooler = RegionPooler(block.regions, n_rows, n_cols, pad)
    bins = np.stack([quantize(ycbcr[..., ch], nb, *p.ycbcr_ranges[ch]) + np.int16(ch * nb)
                     for ch in range(3)], axis=-1)
    pooler.histogram_fractions(bins, 3 * nb,
                               out=_block_view(out, block, (block.regions.n_regions, 3 * nb)))
    del bins

    # GIST of each cell's neighbourhood
    patches = _gist_patches(luminance, cell, n_rows, n_cols, pad, gist_window)
    out[:, layout["gist"].columns] = gist_batch(patches, dtype=np.float32, workers=workers)
    return out
