"""Readers for ``imitation``'s trajectories and saved datasets (imitation not needed).

``imitation.data.types.Trajectory`` holds ``obs`` (T + 1 observations),
``acts`` (T actions), ``infos`` (T dicts or None) and ``terminal`` (whether
the episode ended by termination); ``TrajectoryWithRew`` adds ``rews`` (T).
They are read duck-typed, by those attribute names, so ``imitation`` (and its
torch dependency) is never imported.

* :func:`from_imitation` -- a sequence of such objects -> :class:`EpisodeSet`
  with ``psi`` for a ``feature_fn``.
* :func:`load_imitation` -- a dataset saved by ``imitation.data.serialize.save``:
  a HuggingFace ``datasets`` directory (current format; columns ``obs``,
  ``acts``, ``infos`` (jsonpickled, not decoded here), ``terminal``, ``rews``;
  needs the ``datasets`` package) or the older ``.npz`` (concatenated ``obs``,
  ``acts``, ``terminal``, ``rews`` and the split points ``indices``; read
  without pickle -- ``infos`` is skipped). The oldest format, a pickle of
  imitation's own objects, cannot be read without imitation and is refused.
"""

from __future__ import annotations

import os

import numpy as np

from .._validation import check_gamma
from .episodes import EpisodeSet, features_of

__all__ = ["from_imitation", "load_imitation"]


def from_imitation(trajectories, feature_fn, gamma: float = 0.99) -> EpisodeSet:
    """Episodes from a sequence of ``imitation`` ``Trajectory`` objects.

    Parameters
    ----------
    trajectories : sequence of objects with ``obs``, ``acts``, ``terminal``
        (and optionally ``rews``); imitation's ``Trajectory`` /
        ``TrajectoryWithRew`` or anything shaped like them. Dict observations
        are not supported.
    feature_fn : callable
        ``feature_fn(obs) -> (k,)``.
    gamma : float in [0, 1]

    Returns
    -------
    EpisodeSet
        ``terminated`` from ``terminal``; ``truncated`` is its negation
        (imitation records no other way for an episode to end). Rewards only
        if every trajectory has ``rews``.
    """
    g = check_gamma(gamma, allow_one=True)
    trajs = list(trajectories)
    if not trajs:
        raise ValueError("trajectories: at least one trajectory is required")
    obs, acts, rews, lengths, term = [], [], [], [], []
    have_rews = all(getattr(t, "rews", None) is not None for t in trajs)
    for i, t in enumerate(trajs):
        for attr in ("obs", "acts", "terminal"):
            if not hasattr(t, attr):
                raise ValueError(f"trajectories[{i}]: has no '{attr}' (expected an "
                                 "imitation Trajectory: obs, acts, infos, terminal[, rews])")
        if isinstance(t.obs, dict) or hasattr(t.obs, "_d"):
            raise ValueError(f"trajectories[{i}]: dict observations are not supported")
        o, a = np.asarray(t.obs), np.asarray(t.acts)
        if len(o) != len(a) + 1:
            raise ValueError(f"trajectories[{i}]: has {len(o)} observations for {len(a)} "
                             "actions; imitation stores one more observation than actions")
        if have_rews and len(t.rews) != len(a):
            raise ValueError(f"trajectories[{i}]: has {len(t.rews)} rewards for {len(a)} "
                             "actions")
        obs.append(o)
        acts.append(a)
        if have_rews:
            rews.append(np.asarray(t.rews, dtype=np.float64))
        lengths.append(len(o))
        term.append(bool(t.terminal))
    shapes = {o.shape[1:] for o in obs}
    if len(shapes) > 1:
        raise ValueError(f"trajectories: observations of different shapes {sorted(shapes)}")
    O = np.concatenate(obs)
    F = np.concatenate([features_of(feature_fn, o, f" of trajectory {i}")
                        for i, o in enumerate(obs)])
    A = np.concatenate(acts) if sum(len(a) for a in acts) else None
    R = np.concatenate(rews) if have_rews and A is not None else None
    off = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    terminal = np.asarray(term)
    return EpisodeSet(O, off, F, g, A, R, terminal, ~terminal)


class _Traj:
    """A minimal Trajectory-shaped record for the readers."""

    def __init__(self, obs, acts, terminal, rews=None):
        self.obs, self.acts, self.terminal, self.rews = obs, acts, terminal, rews


def _read_npz(path):
    with np.load(path, allow_pickle=False) as data:
        keys = set(data.files)
        missing = {"obs", "acts", "terminal", "indices"} - keys
        if missing:
            raise ValueError(f"{path}: not an imitation .npz dataset (missing "
                             f"{', '.join(sorted(missing))})")
        idx = np.asarray(data["indices"], dtype=np.int64)
        r = len(data["terminal"])
        if idx.size != r - 1:
            raise ValueError(f"{path}: {idx.size} split indices for {r} trajectories "
                             f"(expected {r - 1})")
        obs = np.split(data["obs"], idx + np.arange(1, idx.size + 1))
        acts = np.split(data["acts"], idx)
        rews = np.split(data["rews"], idx) if "rews" in keys else [None] * r
        term = np.asarray(data["terminal"], dtype=bool)
    return [_Traj(o, a, t, rw) for o, a, t, rw in zip(obs, acts, term, rews)]


def _read_hf(path):
    try:
        import datasets
    except ImportError:
        raise ImportError(f"{path}: is a HuggingFace datasets directory; reading it needs "
                          "the 'datasets' package (pip install datasets)") from None
    ds = datasets.load_from_disk(str(path))
    if not isinstance(ds, datasets.Dataset):
        raise ValueError(f"{path}: expected one datasets.Dataset, got {type(ds).__name__}")
    cols = set(ds.column_names)
    missing = {"obs", "acts", "terminal"} - cols
    if missing:
        raise ValueError(f"{path}: not an imitation trajectory dataset (missing columns "
                         f"{', '.join(sorted(missing))})")
    out = []
    for row in ds.select_columns(sorted(cols & {"obs", "acts", "terminal", "rews"})):
        out.append(_Traj(np.asarray(row["obs"]), np.asarray(row["acts"]),
                         bool(row["terminal"]),
                         None if "rews" not in row else np.asarray(row["rews"])))
    return out


def load_imitation(path, feature_fn, gamma: float = 0.99) -> EpisodeSet:
    """Read a dataset saved by ``imitation.data.serialize.save`` (module docstring).

    Parameters
    ----------
    path : str or path
        A HuggingFace ``datasets`` directory or an ``.npz`` file.
    feature_fn : callable
    gamma : float in [0, 1]

    Returns
    -------
    EpisodeSet
    """
    p = os.fspath(path)
    if os.path.isdir(p):
        trajs = _read_hf(p)
    elif os.path.isfile(p):
        with open(p, "rb") as fh:
            magic = fh.read(4)
        if magic != b"PK\x03\x04":
            raise ValueError(f"{p}: not an .npz archive or a datasets directory (old "
                             "pickle datasets need imitation itself: load them with "
                             "imitation.data.serialize.load and pass the trajectories to "
                             "from_imitation)")
        trajs = _read_npz(p)
    else:
        raise FileNotFoundError(f"{p}: no such file or directory")
    return from_imitation(trajs, feature_fn, gamma)
