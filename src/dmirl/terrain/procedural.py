"""Seeded procedural terrains: roads, fields, tree clumps, shrubs and dirt, rendered with texture.

For tests and scaling studies (grids up to 1000 x 1000 cells): the generator
works in pixels, ``cell`` pixels per cell side, so a big grid should use a small
cell (a 1000 x 1000 grid at ``cell=2`` is a 2000 x 2000 image, 12 MB; at the
default 25 it would be 1.9 GB and is refused above ``max_pixels``). Sizes of the
scene's objects are given in cells, so a terrain looks the same at any cell size,
only coarser.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.interpolate import CubicSpline

from .._validation import check_rng
from .labels import DIRT, GRASS, ROAD, SHRUB, TREE

__all__ = ["generate", "procedural_terrain"]

# Mean colours (RGB) and per-pixel noise, roughly those of the NEON YELL images.
_COLOUR = {
    ROAD: ((205, 208, 200), 8.0),
    GRASS: ((150, 175, 95), 14.0),
    DIRT: ((170, 150, 115), 12.0),
    SHRUB: ((140, 150, 120), 16.0),
    TREE: ((70, 95, 60), 18.0),
}


def _value_noise(shape, scale_px, rng):
    """Smooth noise in [0, 1] with features about ``scale_px`` pixels across."""
    H, W = shape
    gh, gw = max(2, int(np.ceil(H / scale_px)) + 1), max(2, int(np.ceil(W / scale_px)) + 1)
    coarse = rng.random((gh, gw)).astype(np.float32)
    fine = ndimage.zoom(coarse, (H / gh * 1.0001, W / gw * 1.0001), order=3, mode="nearest")[:H, :W]
    fine = np.pad(fine, ((0, H - fine.shape[0]), (0, W - fine.shape[1])), mode="edge")
    lo, hi = fine.min(), fine.max()
    return (fine - lo) / (hi - lo + 1e-12)


def generate(height: int, width: int, cell: int = 25, rng=None, *, n_roads=None,
             tree_cover: float = 0.3, shrub_cover: float = 0.08, dirt_cover: float = 0.05,
             max_pixels: int = 50_000_000):
    """Generate a textured synthetic overhead image and its per-pixel labels.

    Parameters
    ----------
    height, width : int
        Grid size in cells.
    cell : int
        Cell side in pixels (small for big grids).
    rng : Generator, int or None
    n_roads : int, optional
        Roads, each a smooth curve across the terrain about 1.4 cells wide (default
        one per 40 cells of the longer side, at least one).
    tree_cover, shrub_cover, dirt_cover : float
        Target area fractions of tree clumps, shrubs and bare dirt (approximate).
    max_pixels : int
        Refuse images larger than this (memory guard).

    Returns
    -------
    image : (height * cell, width * cell, 3) uint8
    labels : (height * cell, width * cell) uint8, classes road, grass, dirt, shrub, tree
    """
    rng = check_rng(rng)
    height, width, cell = int(height), int(width), int(cell)
    if min(height, width, cell) < 1:
        raise ValueError(f"height, width, cell: must be positive, got {height}, {width}, {cell}")
    H, W = height * cell, width * cell
    if H * W > max_pixels:
        raise ValueError(f"height, width, cell: the image would have {H * W:,} pixels (> max_pixels="
                         f"{max_pixels:,}); use a smaller cell for big grids, e.g. cell=2")
    for name, v in (("tree_cover", tree_cover), ("shrub_cover", shrub_cover), ("dirt_cover", dirt_cover)):
        if not 0.0 <= v < 1.0:
            raise ValueError(f"{name}: must be in [0, 1), got {v}")

    labels = np.full((H, W), GRASS, dtype=np.uint8)
    # Fields of bare dirt: thresholded smooth noise (features ~6 cells across).
    if dirt_cover > 0:
        n = _value_noise((H, W), 6 * cell, rng)
        labels[n > np.quantile(n[:: max(1, H // 200), :: max(1, W // 200)], 1 - dirt_cover)] = DIRT
    area = float(H * W)
    # Shrubs: small scattered blobs (0.16-0.4 cells across).
    r = np.maximum(0.5, rng.uniform(0.08, 0.2, 1024) * cell)
    n = int(np.ceil(shrub_cover * area / _mean_disc_area(r)))
    _stamp_discs(labels, rng.random(n) * W, rng.random(n) * H,
                 np.maximum(0.5, rng.uniform(0.08, 0.2, n) * cell), SHRUB)
    # Tree clumps: clusters of crowns 0.5-1.6 cells across around clump centres
    # (crowns overlap, hence the 1.3).
    r = np.maximum(0.5, rng.uniform(0.25, 0.8, 1024) * cell)
    n_trees = int(np.ceil(tree_cover * area / _mean_disc_area(r) * 1.3))
    n_clumps = max(1, n_trees // 12)
    centres = rng.random((n_clumps, 2)) * [W, H]
    spread = rng.uniform(1.0, 3.0, n_clumps) * cell
    which = rng.integers(0, n_clumps, n_trees)
    pos = centres[which] + rng.normal(size=(n_trees, 2)) * spread[which, None]
    _stamp_discs(labels, pos[:, 0], pos[:, 1], np.maximum(0.5, rng.uniform(0.25, 0.8, n_trees) * cell), TREE)
    # Roads last: they cut through everything.
    if n_roads is None:
        n_roads = max(1, int(round(max(height, width) / 40)))
    for _ in range(int(n_roads)):
        horizontal = rng.random() < 0.5
        L = W if horizontal else H
        n_pts = 6
        t = np.linspace(-0.05, 1.05, n_pts) * L
        off = (rng.uniform(0.2, 0.8) + np.cumsum(rng.normal(scale=0.06, size=n_pts))) * (H if horizontal else W)
        tt = np.linspace(t[0], t[-1], 2 * int(t[-1] - t[0]) + 2)
        smooth = CubicSpline(t, off)(tt)  # a smooth curve through random control points
        xs, ys = (tt, smooth) if horizontal else (smooth, tt)
        _stamp_discs(labels, xs, ys, np.full(len(tt), max(0.5, 0.7 * cell)), ROAD)
    return _render(labels, cell, rng), labels


def _disc_offsets(r):
    k = int(np.ceil(r))
    dy, dx = np.mgrid[-k:k + 1, -k:k + 1]
    inside = dy ** 2 + dx ** 2 <= max(r, 0.5) ** 2
    return dy[inside], dx[inside]


def _mean_disc_area(radii):
    q = np.round(np.asarray(radii) * 2) / 2
    return float(np.mean([len(_disc_offsets(v)[0]) for v in q]))


def _stamp_discs(labels, xs, ys, rs, value):
    """Set the pixels of discs (centre ``xs, ys``, radius ``rs`` px) to ``value``, vectorised
    per radius (radii rounded to half pixels), clipped at the border; in place."""
    H, W = labels.shape
    q = np.round(np.asarray(rs) * 2) / 2
    cx, cy = np.round(xs).astype(np.int64), np.round(ys).astype(np.int64)
    for v in np.unique(q):
        sel = q == v
        dy, dx = _disc_offsets(v)
        yy = (cy[sel][:, None] + dy[None, :]).ravel()
        xx = (cx[sel][:, None] + dx[None, :]).ravel()
        ok = (yy >= 0) & (yy < H) & (xx >= 0) & (xx < W)
        labels[yy[ok], xx[ok]] = value


def _render(labels, cell, rng):
    """Colour the label map: class colour + low-frequency tint + pixel noise + crown shading."""
    H, W = labels.shape
    means = np.array([_COLOUR[c][0] for c in range(5)], dtype=np.float32)
    noise = np.array([_COLOUR[c][1] for c in range(5)], dtype=np.float32)
    img = means[labels]
    tint = (_value_noise((H, W), 8 * cell, rng) - 0.5) * 30.0
    img += tint[..., None]
    img += rng.normal(size=(H, W, 1)).astype(np.float32) * noise[labels][..., None]
    img += rng.normal(size=(H, W, 3)).astype(np.float32) * 4.0
    # Crowns: darker towards their north-west edge (sun from the south-east).
    tree = labels == TREE
    if tree.any():
        d = ndimage.distance_transform_edt(tree).astype(np.float32)
        shade = np.clip(d / max(1.0, 0.3 * cell), 0, 1)
        img[tree] *= (0.55 + 0.45 * shade[tree])[:, None]
    return np.clip(img, 0, 255).astype(np.uint8)


def procedural_terrain(height: int = 30, width: int = 45, cell: int = 25, rng=None, gamma: float = 0.95,
                       **kwargs):
    """A :class:`~dmirl.terrain.Terrain` from :func:`generate` (same arguments).

    Its small pool's mixtures are fitted to a seeded sample of its labelled pixels.
    """
    from .terrain import build

    rng = check_rng(rng)
    image, labels = generate(height, width, cell, rng, **kwargs)
    return build(image, labels=labels, cell=cell, gamma=gamma, name=f"procedural-{height}x{width}",
                 rng=rng)
