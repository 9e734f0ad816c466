"""Episode studies: episodes of any Gymnasium environment, shown to the judges as video.

A study item is an episode: the judge watches its frames and scores it; the
learner sees ``psi(tau) = sum_t gamma^t phi(o_t)`` over its observations
(docs/design.md, "Conventions"), the final one included, exactly as
:class:`~dmirl.integrations.episodes.EpisodeSet` computes it. The study keeps
the terrain studies' layout (one feature matrix ``Phi``, one state sequence per
item) so the app, the refit and the export need no second code path:

* **Discrete observations** (toy text: FrozenLake, Taxi, CliffWalking): the
  states are the observations, ``Phi (nS, k)`` is one-hot or ``phi`` of every
  state, and the export's trajectories CSV and features ``.npy`` are what
  ``dmirl learn`` reads. When the environment's model is readable
  (:func:`~dmirl.integrations.gym.mdp_from_gymnasium`) the refit solves it and
  scores the learned reward with f against the environment's own reward
  (:func:`~dmirl.integrations.gym.entering_rewards`) when that is a state reward.
* **Box observations** (CartPole, MuJoCo): every recorded observation is its
  own "state", a row of ``Phi (N, k)`` stacked over all the study's episodes,
  and an item's states are its rows; the refit fits ``w`` on ``psi`` only.

What the judge sees, and what the environment recorded, is stored per item in
``dmirl_episodes`` (:mod:`dmirl.judge.episode_store`), with the item's origin.
"""

from __future__ import annotations

import importlib

import numpy as np

from .episode_config import episode_mdp, make_env, public_episode_config
from .episode_store import EpisodeRecords
from .frames import pack_frames
from .protocol import spread_items
from .protocol_store import ProtocolRecords
from .scale import Scale
from .study import gold_reference_scores, new_study

__all__ = ["study_from_episodes", "load_callable", "make_env", "episode_mdp",
           "episode_instructions", "episode_rows", "public_episode_config"]


def load_callable(spec: str, option: str):
    """``module:attr`` -> the object, or a one-line error naming ``option``."""
    if not isinstance(spec, str) or spec.count(":") != 1:
        raise ValueError(f"{option}: expected module:attr, got {spec!r}")
    mod, attr = spec.split(":")
    try:
        obj = importlib.import_module(mod)
    except ImportError as exc:
        raise ValueError(f"{option}: cannot import {mod!r} ({exc})") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"{option}: {mod!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj


def episode_instructions(scale: Scale, env_id: str) -> str:
    """The default instructions of an episode study (Markdown)."""
    return (f"# Score the episodes\n\nEach task is one episode of **{env_id}**: watch it "
            "(it plays by itself; **Pause** stops it, **◀▮** and **▮▶** step one frame "
            "back and forward, the slider moves anywhere in it; on a keyboard: space, "
            "comma and period), then give it one score for "
            f"how well it went, on the scale {scale.describe()}. Judge the whole episode, "
            "not only its end.\n\nIf you cannot tell, press **Can't judge**.")


def episode_rows(episodes, frames, first: int, stop: int, start_state: int | None = 0):
    """Per episode ``first .. stop - 1``: its learner states (Discrete: the observations
    minus the space's start; Box: its rows of the stacked ``Phi``) and its
    ``dmirl_episodes`` row without an owner."""
    states, rows = [], []
    off, aoff = episodes.offsets, episodes.action_offsets
    for i in range(first, stop):
        a, b = int(off[i]), int(off[i + 1])
        obs = np.asarray(episodes.observations[a:b])
        if start_state is None:
            states.append(np.arange(a, b))
        else:
            states.append(obs.astype(np.int64).reshape(-1) - int(start_state))
        c, d = int(aoff[i]), int(aoff[i + 1])
        rows.append({"frames": pack_frames(frames[i]), "n_frames": len(frames[i]),
                     "observations": obs,
                     "actions": None if episodes.actions is None else episodes.actions[c:d],
                     "rewards": None if episodes.rewards is None else episodes.rewards[c:d],
                     "env_return": None if episodes.returns is None
                     else float(episodes.returns[i]),
                     "terminated": bool(episodes.terminated[i])})
    return states, rows


def study_from_episodes(storage, episodes, frames, *, scale: Scale, k: int, env: dict,
                        state_features=None, start_state: int = 0, gold: int = 0,
                        candidates: int = 0, anchors: int = 0, practice: int = 0,
                        true_reward=None, grid=None, origin: str = "random",
                        **options) -> dict:
    """Write an episode study: the first ``r - gold - candidates`` episodes are its items,
    the next ``gold`` gold items, the last ``candidates`` the pool the example and
    practice episodes are picked from.

    Parameters
    ----------
    storage : Storage
        A new, empty study database.
    episodes : EpisodeSet
        r episodes (:func:`dmirl.integrations.gym.record`), with ``gamma``.
    frames : list of r (T_i + 1, H, W, 3) uint8 arrays
    scale : Scale
    k : int
        Judges per item.
    env : dict
        ``env_id``, ``env_kwargs``, ``features`` (the ``module:attr`` or None),
        ``fps`` (frames per second at 1x), ``max_steps``, ``policy``: stored in
        the configuration.
    state_features : (nS, k) array, optional
        Discrete observations: ``phi`` of every state; None for Box
        observations (every observation its own state, ``episodes.features``).
    start_state : int
        The Discrete space's ``start``.
    true_reward : (nS,) array, optional
        The environment's reward as a state reward (toy text), for f.
    grid : (height, width), optional
        When the states are the cells of a grid (FrozenLake), for the reward picture.
    origin : str
        The items' origin (:data:`~dmirl.judge.schema.ITEM_ORIGINS`).
    options
        For :func:`~dmirl.judge.study.new_study` (``title``, ``protocol``, ...).

    Returns
    -------
    info : dict with ``n``, ``gold``, ``anchors``, ``practice``.
    """
    r = len(episodes)
    n = r - int(gold) - int(candidates)
    if n < 0 or len(frames) != r:
        raise ValueError(f"episodes: {r} episodes ({len(frames)} with frames) for {gold} gold "
                         f"and {candidates} candidates")
    discrete = state_features is not None
    if discrete:
        Phi = np.asarray(state_features, dtype=np.float64)
        S = Phi.shape[0]
        height, width = (int(grid[0]), int(grid[1])) if grid is not None else (1, S)
    else:
        Phi = np.asarray(episodes.features, dtype=np.float64)
        S, height, width = Phi.shape[0], 1, Phi.shape[0]
        grid = None
    poster = np.asarray(frames[0][0])
    fh, fw = poster.shape[:2]
    extra = {"kind": "episodes", "env_id": env["env_id"],
             "env_kwargs": dict(env.get("env_kwargs") or {}),
             "features_fn": env.get("features"), "policy": env.get("policy", "random"),
             "max_steps": env.get("max_steps"), "fps": float(env.get("fps") or 30),
             "frame_width": int(fw), "frame_height": int(fh),
             "observations": "discrete" if discrete else "box",
             "start_state": int(start_state) if discrete else None,
             "grid": None if grid is None else [int(grid[0]), int(grid[1])]}
    cell = max(1, fh // height) if grid is not None else 1
    new_study(storage, image=poster, features=Phi, height=height, width=width, cell=cell,
              gamma=episodes.gamma, scale=scale, k=k, true_reward=true_reward,
              terrain_name=None, extra=extra, **options)
    base = None if not discrete else start_state
    states, rows = episode_rows(episodes, frames, 0, n + gold, base)
    v = episodes.returns if episodes.returns is not None else np.zeros(r)
    ids = [f"e{i:04d}" for i in range(n)] + [f"gold{i:03d}" for i in range(gold)]
    golds: list[float | None] = [None] * n
    if gold:
        golds += [float(x) for x in gold_reference_scores(v[n:n + gold], v[:n + gold], scale)]
    records = EpisodeRecords(storage)
    records.add_items(storage, ids, states, rows, gold_scores=golds, origin=origin)
    picked: dict[str, list[int]] = {"anchor": [], "practice": []}
    if anchors or practice:
        if episodes.returns is None:
            raise ValueError("--anchors/--practice: the reference scores come from the "
                             "environment's returns, and these episodes have no rewards")
        cand = np.arange(n + gold, r)
        values = np.asarray(scale.values, dtype=np.float64)
        span = v[:r]
        refs = [float(values[np.argmin(np.abs(values - x))])
                for x in gold_reference_scores(v[cand], span, scale)]
        a = spread_items(refs, anchors, scale.lo, scale.hi)
        p = spread_items(refs, practice, scale.lo, scale.hi, exclude=a)
        p = [p[i] for i in np.random.default_rng(0).permutation(len(p))]
        rec = ProtocolRecords(storage)
        for kind, chosen in (("anchor", a), ("practice", p)):
            c_states, c_rows = [], []
            for i in chosen:
                s1, r1 = episode_rows(episodes, frames, int(cand[i]), int(cand[i]) + 1, base)
                c_states += s1
                c_rows += r1
            before = {it.position for it in rec.protocol_items(kind)}
            rec.add_protocol_items(kind, c_states, [refs[i] for i in chosen])
            new = [it for it in rec.protocol_items(kind) if it.position not in before]
            for it, row in zip(new, c_rows):
                row["protocol_item_id"] = it.id
            records.add(c_rows)
            picked[kind] = chosen
    return {"n": n, "gold": int(gold), "anchors": len(picked["anchor"]),
            "practice": len(picked["practice"])}
