"""Colour histograms and region pooling on the terrain's cell grid.

Part of the expanded feature pool (the paper: "colour histograms at
several spatial granularities"). Two ingredients live here:

* **Region sets.** A region is a rectangle placed relative to a cell: a
  *window* of ``w x w`` cells centred on the cell (``w`` odd), split into an
  ``n x n`` grid of sub-blocks. ``w = 1`` pools inside the cell (a spatial
  pyramid when several ``n`` are given); ``w = 3, 5`` pool the cell's
  neighbourhood. :func:`region_set` builds the deduplicated list of such
  rectangles; :func:`region_sums` and :func:`region_histograms` evaluate them
  for every cell at once.
* **Colour histograms** in YCbCr (ITU-R BT.601, full range, as in JPEG): joint
  ``Y x Cb x Cr`` histograms and per-channel marginal histograms, each
  normalised to the fraction of the region's pixels.

Everything is vectorised over cells and regions: pixels are first reduced to
the *elementary grid* (the partition of the image by every region edge), by
``np.add.reduceat`` for real-valued maps and by one ``np.bincount`` on
``block_index * n_bins + bin`` for histograms; a summed-area table over the
elementary grid then gives any region's sum from four look-ups. Counts stay
integers, so histograms are exact.

Conventions: an image of ``H x W`` pixels with cell size ``C`` has
``n_rows = H // C`` by ``n_cols = W // C`` cells, and cell ``(r, c)`` is state
``s = r * n_cols + c`` (row-major, like ``dmirl.mdp.grid_mdp``). Functions that
need pixels outside the image take an image already padded by ``pad`` pixels
on every side (see :func:`pad_image`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

__all__ = [
    "RegionSet",
    "region_set",
    "pad_image",
    "RegionPooler",
    "region_sums",
    "region_histograms",
    "rgb_to_ycbcr",
    "quantize",
    "joint_bins",
    "DEFAULT_RANGES",
]

#: Value ranges used to bin Y, Cb and Cr (values outside are clipped into the
#: end bins). Chroma of natural aerial imagery rarely leaves [64, 192): on the
#: NEON road image Cb spans 80-165 and Cr 93-155 (0th-100th percentile), so a
#: full [0, 256) range would leave most chroma bins empty.
DEFAULT_RANGES = ((0.0, 256.0), (64.0, 192.0), (64.0, 192.0))


@dataclass(frozen=True)
class RegionSet:
    """Rectangles placed relative to a cell, shared by every cell.

    Attributes
    ----------
    cell : int
        Cell size in pixels.
    rects : (R, 4) int ndarray
        Row ``i`` is ``(y0, y1, x0, x1)``: region ``i`` of the cell whose
        top-left pixel is ``(Y, X)`` covers rows ``Y + y0 .. Y + y1 - 1`` and
        columns ``X + x0 .. X + x1 - 1``. Offsets may be negative (context
        above or left of the cell).
    labels : tuple of (int, int, int, int)
        ``(window, split, i, j)`` for each region: sub-block ``(i, j)`` of the
        ``split x split`` grid over the ``window x window``-cell window.
    margin : int
        Pixels of context the regions need beyond the cell on any side.
    """

    cell: int
    rects: np.ndarray
    labels: tuple

    @property
    def n_regions(self) -> int:
        return int(self.rects.shape[0])

    @property
    def margin(self) -> int:
        r = self.rects
        return int(max(0, -r[:, 0].min(), -r[:, 2].min(),
                       r[:, 1].max() - self.cell, r[:, 3].max() - self.cell))

    @property
    def areas(self) -> np.ndarray:
        """(R,) int ndarray: pixels in each region."""
        r = self.rects
        return (r[:, 1] - r[:, 0]) * (r[:, 3] - r[:, 2])


def region_set(cell: int, spec: Sequence[tuple[int, Sequence[int]]]) -> RegionSet:
    """Deduplicated rectangles of a window / split specification.

    Parameters
    ----------
    cell : int
        Cell size in pixels.
    spec : sequence of (window, splits)
        ``window`` is an odd number of cells (1 = the cell itself, 3 = the
        cell and its 8 neighbours, ...); ``splits`` lists the grid sizes ``n``
        into which that window is cut (``n x n`` sub-blocks, with pixel edges
        at ``floor(k * window * cell / n)``).

    Returns
    -------
    RegionSet
        Regions in the order of ``spec``, each grid row-major; a rectangle that
        repeats an earlier one (e.g. the centre of a 3-window split 3 is the
        cell itself) is kept only once, at its first occurrence.

    Examples
    --------
    >>> region_set(25, [(1, (1, 2)), (3, (1, 3))]).n_regions   # 1+4 + 1+8
    14
    """
    cell = int(cell)
    if cell < 1:
        raise ValueError(f"cell: must be a positive number of pixels, got {cell}")
    seen: dict[tuple[int, int, int, int], int] = {}
    rects: list[tuple[int, int, int, int]] = []
    labels: list[tuple[int, int, int, int]] = []
    for window, splits in spec:
        window = int(window)
        if window < 1 or window % 2 == 0:
            raise ValueError(f"spec: window must be a positive odd number of cells, got {window}")
        extent = window * cell
        origin = -(window // 2) * cell
        for n in splits:
            n = int(n)
            if not 1 <= n <= extent:
                raise ValueError(
                    f"spec: split {n} of a {window}-cell window must lie in 1..{extent} "
                    f"(window of {extent} px with cell={cell})")
            edges = origin + (np.arange(n + 1) * extent) // n
            for i in range(n):
                for j in range(n):
                    rect = (int(edges[i]), int(edges[i + 1]), int(edges[j]), int(edges[j + 1]))
                    if rect in seen:
                        continue
                    seen[rect] = len(rects)
                    rects.append(rect)
                    labels.append((window, n, i, j))
    return RegionSet(cell=cell, rects=np.asarray(rects, dtype=np.int64).reshape(-1, 4),
                     labels=tuple(labels))


def pad_image(image: np.ndarray, pad: int) -> np.ndarray:
    """Mirror-pad the two spatial axes by ``pad`` pixels (edge pixel repeated).

    ``mode='symmetric'`` is the same boundary rule as ``scipy.ndimage``'s
    ``mode='reflect'`` and ``skimage.filters.gabor``'s default, so features of
    border cells see a mirrored neighbourhood instead of zeros.
    """
    width = [(pad, pad), (pad, pad)] + [(0, 0)] * (image.ndim - 2)
    return np.pad(image, width, mode="symmetric")


class RegionPooler:
    """Region sums for one region set on one padded cell grid.

    Holds the elementary grid (the partition of the padded image by every
    region edge) and, for every cell and region, the positions of the region's
    edges in it, so that many maps can be pooled at the cost of one pass each.

    Parameters
    ----------
    regions : RegionSet
    n_rows, n_cols : int
        Cells of the unpadded image.
    pad : int
        Padding of the maps on each side; at least ``regions.margin``.
    """

    #: the two 0/1 block-summing matrices of the last dtype (set by ``sums``)
    _matrices: tuple[Any, Any]

    def __init__(self, regions: RegionSet, n_rows: int, n_cols: int, pad: int):
        if pad < regions.margin:
            raise ValueError(f"pad: the regions need {regions.margin} px of context, got pad={pad}")
        self.regions = regions
        self.n_rows, self.n_cols, self.pad = int(n_rows), int(n_cols), int(pad)
        cell = regions.cell
        self.shape = (2 * pad + n_rows * cell, 2 * pad + n_cols * cell)
        rects = regions.rects
        rows = pad + cell * np.arange(n_rows)
        cols = pad + cell * np.arange(n_cols)
        y_edges = rows[:, None, None] + rects[None, :, :2]  # (n_rows, R, 2)
        x_edges = cols[:, None, None] + rects[None, :, 2:]  # (n_cols, R, 2)
        self.cuts_y = np.unique(y_edges)
        self.cuts_x = np.unique(x_edges)
        iy = np.searchsorted(self.cuts_y, y_edges)
        ix = np.searchsorted(self.cuts_x, x_edges)
        # corners as flat indices into the (ny + 1, nx + 1) summed-area table,
        # shape (S, R) with state s = r * n_cols + c
        width = self.cuts_x.size
        y0, y1 = iy[:, None, :, 0] * width, iy[:, None, :, 1] * width
        x0, x1 = ix[None, :, :, 0], ix[None, :, :, 1]
        n_states, n_regions = n_rows * n_cols, regions.n_regions
        self._corner_index = [np.ascontiguousarray(np.broadcast_to(a, (n_rows, n_cols, n_regions))
                                                   .reshape(n_states, n_regions))
                              for a in (y1 + x1, y0 + x1, y1 + x0, y0 + x0)]
        # 0/1 matrices summing pixel rows / columns into elementary blocks
        by = np.repeat(np.arange(self.cuts_y.size - 1), np.diff(self.cuts_y))
        bx = np.repeat(np.arange(self.cuts_x.size - 1), np.diff(self.cuts_x))
        self._row_blocks = (by, bx)

    @property
    def n_states(self) -> int:
        return self.n_rows * self.n_cols

    def _check(self, shape, name):
        if tuple(shape[:2]) != self.shape:
            cell = self.regions.cell
            raise ValueError(
                f"{name}: expected a padded map of {self.shape[0]} x {self.shape[1]} pixels "
                f"({self.n_rows} x {self.n_cols} cells of {cell} px plus pad={self.pad} on "
                f"each side), got {shape[0]} x {shape[1]}")

    def _span(self, values):
        cy, cx = self.cuts_y, self.cuts_x
        return values[cy[0]:cy[-1], cx[0]:cx[-1]]

    def _block_matrices(self, dtype):
        by, bx = self._row_blocks
        rows = sp.csr_matrix((np.ones(by.size, dtype), (by, np.arange(by.size))),
                             shape=(self.cuts_y.size - 1, by.size))
        cols = sp.csc_matrix((np.ones(bx.size, dtype), (np.arange(bx.size), bx)),
                             shape=(bx.size, self.cuts_x.size - 1))
        return rows, cols

    def _gather(self, table, out=None, scale=None):
        """(S, R[, B]) region sums from a summed-area table, optionally into ``out``."""
        flat = table.reshape((-1,) + table.shape[2:])
        i11, i01, i10, i00 = self._corner_index
        if table.ndim == 2:
            return flat[i11] - flat[i01] - flat[i10] + flat[i00]
        n_regions = self.regions.n_regions
        if out is None:
            out = np.empty((self.n_states, n_regions) + table.shape[2:], dtype=table.dtype)
        for r in range(n_regions):
            vals = (np.take(flat, i11[:, r], axis=0) - np.take(flat, i01[:, r], axis=0)
                    - np.take(flat, i10[:, r], axis=0) + np.take(flat, i00[:, r], axis=0))
            if scale is not None:
                vals *= scale[r]
            out[:, r] = vals
        return out

    def sums(self, values: np.ndarray) -> np.ndarray:
        """(S, R) float64 region sums of a (H', W') map.

        Pixels are summed into elementary blocks in the map's own precision
        (a block holds a few pixels, summed by two sparse 0/1 matrix products),
        the summed-area table is float64.
        """
        values = np.asarray(values)
        self._check(values.shape, "values")
        if values.ndim != 2:
            raise ValueError(f"values: expected a 2-D map, got shape {values.shape}")
        if values.dtype.kind != "f":
            values = values.astype(np.float64)
        if getattr(self, "_matrices", None) is None or self._matrices[0].dtype != values.dtype:
            self._matrices = self._block_matrices(values.dtype)
        rows, cols = self._matrices
        blocks = np.asarray((rows @ self._span(values)) @ cols)
        return self._gather(_summed_area(blocks, np.float64))

    def _count_table(self, bins, n_bins, dtype):
        bins = np.asarray(bins)
        self._check(bins.shape, "bins")
        if bins.ndim not in (2, 3):
            raise ValueError(f"bins: expected an (H, W) or (H, W, K) map of bin indices, "
                             f"got shape {bins.shape}")
        cy, cx = self.cuts_y, self.cuts_x
        span = self._span(bins)
        if span.size and (span.min() < 0 or span.max() >= n_bins):
            raise ValueError(f"bins: indices must lie in 0..{n_bins - 1}")
        # elementary block of every pixel row and column, then one bincount
        by, bx = self._row_blocks
        nbx = cx.size - 1
        block = by[:, None] * (nbx * n_bins) + bx[None, :] * n_bins
        index = block[..., None] + span if span.ndim == 3 else block + span
        counts = np.bincount(index.ravel(), minlength=(cy.size - 1) * nbx * n_bins)
        return _summed_area(counts.reshape(cy.size - 1, nbx, n_bins), dtype)

    def histograms(self, bins: np.ndarray, n_bins: int) -> np.ndarray:
        """(S, R, n_bins) int64 pixel counts per bin.

        ``bins`` is an (H', W') map of bin indices, or (H', W', K) when each
        pixel counts once in each of K bins (e.g. one per colour channel, with
        the channels' bins offset so they do not collide).
        """
        return self._gather(self._count_table(bins, n_bins, np.int64))

    def histogram_fractions(self, bins: np.ndarray, n_bins: int, out: np.ndarray | None = None
                            ) -> np.ndarray:
        """Counts divided by region area, as float32, optionally into ``out``.

        ``out`` may be a strided (S, R, n_bins) view of a larger array (for
        example a column block of the feature matrix); it is filled in place.
        Counts stay exact: float32 holds integers up to 2**24, and larger
        images fall back to float64 tables.
        """
        per_pixel = bins.shape[2] if np.ndim(bins) == 3 else 1
        exact32 = self.shape[0] * self.shape[1] * per_pixel < 2 ** 24
        table = self._count_table(bins, n_bins, np.float32 if exact32 else np.float64)
        scale = (1.0 / self.regions.areas).astype(table.dtype)
        if out is None:
            out = np.empty((self.n_states, self.regions.n_regions, n_bins), dtype=np.float32)
        return self._gather(table, out=out, scale=scale)


def _summed_area(blocks: np.ndarray, dtype) -> np.ndarray:
    """Summed-area table with a leading zero row and column."""
    table = np.zeros((blocks.shape[0] + 1, blocks.shape[1] + 1) + blocks.shape[2:], dtype=dtype)
    np.cumsum(blocks, axis=0, dtype=dtype, out=table[1:, 1:])
    np.cumsum(table[1:, 1:], axis=1, dtype=dtype, out=table[1:, 1:])
    return table


def region_sums(values: np.ndarray, regions: RegionSet, n_rows: int, n_cols: int,
                pad: int) -> np.ndarray:
    """Sum of a real-valued map over every region of every cell.

    Parameters
    ----------
    values : (H + 2 pad, W + 2 pad) array
        A per-pixel map of the padded image (``H = n_rows * cell``).
    regions : RegionSet
        Rectangles relative to each cell.
    n_rows, n_cols : int
        Cells of the unpadded image.
    pad : int
        Padding of ``values`` on each side; at least ``regions.margin``.

    Returns
    -------
    sums : (S, R) float64 ndarray
        ``sums[s, i]`` is the sum of ``values`` over region ``i`` of cell ``s``
        (row-major cell order). Divide by ``regions.areas`` for means.
    """
    return RegionPooler(regions, n_rows, n_cols, pad).sums(values)


def region_histograms(bins: np.ndarray, n_bins: int, regions: RegionSet, n_rows: int,
                      n_cols: int, pad: int) -> np.ndarray:
    """Pixel counts per bin over every region of every cell.

    Parameters
    ----------
    bins : (H + 2 pad, W + 2 pad) int array
        Bin index in ``0 .. n_bins - 1`` of every pixel of the padded image.
    n_bins : int
        Number of bins.
    regions, n_rows, n_cols, pad
        As in :func:`region_sums`.

    Returns
    -------
    counts : (S, R, n_bins) int64 ndarray
        ``counts[s, i, b]`` pixels of region ``i`` of cell ``s`` fall in bin
        ``b``; ``counts[s, i].sum() == regions.areas[i]``.
    """
    return RegionPooler(regions, n_rows, n_cols, pad).histograms(bins, n_bins)


def rgb_to_ycbcr(image: np.ndarray) -> np.ndarray:
    """Full-range ITU-R BT.601 YCbCr (the JPEG convention), as float32.

    Parameters
    ----------
    image : (..., 3) uint8 or float array
        RGB with values in [0, 255].

    Returns
    -------
    ycbcr : (..., 3) float32 ndarray
        ``Y = 0.299 R + 0.587 G + 0.114 B`` in [0, 255]; ``Cb``, ``Cr`` centred
        on 128, in [0, 255].
    """
    rgb = np.asarray(image, dtype=np.float32)
    m = np.array([[0.299, 0.587, 0.114],
                  [-0.168736, -0.331264, 0.5],
                  [0.5, -0.418688, -0.081312]], dtype=np.float32)
    out = rgb @ m.T
    out[..., 1:] += np.float32(128.0)
    return out


def quantize(values: np.ndarray, n_bins: int, lo: float, hi: float) -> np.ndarray:
    """Uniform bin index of each value in ``[lo, hi)``, clipped to the end bins.

    Returns
    -------
    index : int16 ndarray, same shape as ``values``, in ``0 .. n_bins - 1``.
    """
    scaled = (np.asarray(values, dtype=np.float64) - lo) * (n_bins / (hi - lo))
    return np.clip(np.floor(scaled), 0, n_bins - 1).astype(np.int16)


def joint_bins(ycbcr: np.ndarray, n_per_channel: int,
               ranges: Sequence[tuple[float, float]] = DEFAULT_RANGES) -> np.ndarray:
    """Joint bin index ``(y * n + cb) * n + cr`` of every pixel.

    Parameters
    ----------
    ycbcr : (..., 3) array
        From :func:`rgb_to_ycbcr`.
    n_per_channel : int
        Bins per channel (``n ** 3`` joint bins in all).
    ranges : three (lo, hi) pairs
        Binning range per channel.

    Returns
    -------
    index : int32 ndarray of shape ``ycbcr.shape[:-1]``.
    """
    n = int(n_per_channel)
    q = [quantize(ycbcr[..., k], n, *ranges[k]).astype(np.int32) for k in range(3)]
    return (q[0] * n + q[1]) * n + q[2]
