"""A PNG panel of a terrain: image, labels, true reward, the small features, an expanded-pool summary."""

from __future__ import annotations

from typing import Any

import numpy as np

from .labels import CLASS_NAMES, PALETTE

__all__ = ["show", "expanded_summary", "read_state_values"]


def expanded_summary(X, n_components: int = 3, rng=0) -> np.ndarray:
    """``(S, 3)`` in [0, 1]: the first principal components of the expanded pool, for display.

    Columns are scaled by their maximum absolute value first (as the learner does,
    docs/design.md, "Findings"), then projected on the top ``n_components`` right singular vectors
    (randomised SVD, uncentred) and min-max scaled per component.
    """
    import scipy.sparse as sp
    from sklearn.utils.extmath import randomized_svd

    # Keep the pool's own dtype and sparsity: a dense float64 copy of 1350 x 63,000
    # would be 680 MB. The components are uncentred (the mean direction comes first).
    if sp.issparse(X):
        X = X.tocsr()
        scale = np.asarray(abs(X).max(axis=0).todense()).ravel().astype(np.float32)
        scale[scale == 0] = 1.0
        X = X @ sp.diags(1.0 / scale)
    else:
        X = np.asarray(X)
        scale = np.abs(X).max(axis=0)
        scale[scale == 0] = 1.0
        X = X / scale
    U, s, _ = randomized_svd(X, n_components, random_state=rng)
    Z = U * s
    lo, hi = Z.min(0), Z.max(0)
    return (Z - lo) / np.where(hi > lo, hi - lo, 1.0)


def show(terrain, path, *, expanded: bool = True, cache_dir=None, dpi: int = 110,
         reward_std=None):
    """Write a PNG panel of ``terrain`` to ``path``.

    Panels: the image, the label map, the true cell reward, each of the five
    small-pool features (cell means of the colour posteriors), and -- if
    ``expanded`` and the expanded pool can be computed -- its first three
    principal components as an RGB cell map. With ``reward_std`` (an (S,)
    array, e.g. :meth:`dmirl.estimators.BayesianDMIRL.reward_std`), a panel
    of the learned reward's posterior standard deviation per cell, and the
    cells above its 90th percentile outlined on the true-reward panel.

    Returns
    -------
    path : the file written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h, w = terrain.height, terrain.width
    panels: list[tuple[str, np.ndarray | None, dict[str, Any]]] = [("image", terrain.image, {})]
    if terrain.labels is not None:
        panels.append(("labels", PALETTE[terrain.labels], {}))
    panels.append(("true cell reward", terrain.cell_reward.reshape(h, w), dict(cmap="RdYlGn", vmin=-10, vmax=10)))
    try:
        F = terrain.features("small")
        for i, name in enumerate(CLASS_NAMES):
            panels.append((f"small feature: p({name})", F[:, i].reshape(h, w), dict(cmap="viridis", vmin=0, vmax=1)))
    except ValueError as exc:  # no colour model (built from cell rewards)
        panels.append((f"small pool unavailable: {exc}", None, {}))
    if expanded:
        try:
            X = terrain.features("expanded", cache_dir=cache_dir)
            panels.append((f"expanded pool, D = {X.shape[1]:,}: top 3 PCs", expanded_summary(X).reshape(h, w, 3), {}))
        except ImportError:
            panels.append(("expanded pool not installed", None, {}))
    if reward_std is not None:
        sd = np.asarray(reward_std, dtype=np.float64).ravel()
        if sd.shape != (h * w,) or not np.all(np.isfinite(sd)) or np.any(sd < 0):
            raise ValueError(f"reward_std: expected {h * w} finite values >= 0 (one per "
                             f"cell), got {sd.size}")
        panels.append(("reward std (posterior)", sd.reshape(h, w), dict(cmap="magma")))
    n = len(panels)
    cols = 3
    rows = int(np.ceil(n / cols))
    aspect = terrain.image.shape[0] / terrain.image.shape[1]
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.2 * rows * aspect + 0.6), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (title, data, kw) in zip(axes.ravel(), panels):
        ax.set_title(title, fontsize=9)
        if data is None:
            continue
        im = ax.imshow(data, interpolation="nearest", **kw)
        if "cmap" in kw:
            fig.colorbar(im, ax=ax, fraction=0.03, pad=0.02)
        if title == "true cell reward" and reward_std is not None:
            # overlay: where the learned reward is least certain
            ax.contour(sd.reshape(h, w) >= np.percentile(sd, 90), levels=[0.5],
                       colors="cyan", linewidths=0.8)
    if terrain.labels is not None:
        from matplotlib.patches import Patch

        handles = [Patch(color=PALETTE[i] / 255, label=n) for i, n in enumerate(CLASS_NAMES)]
        axes.ravel()[1].legend(handles=handles, loc="lower right", fontsize=7, framealpha=0.8)
    fig.suptitle(f"{terrain.name}: {h} x {w} cells of {terrain.cell} px", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def read_state_values(path, n_states: int) -> np.ndarray:
    """``(S,)`` values per state from ``.npy`` or a CSV (one value per line, or ``state,value``)."""
    from pathlib import Path

    path = Path(path)
    if path.suffix == ".npy":
        arr = np.load(path)
    else:
        rows = [line.split(",") for line in path.read_text(encoding="utf-8").splitlines()
                if line.strip()]
        if rows and not _is_number(rows[0][-1]):
            rows = rows[1:]  # header
        try:
            if rows and len(rows[0]) == 2:
                arr = np.full(n_states, np.nan)
                for s_, v in rows:
                    arr[int(s_)] = float(v)
            else:
                arr = np.array([float(r[0]) for r in rows])
        except (ValueError, IndexError):
            raise ValueError(f"{path}: expected one number per line or state,value rows") from None
    arr = np.asarray(arr, dtype=np.float64).ravel()
    if arr.shape != (n_states,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{path}: expected {n_states} finite values (one per cell), got "
                         f"{arr.size}{' with gaps' if arr.size == n_states else ''}")
    return arr


def _is_number(text) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
