"""The small feature pool (k = 5): per-class colour mixtures, cell-mean posteriors.

The paper's "Small Feature Pool" (docs/design.md, "Terrain").

For each class (road, grass, dirt, shrub, tree) a 2-component Gaussian mixture is
fitted to the YCbCr colours of hand-chosen training rectangles (committed data,
``data/training_patches.json``, chosen by looking at the images, not drawn from the
label maps). A pixel's five features are its class posteriors under equal priors,
``p(c | x) = p(x | c) / sum_c' p(x | c')``; a cell's features are the means over its
pixels. This follows the paper's description of its small pool.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources

import numpy as np
from scipy.special import softmax
from sklearn.mixture import GaussianMixture

from .._validation import check_rng
from .labels import CLASS_NAMES, ycbcr

__all__ = ["ColourModel", "fit_colour_model", "training_patches", "patch_pixels", "pixel_posteriors", "small_features"]


def training_patches(name: str) -> dict:
    """Training rectangles of a shipped terrain: ``{class: [(image_name, (x0, y0, x1, y1)), ...]}``."""
    spec = json.loads(resources.files("dmirl.terrain").joinpath("data/training_patches.json").read_text())
    if name not in spec:
        raise KeyError(f"name: no training patches for terrain {name!r}; have {sorted(k for k in spec if k.startswith('yell'))}")
    return {c: [(img, tuple(r)) for img, r in spec[name][c]] for c in CLASS_NAMES}


def patch_pixels(images: dict, patches) -> np.ndarray:
    """Stack the RGB pixels of rectangles ``[(image_name, (x0, y0, x1, y1)), ...]`` -> ``(n, 3)`` uint8.

    Rectangles are half-open pixel ranges ``x0 <= x < x1``, ``y0 <= y < y1``.
    """
    out = []
    for img_name, (x0, y0, x1, y1) in patches:
        img = np.asarray(images[img_name])
        H, W = img.shape[:2]
        if not (0 <= x0 < x1 <= W and 0 <= y0 < y1 <= H):
            raise ValueError(f"patches: rectangle {(x0, y0, x1, y1)} is empty or outside {img_name!r} ({W} x {H})")
        out.append(img[y0:y1, x0:x1].reshape(-1, 3))
    return np.concatenate(out, axis=0)


def _mixture_loglik(gm, x) -> np.ndarray:
    """log p(x) of a fitted full-covariance GaussianMixture at ``(n, d)`` points ``x``.

    Same value as ``gm.score_samples(x)``; written out column by column (the points
    as d contiguous rows, the precision Cholesky factor upper triangular) because
    that is several times faster on the few hundred thousand colours of an image.
    """
    xt = np.ascontiguousarray(np.asarray(x, dtype=np.float64).T)
    d = xt.shape[0]
    comp = []
    for w, mu, Lp in zip(gm.weights_, gm.means_, gm.precisions_cholesky_):
        xc = [xt[i] - mu[i] for i in range(d)]
        q = np.zeros(xt.shape[1])
        for j in range(d):
            z = xc[0] * Lp[0, j]
            for i in range(1, d):
                if Lp[i, j] != 0.0:
                    z += xc[i] * Lp[i, j]
            q += z * z
        comp.append(np.log(w) + np.log(np.diag(Lp)).sum() - 0.5 * d * np.log(2 * np.pi) - 0.5 * q)
    return np.logaddexp.reduce(np.stack(comp, axis=0), axis=0)


@dataclass(frozen=True)
class ColourModel:
    """One fitted Gaussian mixture in YCbCr per class, and the class priors.

    Attributes
    ----------
    mixtures : tuple of k fitted ``sklearn.mixture.GaussianMixture`` (or None for a class
        that has no model: its posterior is 0)
    priors : (k,) ndarray, sums to 1
    class_names : tuple of k str
    """

    mixtures: tuple
    priors: np.ndarray
    class_names: tuple = CLASS_NAMES

    def log_likelihoods(self, rgb) -> np.ndarray:
        """``(n, k)`` log p(x | c) of ``(n, 3)`` RGB pixels."""
        x = ycbcr(np.asarray(rgb).reshape(-1, 3))
        # A class without a mixture (absent from a bring-your-own label map) has
        # likelihood 0 everywhere.
        return np.stack([np.full(len(x), -np.inf) if m is None else _mixture_loglik(m, x)
                         for m in self.mixtures], axis=1)

    def posteriors(self, rgb) -> np.ndarray:
        """``(n, k)`` class posteriors p(c | x) of ``(n, 3)`` RGB pixels (rows sum to 1)."""
        return softmax(self.log_likelihoods(rgb) + np.log(self.priors), axis=1)


def fit_colour_model(images: dict, patches: dict, n_components: int = 2, priors=None, rng=0) -> ColourModel:
    """Fit the per-class YCbCr mixtures of the small pool.

    Parameters
    ----------
    images : dict name -> (H, W, 3) uint8
    patches : dict class -> list of (image_name, (x0, y0, x1, y1))
    n_components : int
        Components per class (2 in the paper).
    priors : (k,) array, optional
        Class priors; equal by default (the patches' sizes say nothing about how
        common a class is).
    rng : Generator, int or None
        Seeds the mixtures' k-means initialisation.
    """
    gen = check_rng(rng)
    mixtures = []
    for c in CLASS_NAMES:
        x = ycbcr(patch_pixels(images, patches[c]))
        if len(x) < 10 * n_components:
            raise ValueError(f"patches: class {c!r} has only {len(x)} training pixels")
        gm = GaussianMixture(n_components, covariance_type="full", reg_covar=1e-2,
                             init_params="k-means++", random_state=int(gen.integers(2**31 - 1)))
        mixtures.append(gm.fit(x))
    k = len(CLASS_NAMES)
    priors = np.full(k, 1.0 / k) if priors is None else np.asarray(priors, float) / np.sum(priors)
    return ColourModel(tuple(mixtures), priors)


def pixel_posteriors(image, model: ColourModel) -> np.ndarray:
    """``(H, W, k)`` float32 class posteriors of every pixel."""
    image = np.asarray(image)
    H, W = image.shape[:2]
    # Aerial images repeat colours a lot: evaluate the mixtures once per distinct colour.
    flat = image.reshape(-1, 3).astype(np.int32)
    code = (flat[:, 0] << 16) | (flat[:, 1] << 8) | flat[:, 2]
    uniq, inverse = np.unique(code, return_inverse=True)
    rgb = np.stack([uniq >> 16, (uniq >> 8) & 255, uniq & 255], axis=1)
    post = model.posteriors(rgb).astype(np.float32)
    return post[inverse.ravel()].reshape(H, W, -1)


def small_features(image, model: ColourModel, cell: int = 25) -> np.ndarray:
    """The small pool: cell means of the pixel class posteriors.

    Parameters
    ----------
    image : (H, W, 3) uint8, ``H`` and ``W`` multiples of ``cell``
    model : ColourModel
    cell : int

    Returns
    -------
    Phi : (S, k) float64 with ``S = (H // cell) * (W // cell)``, rows in row-major
        cell order; each row is a probability vector (sums to 1).
    """
    post = pixel_posteriors(image, model)
    H, W, k = post.shape
    if H % cell or W % cell:
        raise ValueError(f"image: shape {(H, W)} is not a multiple of cell={cell}")
    h, w = H // cell, W // cell
    return post.reshape(h, cell, w, cell, k).mean(axis=(1, 3), dtype=np.float64).reshape(h * w, k)
