"""Episodes recorded elsewhere into an episode study (``dmirl judge import-episodes``).

The file is one of the layouts :func:`dmirl.integrations.imitation.load_imitation`
reads (an imitation ``.npz`` or a HuggingFace ``datasets`` directory). The frames
are the file's own when it has them (an ``.npz`` key ``frames``: ``(N, H, W, 3)``
uint8, one per observation, concatenated like ``obs``; or a dataset column
``frames``: per row, ``(T + 1, H, W, 3)``); without them a toy-text environment is
rendered from the observations (its state set to each observation in turn).
The items' origin is "imported".
"""

from __future__ import annotations

import os

import numpy as np

from .episode_store import EpisodeRecords
from .episode_study import episode_rows, load_callable, make_env
from .study import Study

__all__ = ["import_episodes"]


def _file_frames(path, episodes):
    """The file's frames split per episode, or None when it has none."""
    p = os.fspath(path)
    if os.path.isfile(p):
        with np.load(p, allow_pickle=False) as data:
            if "frames" not in data.files:
                return None
            allf = np.asarray(data["frames"])
        if len(allf) != len(episodes.observations):
            raise ValueError(f"{p}: {len(allf)} frames for {len(episodes.observations)} "
                             "observations (one frame per observation)")
        off = episodes.offsets
        return [allf[off[i]:off[i + 1]] for i in range(len(episodes))]
    import datasets

    ds = datasets.load_from_disk(p)
    if "frames" not in ds.column_names:
        return None
    out = [np.asarray(row["frames"], dtype=np.uint8) for row in ds.select_columns(["frames"])]
    for i, (f, n) in enumerate(zip(out, episodes.lengths)):
        if len(f) != n:
            raise ValueError(f"{p}: episode {i} has {len(f)} frames for {n} observations")
    return out


def _rendered_frames(config, episodes, path):
    """Frames of a toy-text environment drawn from the observations, or a clear error."""
    env = make_env(config["env_id"], config.get("env_kwargs"))
    env.reset(seed=0)
    base = env.unwrapped
    if config.get("observations") != "discrete" or not hasattr(base, "s"):
        raise ValueError(f"{path}: has no frames (an npz key or a dataset column 'frames'), "
                         f"and {config['env_id']} cannot be drawn from its observations")
    out = []
    off = episodes.offsets
    for i in range(len(episodes)):
        frames = []
        for obs in episodes.observations[off[i]:off[i + 1]]:
            base.s = int(obs)
            frames.append(np.asarray(env.render())[..., :3].astype(np.uint8))
        out.append(np.stack(frames))
    env.close()
    return out


def import_episodes(storage, path) -> tuple[int, str]:
    """Add the episodes of ``path`` to the episode study in ``storage``.

    Returns
    -------
    n : int
        Episodes added.
    frames : str
        Where their frames came from ("frames from the file" or "frames rendered").
    """
    from ..integrations.imitation import load_imitation

    study = Study(storage)
    cfg = study.config
    if study.kind != "episodes":
        raise ValueError("--db: import-episodes needs an episode study (dmirl judge init "
                         "--env); add trajectories of a terrain study with dmirl judge import")
    discrete = cfg.get("observations") == "discrete"
    if discrete:
        s0, Phi = int(cfg.get("start_state") or 0), study.Phi

        def fn(obs):
            s = int(np.asarray(obs).ravel()[0]) - s0
            if not 0 <= s < Phi.shape[0]:
                raise ValueError(f"observation {s + s0} is not a state of {cfg['env_id']}")
            return Phi[s]
    else:
        fn = load_callable(cfg["features_fn"], "the study's --features")
    episodes = load_imitation(path, fn, study.gamma)
    frames = _file_frames(path, episodes)
    how = "frames from the file"
    if frames is None:
        frames, how = _rendered_frames(cfg, episodes, path), "frames rendered"
    records = EpisodeRecords(storage)
    if discrete:
        states, rows = episode_rows(episodes, frames, 0, len(episodes), s0)
    else:
        first_row = records.append_features(episodes.features)
        states, rows = episode_rows(episodes, frames, 0, len(episodes), None)
        states = [s + first_row for s in states]
    first = len(storage.trajectories()[0])
    ids = [f"imp{first + i:04d}" for i in range(len(episodes))]
    records.add_items(storage, ids, states, rows, origin="imported")
    return len(episodes), how
