"""The Terrain type: an overhead image cut into a grid of cells, with its true reward.

The domain of the paper's experiments (docs/design.md, "Terrain").

States are cells in row-major order, ``s = row * width + col`` (the order of
:func:`dmirl.mdp.grid_mdp`). A terrain knows its image, its per-pixel labels (if
any), the true cell rewards, and how to compute the small (k = 5) and expanded
(about 63,000) feature pools; its ``mdp`` is the learner's deterministic
4-connected grid MDP with the small pool as Phi.
"""

from __future__ import annotations

import functools
from importlib import resources
from typing import Any

import numpy as np

from .._validation import check_gamma, check_rng
from ..mdp import TabularMDP, grid_mdp
from . import labels as L
from .small_features import ColourModel, fit_colour_model, pixel_posteriors, training_patches

__all__ = ["Terrain", "load", "build", "available", "save", "from_files", "read_image", "read_cell_rewards",
           "DEFAULT_GAMMA", "DEFAULT_CELL"]

#: Discount used by the experiments (docs/design.md, "Experiments": gamma 0.95, length 50).
DEFAULT_GAMMA = 0.95
#: Cell side in pixels (the paper's 25 x 25 pixel cells).
DEFAULT_CELL = 25

_SHIPPED = ("yell-road", "yell-meadow")


def available() -> tuple:
    """Names of the terrains shipped with the package (``load`` accepts these)."""
    return _SHIPPED


def _readonly(a):
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


class Terrain:
    """An image on a grid of ``cell x cell`` pixel cells, with true rewards and features.

    Make one with :func:`load` (shipped terrains) or :func:`build` (your own).

    Attributes
    ----------
    name : str
    image : (H, W, 3) uint8 ndarray (read-only)
    labels : (H, W) int64 ndarray or None
        Class index per pixel, in the order of ``class_names``.
    class_names : tuple of str
    class_rewards : (n_classes,) ndarray
    cell_reward : (S,) float ndarray
        True reward per cell in row-major order (area-weighted class rewards, the paper's footnote 5).
    cell : int
        Cell side in pixels.
    height, width : int
        Grid size in cells; ``S = height * width``.
    gamma : float
        Discount of ``mdp``.
    """

    def __init__(self, name, image, labels, cell_reward, cell, gamma, colour_model=None,
                 _parent=None, _cols=None):
        self.name = name
        self.image = image
        self.labels = labels
        self.class_names = L.CLASS_NAMES
        self.class_rewards = _readonly(L.CLASS_REWARDS)
        self.cell_reward = cell_reward
        self.cell = int(cell)
        self.height = image.shape[0] // self.cell
        self.width = image.shape[1] // self.cell
        self.gamma = check_gamma(gamma)
        self._colour_model = colour_model  # a ColourModel, or a callable making one on first use
        self._parent = _parent  # (Terrain, state indices into it) for halves
        self._cols = _cols
        self._features = {}  # expanded pool (big: kept per instance)
        self._small = {}  # small pool and pixel posteriors (shared by loads of a shipped terrain)
        self._mdp = None

    def __repr__(self):
        return (f"Terrain({self.name!r}, {self.height} x {self.width} cells of {self.cell} px, "
                f"S = {self.n_states}, gamma = {self.gamma})")

    @property
    def colour_model(self):
        """The small pool's :class:`~dmirl.terrain.small_features.ColourModel` (or None)."""
        if callable(self._colour_model):
            self._colour_model = self._colour_model()
        return self._colour_model

    @property
    def n_states(self) -> int:
        return self.height * self.width

    # ------------------------------------------------------------- features
    def features(self, kind: str = "small", *, cache_dir=None) -> np.ndarray:
        """A feature pool of the cells.

        Parameters
        ----------
        kind : {"small", "expanded"}
            ``"small"``: the five cell-mean class posteriors of the colour
            mixtures, ``(S, 5)`` (docs/design.md, "Terrain"). ``"expanded"``:
            the ~63,000-feature pool (Gabor, colour histograms, GIST) of
            :func:`dmirl.terrain.expanded.expanded_features`, ``(S, D)`` float32.
        cache_dir : path, optional
            Passed to the expanded extractor's on-disk cache.

        Returns
        -------
        Phi : (S, k) ndarray, rows in row-major cell order. Computed once per
            terrain and kept (read-only; the small pool of a shipped terrain is
            shared by all its loads). Halves of a terrain return the rows of
            the whole terrain's features (one shared feature map).
        """
        if kind not in ("small", "expanded"):
            raise ValueError(f"kind: expected 'small' or 'expanded', got {kind!r}")
        store = self._small if kind == "small" else self._features
        if kind not in store:
            if self._parent is not None:
                phi = self._parent.features(kind, cache_dir=cache_dir)[self._state_index()]
            elif kind == "small":
                post = self.pixel_posteriors()
                k = post.shape[2]
                phi = post.reshape(self.height, self.cell, self.width, self.cell, k).mean(
                    axis=(1, 3), dtype=np.float64).reshape(self.n_states, k)
            else:
                from .expanded import expanded_features

                phi = expanded_features(self.image, self.cell, cache_dir=cache_dir)
            # phi was made here (computed, loaded or gathered): freeze it in
            # place rather than copy it, the expanded pool is hundreds of MB;
            # the arrays it views too (nothing else holds them), so that it is
            # frozen for dmirl._validation.is_frozen and checked once per process
            a = phi
            while isinstance(a, np.ndarray):
                a.setflags(write=False)
                a = a.base
            store[kind] = phi
        return store[kind]

    def pixel_posteriors(self) -> np.ndarray:
        """``(H, W, 5)`` float32 class posteriors of every pixel under the colour model (cached).

        The small pool is their cell means; their argmax is the colour model's pixel
        classification (compared with ``labels`` in docs/terrain.md).
        """
        if "pixel_posteriors" not in self._small:
            if self.colour_model is None:
                raise ValueError(
                    f"terrain {self.name!r}: no colour model for the small pool; pass labels "
                    "or training patches to build()")
            self._small["pixel_posteriors"] = _readonly(pixel_posteriors(self.image, self.colour_model))
        return self._small["pixel_posteriors"]

    @property
    def mdp(self) -> TabularMDP:
        """The learner's MDP: deterministic 4-connected grid, Phi = small pool, ``gamma``."""
        if self._mdp is None:
            self._mdp = grid_mdp(self.height, self.width, self.features("small"), self.gamma)
        return self._mdp

    def with_gamma(self, gamma) -> Terrain:
        """The same terrain with another discount (features are shared, not recomputed)."""
        t = Terrain(self.name, self.image, self.labels, self.cell_reward, self.cell, gamma,
                    self._colour_model, self._parent, self._cols)
        t._features, t._small = self._features, self._small
        return t

    # ------------------------------------------------------------ geometry
    def cell_fractions(self) -> np.ndarray:
        """``(S, n_classes)`` fraction of each class's pixels in every cell (needs labels)."""
        if self.labels is None:
            raise ValueError(f"terrain {self.name!r} has no labels (it was built from cell rewards)")
        return L.cell_class_fractions(self.labels, self.cell, len(self.class_names))

    def _state_index(self) -> np.ndarray:
        ph, pw = self._parent.height, self._parent.width
        rows = np.arange(ph)[:, None]
        return (rows * pw + np.arange(self._cols[0], self._cols[1])[None, :]).ravel()

    def split_halves(self):
        """Cut the terrain into a left and a right half at a cell boundary (the paper's transfer experiment, Fig. 2c).

        The left half has ``width // 2`` columns, the right half the rest (for 45
        columns: 22 and 23). Both keep the whole terrain's feature map: their
        features are the parent's rows for their cells, so a reward learnt on one
        half's features applies unchanged to the other.

        Returns
        -------
        left, right : Terrain
        """
        if self.width < 2:
            raise ValueError(f"terrain {self.name!r}: width {self.width} cells is too narrow to split")
        mid = self.width // 2
        root, base = (self, 0) if self._parent is None else (self._parent, self._cols[0])
        out = []
        for tag, (c0, c1) in (("left", (0, mid)), ("right", (mid, self.width))):
            px = slice(c0 * self.cell, c1 * self.cell)
            img = _readonly(self.image[:, px])
            lab = None if self.labels is None else _readonly(self.labels[:, px])
            rew = _readonly(self.cell_reward.reshape(self.height, self.width)[:, c0:c1].ravel())
            out.append(Terrain(f"{self.name}-{tag}", img, lab, rew, self.cell, self.gamma,
                               self._colour_model, _parent=root, _cols=(base + c0, base + c1)))
        return tuple(out)


# --------------------------------------------------------------------------- load
def _data(path):
    return resources.files("dmirl.terrain").joinpath("data").joinpath(path)


@functools.cache
def _shipped_image(name):
    from PIL import Image

    with _data(f"{name}.png").open("rb") as f:
        return _readonly(np.asarray(Image.open(f).convert("RGB")))


@functools.cache
def _shipped_labels(name):
    with _data(f"{name}_labels.png").open("rb") as f:
        return _readonly(L.read_label_png(f))


@functools.cache
def _shipped_colour_model(name) -> ColourModel:
    patches = training_patches(name)
    needed = {img for lst in patches.values() for img, _ in lst}
    return fit_colour_model({n: _shipped_image(n) for n in needed}, patches, rng=0)


def load(name: str = "yell-road", gamma: float = DEFAULT_GAMMA) -> Terrain:
    """Load a shipped terrain (no network; the data ship in the package).

    Parameters
    ----------
    name : str
        One of :func:`available`: ``"yell-road"`` (default: NEON YELL road, conifers,
        grass, logs; 45 x 30 cells) or ``"yell-meadow"`` (meadow, sagebrush, conifers).
    gamma : float
        Discount of the terrain's ``mdp`` (default 0.95, as the experiments use).

    Returns
    -------
    Terrain
    """
    if name not in _SHIPPED:
        raise ValueError(f"name: unknown terrain {name!r}; available: {', '.join(_SHIPPED)}")
    image, labels = _shipped_image(name), _shipped_labels(name)
    reward = _readonly(L.cell_rewards(labels, DEFAULT_CELL))
    t = Terrain(name, image, labels, reward, DEFAULT_CELL, gamma, _shipped_colour_model(name))
    # The small pool does not depend on gamma: every load of a shipped terrain shares it.
    # (The expanded pool, hundreds of MB, is kept per Terrain; its extractor caches it on disk.)
    t._small = _SHIPPED_SMALL.setdefault(name, {})
    return t


_SHIPPED_SMALL: dict = {}


# -------------------------------------------------------------------------- build
def _colour_model_from_labels(image, labels, per_class, rng) -> ColourModel:
    """Fit the class mixtures on a seeded sample of labelled pixels (bring-your-own terrains)."""
    from sklearn.mixture import GaussianMixture

    gen = check_rng(rng)
    pix = image.reshape(-1, 3)
    lab = labels.ravel()
    mixtures: list[Any] = []  # a fitted GaussianMixture per class, None for a rare class
    for c in range(len(L.CLASS_NAMES)):
        idx = np.flatnonzero(lab == c)
        if len(idx) < 20:
            mixtures.append(None)
            continue
        idx = gen.choice(idx, size=min(per_class, len(idx)), replace=False)
        gm = GaussianMixture(2, covariance_type="full", reg_covar=1e-2, init_params="k-means++",
                             random_state=int(gen.integers(2**31 - 1)))
        mixtures.append(gm.fit(L.ycbcr(pix[idx])))
    k = len(L.CLASS_NAMES)
    return ColourModel(tuple(mixtures), np.full(k, 1.0 / k))


def build(image, labels=None, cell_reward=None, cell: int = DEFAULT_CELL, *, gamma: float = DEFAULT_GAMMA,
          patches=None, name: str = "custom", class_rewards=None, rng=0) -> Terrain:
    """Make a terrain from your own image (bring your own terrain).

    Parameters
    ----------
    image : (H, W, 3) uint8 array
        RGB image; ``H`` and ``W`` must be multiples of ``cell``.
    labels : (H, W) int array or (H, W, 3) uint8 colour image, optional
        Per-pixel classes (indices in the order road, grass, dirt, shrub, tree), or a
        colour image in the palette :data:`dmirl.terrain.labels.PALETTE`.
    cell_reward : (S,) or (H // cell, W // cell) array, optional
        True reward per cell, instead of ``labels`` (exactly one of the two).
    cell : int
        Cell side in pixels.
    gamma : float
        Discount of the terrain's MDP.
    patches : dict, optional
        Colour training rectangles ``{class: [(image_name, (x0, y0, x1, y1)), ...]}``
        with image name ``"image"``, for the small pool. Without them the mixtures
        are fitted to a seeded sample of up to 2,000 labelled pixels per class
        (needs ``labels``; classes with fewer than 20 pixels get posterior 0).
    class_rewards : (5,) array, optional
        Rewards of the classes (default road 10, grass 1, dirt 0, shrub -5, tree -10).
    rng : Generator, int or None
        Seeds the mixture fits.

    Returns
    -------
    Terrain
    """
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image: expected an (H, W, 3) RGB array, got shape {image.shape}")
    if image.dtype != np.uint8:
        if np.issubdtype(image.dtype, np.floating) and image.size and image.min() >= 0 and image.max() <= 1:
            image = (image * 255).round().astype(np.uint8)
        else:
            raise ValueError(f"image: expected uint8 (or floats in [0, 1]), got dtype {image.dtype}")
    cell = int(cell)
    if cell < 1:
        raise ValueError(f"cell: must be a positive number of pixels, got {cell}")
    H, W = image.shape[:2]
    if H % cell or W % cell or H == 0 or W == 0:
        raise ValueError(
            f"image: size {W} x {H} px (width x height) is not a multiple of cell={cell}; "
            f"crop it to {W - W % cell} x {H - H % cell}")
    h, w = H // cell, W // cell
    if (labels is None) == (cell_reward is None):
        raise ValueError("labels, cell_reward: give exactly one of them")
    rewards = L.CLASS_REWARDS if class_rewards is None else np.asarray(class_rewards, float)
    if rewards.shape != (len(L.CLASS_NAMES),):
        raise ValueError(f"class_rewards: expected {len(L.CLASS_NAMES)} values, got shape {rewards.shape}")
    lab = None
    if labels is not None:
        labels = np.asarray(labels)
        if labels.ndim == 3:
            if labels.shape[2] != 3:
                raise ValueError(f"labels: expected (H, W) indices or (H, W, 3) colours, got {labels.shape}")
            labels = L.labels_from_rgb(labels)
        if labels.shape != (H, W):
            raise ValueError(f"labels: shape {labels.shape[:2]} does not match the image's {(H, W)}")
        lab = _readonly(L._check_labels(labels).astype(np.int64))
        reward = L.cell_rewards(lab, cell, rewards)
    else:
        reward = np.asarray(cell_reward, dtype=float)
        if reward.shape == (h, w):
            reward = reward.ravel()
        if reward.shape != (h * w,):
            raise ValueError(
                f"cell_reward: expected {h * w} values ({h} x {w} cells, row-major) or shape {(h, w)}, "
                f"got shape {reward.shape}")
        if not np.all(np.isfinite(reward)):
            bad = np.flatnonzero(~np.isfinite(reward))
            raise ValueError(f"cell_reward: {len(bad)} values are not finite (at {bad[:5].tolist()})")
    # The mixtures are fitted on first use of the small pool (patch errors surface then).
    if patches is not None:
        model = functools.partial(fit_colour_model, {"image": image}, patches, rng=rng)
    elif lab is not None:
        model = functools.partial(_colour_model_from_labels, image, lab, 2000, rng)
    else:
        model = None
    return Terrain(name, _readonly(image), lab, _readonly(reward), cell, gamma, model)


# ---------------------------------------------------------------------- files
def read_image(path) -> np.ndarray:
    """Read an image file as ``(H, W, 3)`` uint8 RGB (alpha dropped, grey and palettes
    expanded, 16-bit greyscale scaled to 8 bits; see :func:`~dmirl.terrain.labels.image_to_rgb`).

    Raises ``FileNotFoundError`` or ``ValueError`` naming the file (a directory, an
    empty or non-image file, a mode without a colour scale).
    """
    im = L.open_image(path)
    with im:
        return L.image_to_rgb(im, name=str(path))


def read_cell_rewards(path, height: int, width: int) -> np.ndarray:
    """Read true cell rewards from a CSV file, as ``(S,)`` in row-major order.

    Accepted layouts: a ``state,reward`` table with a header (every state once, any
    order), or ``height`` rows of ``width`` numbers (the grid as it looks), or one
    number per line (row-major).
    """
    from ..io import csv_rows, describe_lines, is_float

    rows, lines = csv_rows(path)
    if not rows:
        raise ValueError(f"{path}: the file is empty")
    S = height * width
    header = None
    if not all(is_float(c) for c in rows[0]):
        header, rows, lines = [c.lower() for c in rows[0]], rows[1:], lines[1:]
    bad = [i for i, r in enumerate(rows) if not all(is_float(c) for c in r)]
    if bad:
        raise ValueError(f"{path}: non-numeric values below the header "
                         f"({describe_lines(lines[bad])})")
    data = [[float(c) for c in r] for r in rows]
    if not data:
        raise ValueError(f"{path}: the file has a header but no rows")
    if header is not None and "reward" in header:
        r_col = header.index("reward")
        if "state" not in header:
            raise ValueError(f"{path}: a 'reward' column needs a 'state' column")
        s_col = header.index("state")
        state = np.array([d[s_col] for d in data])
        if len(state) != S or not np.array_equal(np.sort(state), np.arange(S)):
            raise ValueError(f"{path}: the state column must list every state 0..{S - 1} once "
                             f"({height} x {width} cells), got {len(state)} rows")
        out = np.empty(S)
        out[state.astype(int)] = [d[r_col] for d in data]
        return out
    widths = {len(r) for r in data}
    if len(widths) != 1:
        raise ValueError(f"{path}: rows have different numbers of values {sorted(widths)}")
    arr = np.array(data)
    if arr.shape in ((height, width), (S, 1)):
        return arr.ravel()
    raise ValueError(f"{path}: expected {height} rows of {width} values, or {S} values one per "
                     f"line, or a state,reward table; got {arr.shape[0]} x {arr.shape[1]}")


def from_files(image, labels=None, cell_reward=None, cell: int = DEFAULT_CELL, *,
               gamma: float = DEFAULT_GAMMA, name=None) -> Terrain:
    """:func:`build` from files: an image, and a label-map PNG or a cell-reward CSV.

    Parameters
    ----------
    image : path
        Any RGB image Pillow reads.
    labels : path, optional
        Label map PNG in :data:`~dmirl.terrain.labels.PALETTE` (palette or RGB).
    cell_reward : path, optional
        CSV read by :func:`read_cell_rewards` (exactly one of ``labels``, ``cell_reward``).
    """
    from pathlib import Path

    if (labels is None) == (cell_reward is None):
        raise ValueError("labels, cell_reward: give exactly one of them")
    img = read_image(image)
    name = Path(image).stem if name is None else name
    # build() names its arguments ("image: size ..."); here they are files: name those
    files = {"image": image, "labels": labels, "cell_reward": cell_reward}

    def _build(**kw):
        try:
            return build(img, cell=cell, gamma=gamma, name=name, **kw)
        except ValueError as exc:
            head, sep, rest = str(exc).partition(": ")
            if sep and files.get(head) is not None:
                raise ValueError(f"{files[head]}: {rest}") from None
            raise

    if labels is not None:
        return _build(labels=L.read_label_png(labels))
    H, W = img.shape[:2]
    if cell < 1 or H % cell or W % cell:
        _build(cell_reward=np.zeros(1))  # raises the size error
    return _build(cell_reward=read_cell_rewards(cell_reward, H // cell, W // cell))


def save(terrain: Terrain, out_dir, *, expanded: bool = False, cache_dir=None) -> dict:
    """Write a terrain's cell rewards, features and metadata to ``out_dir``.

    Files: ``cell_reward.csv`` (``state,row,col,reward``), ``features_small.npy``
    (``(S, 5)``, when a colour model exists), ``features_expanded.npy`` (with
    ``expanded``), ``labels.png`` (palette, when labelled) and ``terrain.json``
    (grid size, cell, gamma, class names and rewards, class fractions, files).
    The feature files are what ``dmirl learn --features`` reads, with ``--grid
    HEIGHTxWIDTH``.

    Returns
    -------
    meta : dict, the content of ``terrain.json``.
    """
    from pathlib import Path

    from ..io import write_csv_columns, write_json

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    S = terrain.n_states
    rows, cols = np.divmod(np.arange(S), terrain.width)
    write_csv_columns(out / "cell_reward.csv",
                      {"state": np.arange(S), "row": rows, "col": cols, "reward": terrain.cell_reward})
    files = ["cell_reward.csv"]
    if terrain.colour_model is not None:
        np.save(out / "features_small.npy", np.asarray(terrain.features("small")))
        files.append("features_small.npy")
    if expanded:
        X = terrain.features("expanded", cache_dir=cache_dir)
        np.save(out / "features_expanded.npy", np.asarray(X))
        files.append("features_expanded.npy")
    meta = {
        "name": terrain.name,
        "height": terrain.height,
        "width": terrain.width,
        "grid": f"{terrain.height}x{terrain.width}",
        "cell": terrain.cell,
        "n_states": S,
        "gamma": terrain.gamma,
        "class_names": list(terrain.class_names),
        "class_rewards": terrain.class_rewards.tolist(),
        "state_order": "row-major: state = row * width + col",
    }
    if terrain.labels is not None:
        L.write_label_png(out / "labels.png", terrain.labels)
        files.append("labels.png")
        frac = np.bincount(terrain.labels.ravel(), minlength=len(terrain.class_names)) / terrain.labels.size
        meta["class_fractions"] = dict(zip(terrain.class_names, frac.round(6).tolist()))
    meta["files"] = files + ["terrain.json"]
    write_json(out / "terrain.json", meta)
    return meta
