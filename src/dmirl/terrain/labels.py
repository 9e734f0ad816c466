"""Ground-truth land-cover labels and the cell rewards they imply (docs/design.md, "Terrain").

A label map is an ``(H, W)`` integer array with one class index per pixel, in the
order of :data:`CLASS_NAMES`. It is stored on disk as a palette PNG whose palette
entries are :data:`PALETTE`. The synthetic expert's reward of a grid cell is the
area-weighted mean of the class rewards of its pixels (the paper, footnote
5): road 10, grass 1, dirt 0, shrub -5, tree -10.

The labelling *rules* used to make the shipped label maps from the committed
annotations are also here (so they can be tested); ``tools/make_labels.py`` only
drives them. Every rule is described in ``docs/terrain.md``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw
from scipy import ndimage

__all__ = [
    "CLASS_NAMES",
    "CLASS_REWARDS",
    "PALETTE",
    "ROAD",
    "GRASS",
    "DIRT",
    "SHRUB",
    "TREE",
    "cell_rewards",
    "cell_class_fractions",
    "open_image",
    "image_to_rgb",
    "read_label_png",
    "write_label_png",
    "labels_from_rgb",
    "ycbcr",
    "polygon_mask",
    "polyline_mask",
    "crown_mask",
    "assign_shadows",
    "label_image",
    "overlay",
    "load_voc_boxes",
    "DEFAULT_THRESHOLDS",
]

CLASS_NAMES = ("road", "grass", "dirt", "shrub", "tree")
ROAD, GRASS, DIRT, SHRUB, TREE = range(5)
#: Class rewards in the order of CLASS_NAMES (the paper, footnote 5).
CLASS_REWARDS = np.array([10.0, 1.0, 0.0, -5.0, -10.0])
#: Palette colours (RGB) of the label PNGs, in the order of CLASS_NAMES.
PALETTE = np.array(
    [
        [255, 0, 255],  # road: magenta
        [140, 210, 70],  # grass: light green
        [150, 100, 50],  # dirt: brown
        [240, 180, 0],  # shrub: amber
        [0, 80, 20],  # tree: dark green
    ],
    dtype=np.uint8,
)


# --------------------------------------------------------------------------- I/O
_N_CLASSES = len(CLASS_NAMES)


def _check_labels(labels, n_classes=_N_CLASSES, name="labels"):
    labels = np.asarray(labels)
    if labels.ndim != 2:
        raise ValueError(f"{name}: expected an (H, W) array, got shape {labels.shape}")
    if not np.issubdtype(labels.dtype, np.integer):
        raise ValueError(f"{name}: expected integer class indices, got dtype {labels.dtype}")
    bad = (labels < 0) | (labels >= n_classes)
    if bad.any():
        vals = np.unique(labels[bad])[:5].tolist()
        raise ValueError(
            f"{name}: {int(bad.sum())} pixels have class indices outside 0..{n_classes - 1} "
            f"(values {vals})"
        )
    return labels


def write_label_png(path, labels) -> None:
    """Write an ``(H, W)`` label map as a palette PNG with :data:`PALETTE`."""
    labels = _check_labels(labels)
    im = Image.fromarray(labels.astype(np.uint8), mode="P")
    pal = np.zeros((256, 3), dtype=np.uint8)
    pal[: len(PALETTE)] = PALETTE
    im.putpalette(pal.ravel().tolist())
    im.save(path, optimize=True)


def labels_from_rgb(rgb, palette=PALETTE, name="labels") -> np.ndarray:
    """Map an ``(H, W, 3)`` colour label image to class indices via ``palette``.

    Raises ``ValueError`` naming the unknown colours (and one pixel of each) if a
    pixel's colour is not in the palette.
    """
    rgb = np.asarray(rgb)
    palette = np.asarray(palette, dtype=np.int64)
    code = (rgb[..., 0].astype(np.int64) << 16) | (rgb[..., 1].astype(np.int64) << 8) | rgb[..., 2]
    pcode = (palette[:, 0] << 16) | (palette[:, 1] << 8) | palette[:, 2]
    order = np.argsort(pcode)
    pos = np.searchsorted(pcode[order], code)
    pos = np.clip(pos, 0, len(pcode) - 1)
    found = pcode[order][pos] == code
    if not found.all():
        bad_codes, first = np.unique(code[~found], return_index=True)
        ys, xs = np.nonzero(~found)
        desc = []
        for c, i in list(zip(bad_codes, first))[:5]:
            desc.append(f"({c >> 16}, {(c >> 8) & 255}, {c & 255}) e.g. at row {ys[i]}, col {xs[i]}")
        raise ValueError(
            f"{name}: {int((~found).sum())} pixels have colours not in the palette "
            f"{[tuple(int(v) for v in p) for p in palette]}; unknown colours: " + "; ".join(desc)
        )
    return order[pos].astype(np.int64)


def open_image(path):
    """Open an image with Pillow and load its pixels, with one-line errors naming the file.

    ``path`` is a path or a binary file object. Raises ``FileNotFoundError`` or
    ``ValueError`` (a directory, an empty file, not an image, a truncated image).
    """
    from PIL import UnidentifiedImageError

    name = str(path) if isinstance(path, (str, Path)) else getattr(path, "name", "image")
    if isinstance(path, (str, Path)):
        p = Path(path)
        if not p.exists():
            raise FileNotFoundError(f"{p}: no such file")
        if p.is_dir():
            raise ValueError(f"{p}: is a directory, not an image file")
        if p.stat().st_size == 0:
            raise ValueError(f"{p}: the file is empty, not an image")
    try:
        im = Image.open(path)
        im.load()
    except UnidentifiedImageError:
        raise ValueError(f"{name}: not an image file Pillow can read (use PNG, JPEG, TIFF, "
                         "...)") from None
    except (OSError, SyntaxError, ValueError) as exc:  # truncated or damaged data
        raise ValueError(f"{name}: a truncated or corrupt image ({exc})") from None
    return im


def image_to_rgb(im, name="image") -> np.ndarray:
    """``(H, W, 3)`` uint8 RGB of a Pillow image, converting high bit depths correctly.

    8-bit modes (L, P, RGB, RGBA, LA, PA, CMYK, YCbCr, 1) go through
    ``Image.convert("RGB")`` (alpha dropped, palette and grey expanded).
    16-bit greyscale (modes ``I;16*``, and ``I`` when read from a 16-bit PNG)
    is scaled by 255 / 65535, not clipped at 255 as ``convert`` would do.
    Other modes (32-bit integer or float images) are refused with the reason.
    """
    mode = im.mode
    if mode.startswith("I;16") or (mode == "I" and im.format == "PNG"):
        a = np.asarray(im).astype(np.float64)
        if a.size and (a.min() < 0 or a.max() > 65535):
            raise ValueError(f"{name}: 16-bit image values outside 0..65535")
        g = np.round(a * (255.0 / 65535.0)).astype(np.uint8)
        return np.repeat(g[:, :, None], 3, axis=2)
    if mode in ("I", "F") or mode.startswith("I;32") or mode.startswith("F;"):
        raise ValueError(f"{name}: a {'32-bit integer' if mode.startswith('I') else 'float'} "
                         f"image (Pillow mode {mode}) has no defined colour scale; save it as "
                         "8-bit (or 16-bit) RGB or greyscale")
    try:
        return np.asarray(im.convert("RGB"))
    except (ValueError, OSError) as exc:
        raise ValueError(f"{name}: cannot convert Pillow mode {mode} to RGB ({exc})") from None


def read_label_png(path, palette=PALETTE) -> np.ndarray:
    """Read a label map from a PNG.

    A palette PNG whose palette starts with :data:`PALETTE` is read by index; any
    other 8-bit image (palette or RGB) is mapped colour by colour with
    :func:`labels_from_rgb`, which rejects colours outside ``palette``. High bit
    depth images (16-bit, float) are refused: a label map is 8-bit.

    Returns
    -------
    labels : (H, W) int64 ndarray
    """
    im = open_image(path)
    name = str(path) if isinstance(path, (str, Path)) else str(getattr(path, "name", "labels"))
    if im.mode.startswith("I") or im.mode.startswith("F"):
        raise ValueError(f"{name}: a {'16' if ';16' in im.mode else '32'}-bit "
                         f"{'float' if im.mode.startswith('F') else 'integer'} image (Pillow "
                         f"mode {im.mode}) cannot be a label map; save it as an 8-bit palette "
                         "or RGB PNG in the label palette")
    if im.mode == "P":
        idx = np.asarray(im)
        pal = np.asarray(im.getpalette()[: 3 * 256], dtype=np.uint8).reshape(-1, 3)
        used = np.unique(idx)
        if used.max() < len(palette) and np.array_equal(pal[: len(palette)][used], np.asarray(palette)[used]):
            return idx.astype(np.int64)
        return labels_from_rgb(pal[idx], palette, name=name)
    return labels_from_rgb(np.asarray(im.convert("RGB")), palette, name=name)


# ---------------------------------------------------------------- cell rewards
def cell_class_fractions(labels, cell: int, n_classes: int = len(CLASS_NAMES)) -> np.ndarray:
    """Fraction of each class in every ``cell x cell`` block.

    Parameters
    ----------
    labels : (H, W) int array
        Class index per pixel; ``H`` and ``W`` must be multiples of ``cell``.
    cell : int
        Cell side in pixels.

    Returns
    -------
    fractions : (S, n_classes) ndarray
        Rows are cells in row-major order (``s = row * width + col``), rows sum to 1.
    """
    labels = _check_labels(labels, n_classes)
    H, W = labels.shape
    if H % cell or W % cell:
        raise ValueError(f"labels: shape {labels.shape} is not a multiple of cell={cell}")
    h, w = H // cell, W // cell
    onehot = np.zeros((h * w, n_classes))
    blocks = labels.reshape(h, cell, w, cell).transpose(0, 2, 1, 3).reshape(h * w, cell * cell)
    for c in range(n_classes):
        onehot[:, c] = (blocks == c).mean(axis=1)
    return onehot


def cell_rewards(labels, cell: int, class_rewards=CLASS_REWARDS) -> np.ndarray:
    """True reward per cell: area-weighted mean of the class rewards (the paper, footnote 5).

    Returns
    -------
    reward : (S,) ndarray, cells in row-major order.
    """
    class_rewards = np.asarray(class_rewards, dtype=float)
    return cell_class_fractions(labels, cell, len(class_rewards)) @ class_rewards


# ------------------------------------------------------------- labelling rules
def ycbcr(image) -> np.ndarray:
    """ITU-R BT.601 full-range YCbCr of an ``(..., 3)`` uint8 RGB image, as float64 in [0, 255]."""
    x = np.asarray(image, dtype=np.float64)
    r, g, b = x[..., 0], x[..., 1], x[..., 2]
    y = 0.299 * r + 0.587 * g + 0.114 * b
    cb = 128.0 - 0.168736 * r - 0.331264 * g + 0.5 * b
    cr = 128.0 + 0.5 * r - 0.418688 * g - 0.081312 * b
    return np.stack([y, cb, cr], axis=-1)


def polygon_mask(shape, vertices) -> np.ndarray:
    """Boolean ``(H, W)`` mask of the pixels inside a polygon ``[(x, y), ...]`` (pixel coordinates)."""
    H, W = shape
    im = Image.new("L", (W, H), 0)
    ImageDraw.Draw(im).polygon([tuple(map(float, v)) for v in vertices], fill=1, outline=1)
    return np.asarray(im, dtype=bool)


def polyline_mask(shape, points, width: float) -> np.ndarray:
    """Boolean mask of a polyline ``[(x, y), ...]`` drawn ``width`` pixels wide."""
    H, W = shape
    im = Image.new("L", (W, H), 0)
    d = ImageDraw.Draw(im)
    pts = [tuple(map(float, p)) for p in points]
    d.line(pts, fill=1, width=max(1, int(round(width))), joint="curve")
    return np.asarray(im, dtype=bool)


def crown_mask(shape, boxes, open_ground) -> np.ndarray:
    """Tree crowns refined from human bounding boxes.

    Rule (docs/terrain.md, "tree"): a crown seen from above is round, so its
    pixels are those inside the ellipse inscribed in the box; of these, the ones
    that look like sunlit open ground (``open_ground``: grass-green herbaceous
    cover, the road) are removed, isolated specks are dropped by a binary
    opening and holes are filled. Self-shadow inside the ellipse stays tree.

    Parameters
    ----------
    shape : (H, W)
    boxes : (n, 4) array of ``xmin, ymin, xmax, ymax`` (inclusive pixel coordinates)
    open_ground : (H, W) bool
        Pixels that are not foliage.

    Returns
    -------
    crowns : (H, W) bool
    """
    H, W = shape
    out = np.zeros((H, W), dtype=bool)
    for x0, y0, x1, y1 in np.asarray(boxes, dtype=float).reshape(-1, 4):
        xa, xb = int(max(np.floor(x0), 0)), int(min(np.ceil(x1), W - 1))
        ya, yb = int(max(np.floor(y0), 0)), int(min(np.ceil(y1), H - 1))
        if xb < xa or yb < ya:
            continue
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        rx, ry = max((x1 - x0 + 1) / 2, 0.5), max((y1 - y0 + 1) / 2, 0.5)
        yy, xx = np.mgrid[ya : yb + 1, xa : xb + 1]
        inside = ((xx - cx) / rx) ** 2 + ((yy - cy) / ry) ** 2 <= 1.0
        out[ya : yb + 1, xa : xb + 1] |= inside
    out &= ~open_ground
    out = ndimage.binary_opening(out, structure=np.ones((3, 3), bool))
    return ndimage.binary_fill_holes(out)


def assign_shadows(labels, shadow, fixed, casters=None, caster_class=None, not_source=None) -> np.ndarray:
    """Assign cast-shadow pixels to what casts them, or else to what they lie on.

    Rule (docs/terrain.md, "shadows"): shadow is not a class.
    1. A shadow pixel that an annotation already decides (``fixed``: on the road
       polygon, inside a tree crown) keeps its class.
    2. A connected shadow region (8-connected) that touches a ``casters`` pixel
       (a tree: the only tall objects in these scenes) was cast by it and gets
       ``caster_class``.
    3. Any other shadow pixel takes the class of the nearest (Euclidean) pixel
       that is sunlit or ``fixed`` and not ``not_source``.

    Parameters
    ----------
    labels : (H, W) int
    shadow, fixed : (H, W) bool
    casters : (H, W) bool, optional
    caster_class : int, optional
    not_source : (H, W) bool, optional
        Pixels that may not pass their class on by rule 3 (the road: a shadow on
        the verge is verge, not road).

    Returns
    -------
    labels : (H, W) int, a new array.
    """
    labels = np.array(labels, copy=True)
    todo = shadow & ~fixed
    if casters is not None and todo.any():
        comp, n = ndimage.label(todo, structure=np.ones((3, 3), bool))
        touch = np.zeros(n + 1, bool)
        touch[np.unique(comp[ndimage.binary_dilation(casters, iterations=1) & todo])] = True
        touch[0] = False
        cast = touch[comp]
        labels[cast] = caster_class
        todo &= ~cast
    source = ~todo
    if not_source is not None:
        source &= ~not_source
    if not todo.any() or not source.any():
        return labels
    _, (iy, ix) = ndimage.distance_transform_edt(~source, return_indices=True)
    labels[todo] = labels[iy[todo], ix[todo]]
    return labels


def _smooth(x, size):
    return ndimage.uniform_filter(x, size=size, mode="reflect")


def label_image(image, *, tree_boxes=(), road_polygons=(), shrub_zones=(), dirt_polylines=(),
                thresholds=None) -> np.ndarray:
    """Apply the labelling rules of docs/terrain.md to one image.

    Parameters
    ----------
    image : (H, W, 3) uint8 RGB
    tree_boxes : (n, 4) array of ``xmin, ymin, xmax, ymax`` (human tree-crown boxes)
    road_polygons : list of ``[(x, y), ...]`` hand-annotated road outlines
    shrub_zones : list of ``[(x, y), ...]`` hand-annotated shrubland outlines
    dirt_polylines : list of ``{"points": [(x, y), ...], "width": w}`` hand-traced logs
    thresholds : dict, optional
        Overrides of the colour thresholds (see ``DEFAULT_THRESHOLDS``).

    Returns
    -------
    labels : (H, W) int64 in the order of :data:`CLASS_NAMES`.
    """
    t = dict(DEFAULT_THRESHOLDS)
    t.update(thresholds or {})
    image = np.asarray(image)
    H, W = image.shape[:2]
    yc = ycbcr(image)
    Y, Cb, Cr = yc[..., 0], yc[..., 1], yc[..., 2]
    Ys, Cbs = _smooth(Y, 3), _smooth(Cb, 5)
    chroma = np.hypot(Cb - 128, Cr - 128)

    road = np.zeros((H, W), bool)
    for poly in road_polygons:
        road |= polygon_mask((H, W), poly)

    shadow = (Ys < t["shadow_y"]) & (Cb - 128 > t["shadow_cb"])
    deadwood = (Y >= t["dead_y"]) & (chroma <= t["dead_chroma"])
    deadwood = ndimage.binary_opening(deadwood, structure=np.ones((2, 2), bool))
    for line in dirt_polylines:
        deadwood |= polyline_mask((H, W), line["points"], line["width"])
    # Grass is greener than conifer foliage and sagebrush: lower Cb and Cr.
    green = (Cbs - 128) + (_smooth(Cr, 5) - 128)
    herb = (green < t["herb_green"]) & ~shadow
    crowns = crown_mask((H, W), tree_boxes, road | herb)

    labels = np.full((H, W), GRASS, dtype=np.int64)
    # Woody vegetation no box covers: sunlit, not grass-green, not deadwood.
    # A blob touching a crown or the size of a small crown is tree, a smaller one a shrub.
    woody = ~herb & ~shadow & ~deadwood & ~road & ~crowns
    woody = ndimage.binary_opening(woody, structure=np.ones((3, 3), bool))
    comp, n = ndimage.label(woody)
    if n and t["unboxed_woody"]:
        area = np.bincount(comp.ravel())
        area[0] = 0
        # Blobs touching a crown are the rest of that crown (the box was tight).
        near = ndimage.binary_dilation(crowns, iterations=2)
        touches = np.zeros(n + 1, bool)
        touches[np.unique(comp[near & woody])] = True
        touches[0] = False
        # Blobs touching deadwood (and no crown) are dead branches and debris: dirt.
        on_dead = np.zeros(n + 1, bool)
        on_dead[np.unique(comp[ndimage.binary_dilation(deadwood, iterations=2) & woody])] = True
        on_dead[0] = False
        is_tree = touches | (area >= t["tree_area"])
        is_dirt = on_dead & ~is_tree
        is_shrub = ~is_tree & ~is_dirt & (area >= t["shrub_area"])
        is_shrub[0] = is_tree[0] = False
        labels[is_shrub[comp]] = SHRUB
        labels[is_dirt[comp]] = DIRT
        labels[is_tree[comp]] = TREE
    zone = np.zeros((H, W), bool)
    for poly in shrub_zones:
        zone |= polygon_mask((H, W), poly)
    # In a hand-drawn shrubland zone the grey-green (bluer than the tan grass)
    # canopy outside crowns is shrub.
    labels[zone & (Cbs >= 128 + t["shrub_cb"]) & ~shadow & ~deadwood & ~crowns & ~road] = SHRUB
    labels[deadwood & ~road] = DIRT
    labels[crowns] = TREE
    labels[road] = ROAD
    return assign_shadows(labels, shadow, fixed=road | crowns, casters=(labels == TREE) & ~shadow,
                          caster_class=TREE, not_source=road)


#: Colour thresholds of the labelling rules (YCbCr, 0..255); see docs/terrain.md.
DEFAULT_THRESHOLDS = {
    "shadow_y": 115.0,  # 3x3-mean luma below this ...
    "shadow_cb": -6.0,  # ... and Cb - 128 above this (bluish): cast shadow
    "dead_y": 190.0,  # luma at least this ...
    "dead_chroma": 14.0,  # ... with chroma at most this: deadwood / bare soil (achromatic, bright)
    "herb_green": -23.0,  # 5x5-mean (Cb - 128) + (Cr - 128) below this: grass-green herbaceous cover
    "unboxed_woody": True,  # the unboxed-woody rule; off where boxes are complete, grass not lime-green
    "shrub_area": 40,  # unboxed woody blobs of at least this many pixels are shrub ...
    "tree_area": 400,  # ... and of at least this many (about 2 m across) an unannotated tree
    "shrub_cb": -14.0,  # in a shrubland zone, 5x5-mean Cb - 128 at least this: shrub canopy
}


def overlay(image, labels, alpha: float = 0.45) -> np.ndarray:
    """``(H, W, 3)`` uint8 blend of an image with its label colours, for looking at labels."""
    col = PALETTE[np.asarray(labels)]
    return (np.asarray(image) * (1 - alpha) + col * alpha).round().astype(np.uint8)


def _voc_text(obj, path, tag: str) -> str:
    text = obj.findtext(tag)
    if text is None:
        raise ValueError(f"{path}: an <object> without <{tag}>")
    return text


def load_voc_boxes(path) -> np.ndarray:
    """``(n, 4)`` ``xmin, ymin, xmax, ymax`` of the objects of a Pascal-VOC .xml file."""
    import xml.etree.ElementTree as ET

    root = ET.parse(path).getroot()
    out = []
    for obj in root.iter("object"):
        out.append([float(_voc_text(obj, path, f"bndbox/{k}"))
                    for k in ("xmin", "ymin", "xmax", "ymax")])
    return np.asarray(out, dtype=float).reshape(-1, 4)
